"""One run lock, one rule (mav.shared.rundir.lock): a sweep's task, ``evolve`` inside it and a second
process all read a lock file the same way."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

import mav.evolver.run as run
import mav.studies.sweep as sweep
from mav.shared.errors import MavError
from mav.shared.rundir import LOCK
from mav.shared.rundir.lock import RunLock

SECOND = """
import sys
from mav.shared.errors import MavError
from mav.shared.rundir.lock import RunLock
try:
    lock = RunLock(sys.argv[1], wait_s=float(sys.argv[2])).acquire()
except MavError as e:
    print(e)
    sys.exit(3)
lock.release()
print("taken")
"""


def _second(run_dir, wait_s: float = 0.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", SECOND, str(run_dir), str(wait_s)], capture_output=True,
                          text=True, timeout=60)


def test_evolve_and_the_sweep_use_the_one_lock_class():
    assert run.RunDirLock is RunLock and sweep.RunLock is RunLock


def test_a_sweep_task_then_evolve_then_a_second_process_see_one_rule(tmp_path):
    """The task takes the lock; evolve's acquire in the same process shares it and leaves it; a
    second process is refused while the task holds it and takes it once the task is done."""
    with RunLock(tmp_path, wait_s=30.0) as task:  # as run_task takes it
        assert task.owned and json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()
        inner = RunLock(tmp_path).acquire()  # as evolve takes it
        assert not inner.owned
        inner.release()
        assert (tmp_path / LOCK).exists()
        refused = _second(tmp_path)
        assert refused.returncode == 3 and "in use by another mav process" in refused.stdout, refused
        assert f"pid {os.getpid()}" in refused.stdout
        waited = _second(tmp_path, 0.3)
        assert waited.returncode == 3 and "waited 0.3 s" in waited.stdout, waited
    assert not (tmp_path / LOCK).exists()
    taken = _second(tmp_path)
    assert taken.returncode == 0 and taken.stdout.strip() == "taken", taken


@pytest.mark.parametrize("wait_s", [0.0, 0.2], ids=["as evolve", "as a sweep task"])
@pytest.mark.parametrize("content", [b"", b'{"host": "x"', b"[]", b'{"pid": "7"}', b"\xff"])
def test_a_torn_lock_is_live_until_stale_for_every_user(tmp_path, content, wait_s):
    """A file that is not a lock (a kill while it was written, an edit) cannot name its owner: it is
    held while younger than stale_s, and the message names the file to delete; then it is stale."""
    (tmp_path / LOCK).write_bytes(content)
    with pytest.raises(MavError, match=f"is in use by .*delete {tmp_path / LOCK}"):
        RunLock(tmp_path, wait_s=wait_s, stale_s=60).acquire()
    old = time.time() - 61
    os.utime(tmp_path / LOCK, (old, old))
    lock = RunLock(tmp_path, wait_s=wait_s, stale_s=60).acquire()
    assert lock.owned and json.loads((tmp_path / LOCK).read_text())["pid"] == os.getpid()
    lock.release()


def test_a_lock_of_this_pid_with_another_start_time_is_stale(tmp_path):
    """A copied run directory, or a pid reused after a reboot: this pid, but not this process."""
    import socket

    (tmp_path / LOCK).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "start": -1}))
    lock = RunLock(tmp_path).acquire()
    assert lock.owned
    lock.release()
    assert not (tmp_path / LOCK).exists()


def test_beat_refreshes_at_most_every_beat_s(tmp_path, monkeypatch):
    from mav.shared.rundir import lock as lock_mod

    lock = RunLock(tmp_path).acquire()
    os.utime(tmp_path / LOCK, (0, 0))
    lock.beat()
    assert (tmp_path / LOCK).stat().st_mtime == 0  # just taken: not yet
    monkeypatch.setattr(lock_mod, "BEAT_S", 0.0)
    lock.beat()
    assert (tmp_path / LOCK).stat().st_mtime > 0
    lock.release()
