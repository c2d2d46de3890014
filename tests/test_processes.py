"""Tests that start a process share the test run's compiled kernel (tests/conftest.py): the kernel
is ready in numba's cache before the process starts, and no process is pointed at another cache."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests import conftest


def test_a_process_pointed_at_another_numba_cache_is_refused(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    with pytest.raises(AssertionError, match="shares the test run's compiled kernel"):
        subprocess.run([sys.executable, "-m", "mav.cli", "warm"], env=env, timeout=5)
    assert not (tmp_path / "empty").exists()
    # not mav, or mav interpreted (no cache): allowed
    subprocess.run([sys.executable, "-c", "pass"], env=env, check=True, timeout=60)
    jit_off = dict(env, NUMBA_DISABLE_JIT="1")
    conftest._share_the_kernel([sys.executable, "-c", "import mav"], jit_off)


def test_a_mav_process_finds_every_path_compiled(tmp_path):
    """The process loads the kernel from the test run's cache: no path compiles (a compile of two
    seconds or more would say so), and all of them are ready in seconds."""
    p = subprocess.run([sys.executable, "-m", "mav.cli", "warm"], capture_output=True, text=True, timeout=120)
    assert conftest._kernel_ready
    assert p.returncode == 0, p.stderr
    assert "compiling the kernel" not in p.stderr, p.stderr
    took = float(p.stderr.split("paths ready in ")[1].split(" s")[0])
    assert took < 20, p.stderr
