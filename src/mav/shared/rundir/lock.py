"""The run lock: one process writes a run directory at a time (docs/model.md §9).

The lock is the file ``.mav-run.lock``, created with ``O_EXCL`` and holding ``lock_record()``: the
host, the pid, the process's start time and when it was taken. Whether a lock file is live follows
one rule, the same for ``mav evolve``, a sweep's task and anything else:

- **this process** (same host, pid and start time): held already. The lock is re-entrant within a
  process by design: a sweep task takes the run, then calls ``evolve`` on it, which shares the lock
  and leaves its release to the outer holder;
- **another process of this host**: live while that pid runs with the start time the lock stored
  (``lock_owner_alive``), so a pid reused after a reboot or on a copied run directory is stale;
- **another host, or a file that is not a lock** (torn by a kill while it was written, edited):
  live until it has not been refreshed for ``stale_s`` (the owner refreshes it every ``BEAT_S``),
  then stale.

A stale lock is removed and taken. ``wait_s`` is how long to wait for a live one (0: refuse at
once, as ``mav evolve`` does; a sweep's task waits).
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from mav.shared.errors import MavError
from mav.shared.files import file_mode, write_error
from mav.shared.rundir import LOCK

STALE_S = 120.0
"""A lock not refreshed for this long, whose owner cannot be asked (another host, a torn file), is stale."""
BEAT_S = 30.0
"""How often the owner refreshes the lock's mtime (``RunLock.beat``): well inside ``STALE_S``."""
_POLL_S = 0.5


def process_start(pid: int) -> int | None:
    """When process ``pid`` started, in clock ticks since boot (``/proc/PID/stat`` field 22); None
    where it cannot be read (no such process, no /proc)."""
    try:
        stat = Path(f"/proc/{int(pid)}/stat").read_text(encoding="ascii", errors="replace")
        return int(stat[stat.rindex(")") + 2:].split()[19])  # fields 3.. follow the command's ")"
    except (OSError, ValueError, IndexError):
        return None


def lock_record() -> dict:
    """What a lock file holds: this host, this process and its start time (so that a pid reused by
    an unrelated process after a reboot or on a copied run directory is not taken for the owner)."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "start": process_start(os.getpid()),
            "since": time.time()}


def lock_owner_alive(doc: dict, pid: int) -> dict | None:
    """``doc`` (a lock of this host naming the other process ``pid``) if its owner may still run,
    else None. A live pid whose start time differs from the lock's is another process (None); where
    that cannot be told (a lock without ``start``, written by mav before it stored one, or no
    /proc), the holder is marked ``unsure`` so that the message can say which file to delete."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    stored, now = doc.get("start"), process_start(pid)
    if _is_int(stored) and now is not None:
        return doc if stored == now else None
    return {**doc, "unsure": True}


def in_use_error(run_dir: Path, holder: dict, *, waited_s: float = 0.0) -> MavError:
    """The one line for a run directory held by another process (``holder``, from the lock)."""
    hint = (f"; if no mav process runs it (a copied run directory, a reboot), delete {Path(run_dir) / LOCK}"
            if holder.get("unsure") else "")
    who = f"pid {holder.get('pid')} on {holder.get('host')}"
    if waited_s > 0:
        return MavError(f"{run_dir} is in use by {who} (another mav process; waited {waited_s:g} s){hint}")
    return MavError(f"{run_dir} is in use by another mav process ({who}): wait for it to end or stop it{hint}")


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


class RunLock:
    """The lock of one run directory (the module docstring states its rule); a context manager.

    ``acquire`` takes it, or shares it when this process holds it already (``owned`` stays False
    and ``release`` then leaves it to the outer holder); ``beat`` refreshes it, at most every
    ``BEAT_S``, so callers may call it as often as they like.
    """

    def __init__(self, run_dir: Path | str, *, wait_s: float = 0.0, stale_s: float = STALE_S) -> None:
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LOCK
        self.wait_s, self.stale_s = wait_s, stale_s
        self.owned = False
        self._beaten = time.monotonic()

    def _read(self) -> tuple[dict | None, float]:
        """The lock's document (None: not a lock) and its age in seconds; FileNotFoundError if none."""
        try:
            age = time.time() - self.path.stat().st_mtime
        except FileNotFoundError:
            raise
        except OSError:
            return None, 0.0
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise
        except (OSError, ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
            return None, age
        if not isinstance(doc, dict) or not _is_int(doc.get("pid")) or doc["pid"] <= 0:
            return None, age
        return doc, age

    def _mine(self, doc: dict | None) -> bool:
        return (doc is not None and doc.get("host") == socket.gethostname() and doc["pid"] == os.getpid()
                and doc.get("start") in (None, process_start(os.getpid())))

    def holder(self) -> dict | None:
        """The live holder of the lock other than this process (None: free, stale, or this process's)."""
        try:
            doc, age = self._read()
        except FileNotFoundError:
            return None
        if doc is None:  # torn or not a lock: whoever wrote it cannot be asked
            return {"pid": "?", "host": "?", "unsure": True} if age < self.stale_s else None
        if self._mine(doc):
            return None
        if doc.get("host") == socket.gethostname():
            return lock_owner_alive(doc, doc["pid"])
        return doc if age < self.stale_s else None

    def acquire(self) -> RunLock:
        """Take the lock (or share this process's); a live holder past ``wait_s`` is a one-line MavError."""
        t0 = time.monotonic()
        takeovers = 0
        while not self._create():
            try:
                if self._mine(self._read()[0]):
                    return self
            except FileNotFoundError:
                continue  # released meanwhile: race for it again
            holder = self.holder()
            if holder is None:  # stale: remove it, then race for it again
                takeovers += 1
                if takeovers > 5:
                    raise MavError(f"{self.run_dir}: cannot take the run lock {LOCK}")
                try:
                    self.path.unlink(missing_ok=True)
                except OSError as e:
                    raise write_error(self.path, e) from None
                continue
            waited = time.monotonic() - t0
            if waited >= self.wait_s:
                raise in_use_error(self.run_dir, holder, waited_s=self.wait_s)
            time.sleep(min(_POLL_S, self.wait_s - waited))
        self.owned = True
        self._beaten = time.monotonic()
        return self

    def _create(self) -> bool:
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, file_mode())
        except FileExistsError:
            return False
        except OSError as e:
            raise MavError(f"cannot write the run directory {self.run_dir}: "
                           f"{(e.strerror or str(e)).lower()}") from None
        try:
            with os.fdopen(fd, "w") as f:
                f.write(json.dumps(lock_record()))
        except OSError as e:
            self.path.unlink(missing_ok=True)
            raise write_error(self.path, e) from None
        return True

    def beat(self) -> None:
        """Refresh the lock's mtime if this process owns it and ``BEAT_S`` have passed since the last time."""
        now = time.monotonic()
        if self.owned and now - self._beaten >= BEAT_S:
            self._beaten = now
            try:
                os.utime(self.path)
            except OSError:
                pass

    def release(self) -> None:
        """Remove the lock if this process took it (a shared lock stays with its outer holder)."""
        if self.owned:
            self.owned = False
            try:
                self.path.unlink(missing_ok=True)
            except OSError:
                pass

    def __enter__(self) -> RunLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
