"""Files mav writes and files the user names: one home for both.

Every file mav writes goes through :func:`atomic_output` (or its text/bytes shorthands): a
temporary file in the same folder, then a rename, so a reader (or a resumed run) sees the old file
or the new one, never a torn one, whatever happens to the writing process. The finished file gets
the permissions an ordinary ``open()`` would give it (0666 less the umask), so a cluster group can
read its own runs. Any failure to write (no space left, read-only file system, no permission) is
one :class:`MavError` line naming the file, and no temporary file is left behind.

There is no fsync: it cost 8 ms a file, most of a generation, and guards only against the machine
itself losing power.
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from mav.shared.errors import MavError

_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """The process's umask (read without changing it for longer than an instant)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode a newly created ordinary file gets: 0666 less the umask."""
    return 0o666 & ~current_umask()


def write_error(path: Path | str, err: OSError) -> MavError:
    """A one-line error for a failed write of ``path``: ``cannot write X: no space left on device``."""
    reason = err.strerror or (errno.errorcode.get(err.errno or 0) if err.errno else None) or str(err)
    return MavError(f"cannot write {path}: {reason[:1].lower()}{reason[1:]}")


@contextmanager
def atomic_output(path: Path | str) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed to ``path``, else removed.

    Whatever the body writes to the temporary path becomes ``path`` in one rename. An ``OSError``
    in the body or the rename becomes a one-line MavError; any other exception (Ctrl-C included)
    removes the temporary file and propagates.
    """
    path = Path(path)
    folder = path.parent
    if not folder.is_dir():
        raise MavError(f"cannot write {path}: folder {folder} does not exist")
    if path.is_dir():
        raise MavError(f"cannot write {path}: it is a directory")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=folder)
    except OSError as e:
        raise write_error(path, e) from None
    tmp = Path(tmp_name)
    try:
        os.close(fd)
        yield tmp
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except OSError as e:
        _remove_quietly(tmp)
        raise write_error(path, e) from None
    except BaseException:
        _remove_quietly(tmp)
        raise


def _remove_quietly(tmp: Path) -> None:
    try:
        tmp.unlink(missing_ok=True)
    except OSError:
        pass


def atomic_write_bytes(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
    return Path(path)


def atomic_write_text(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"))


def make_dirs(path: Path | str) -> Path:
    """Create a folder (and its parents) with the umask's permissions; failures are one line."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise MavError(f"cannot create folder {path}: a file of that name exists") from None
    except OSError as e:
        raise MavError(f"cannot create folder {path}: {(e.strerror or str(e)).lower()}") from None
    return path


MB = 2**20
MAX_LAYOUT_BYTES = 4 * MB
"""Largest city layout file: 5,000 buildings, the most a city holds, take well under 1 MB."""
MAX_CONFIG_BYTES = 16 * MB
"""Largest experiment config, study file or claims file (a ``config.json`` with a 5,000-building
city embedded is under 1 MB)."""
MAX_INDIVIDUAL_BYTES = 1024 * MB
"""Largest individual file: far above any genome (100 MB files replay), below what /dev/zero fills."""
MAX_RUN_FILE_BYTES = 4096 * MB
"""Largest file of a run directory or a study manifest: a checkpoint and a history grow with the
generations (a CMA-ES checkpoint: about 3 MB per 5,000 generations of 30)."""


def _check_regular(path: Path, st: os.stat_result, max_bytes: int) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise MavError(f"{path}: is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode)
                else "a device")
        raise MavError(f"{path}: not a regular file ({kind}); mav reads only ordinary files")
    if st.st_size > max_bytes:
        raise MavError(f"{path}: {st.st_size / MB:,.1f} MB, larger than mav reads for this file "
                       f"(at most {max_bytes // MB:,} MB)")


def read_regular_text(path: Path | str, max_bytes: int) -> str:
    """The UTF-8 text (universal newlines, as ``read_text`` gives) of the regular file ``path`` of
    at most ``max_bytes``; a FIFO, a device, a directory or a larger file is a one-line MavError
    before anything is read (a FIFO never blocks: it is refused from ``stat``, and the file is
    opened non-blocking and checked again). Other failures (no such file, no permission, not UTF-8) propagate as OSError or UnicodeDecodeError."""
    path = Path(path)
    _check_regular(path, os.stat(path), max_bytes)
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    with os.fdopen(fd, "rb") as f:  # closes fd
        _check_regular(path, os.fstat(fd), max_bytes)  # replaced between stat and open
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise MavError(f"{path}: grew beyond {max_bytes // MB:,} MB while it was read")
    return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")


def read_user_file(path: Path | str, *, max_bytes: int = MAX_CONFIG_BYTES) -> str:
    """The text of a file the user named; a missing, unreadable, special or oversized one
    (``max_bytes``: one of the ``MAX_*_BYTES`` above) is a one-line MavError."""
    path = Path(path)
    try:
        return read_regular_text(path, max_bytes)
    except FileNotFoundError:
        raise MavError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise MavError(f"{path}: is a directory, not a file") from None
    except UnicodeDecodeError:
        raise MavError(f"{path}: not a UTF-8 text file") from None
    except OSError as e:
        raise MavError(f"{path}: cannot read ({e.strerror or e})") from None


def json_document(text: str, source: str, what: str, fmt: str) -> dict:
    """The JSON document ``text`` whose ``format`` is ``fmt`` (``what`` names it for people: "a mav
    individual file"); not JSON, nested too deeply or of another format is a one-line MavError."""
    import json

    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise MavError(f"{source}: not valid JSON ({e.msg} at line {e.lineno} column {e.colno})") from None
    except RecursionError:
        raise MavError(f"{source}: nested too deeply to be {what}") from None
    if not isinstance(data, dict) or data.get("format") != fmt:
        raise MavError(f"{source}: not {what} (no \"format\": \"{fmt}\")")
    return data
