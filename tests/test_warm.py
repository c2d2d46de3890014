"""The compile, said while it happens (``CompileNotice``) and done ahead (``mav warm``)."""

from __future__ import annotations

import shutil
import subprocess
import time

import numpy as np
from numba import njit
from numba.core import event

from mav.shared.warm import PATHS, CompileNotice


def _slow_source():
    def slow(x):
        s = 0.0
        for i in range(x.shape[0]):
            s += x[i]
        return s

    slow.__module__ = "mav.shared.kernel.fake"  # one of mav's functions, as the notice sees it
    return slow


def test_a_long_compile_is_said_when_it_starts_and_when_it_ends():
    lines: list[str] = []
    notice = CompileNotice(lines.append, after=0.0)
    f = njit(_slow_source())
    with event.install_listener("numba:compile", notice):
        assert f(np.ones(3)) == 3.0
    time.sleep(0.05)
    assert len(lines) == 2, lines
    assert lines[0] == "compiling the kernel: slow (not cached) ..."
    assert lines[1].startswith("compiled slow in ") and lines[1].endswith(" s")


def test_a_short_compile_and_a_cached_function_stay_silent():
    lines: list[str] = []
    notice = CompileNotice(lines.append, after=30.0)
    f = njit(_slow_source())
    with event.install_listener("numba:compile", notice):
        f(np.ones(3))  # compiles in well under 30 s
        f(np.ones(4))  # already compiled: no compile at all
    assert lines == []


def test_a_compile_outside_mav_is_not_announced():
    lines: list[str] = []
    notice = CompileNotice(lines.append, after=0.0)

    def other(x):
        return x + 1

    with event.install_listener("numba:compile", notice):
        njit(other)(1)
    assert lines == []


def test_mav_warm_compiles_the_paths_it_is_given_and_rejects_unknown_ones(tmp_path):
    mav = shutil.which("mav")
    assert mav
    r = subprocess.run([mav, "warm", "--paths", "single-lanes,env"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "single-lanes" in r.stderr and "env" in r.stderr and "mav warm: 2 paths ready in" in r.stderr
    r = subprocess.run([mav, "warm", "--paths", "single-lanes,nowhere"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0
    assert "unknown path 'nowhere'" in r.stderr and all(p.name in r.stderr for p in PATHS)


def test_two_processes_compile_one_mav_s_paths_and_the_team_s_each_path_once():
    from mav.shared import warm as w

    groups = w.process_groups(list(PATHS), jobs=2)
    assert sorted(p.name for g in groups for p in g) == sorted(p.name for p in PATHS)
    assert all(p.kind == "team" or p.name in ("env", "single-perturbed") for p in groups[1])
    assert all(p.kind != "team" and not p.perturbed for p in groups[0])
    assert w.process_groups(list(PATHS), jobs=1) == [list(PATHS)]
    lines: list[str] = []
    took = w.warm(["single-record", "team-record"], log=lines.append, jobs=2)
    assert sorted(took) == ["single-record", "team-record"] and len(lines) == 2


def test_a_failing_compile_process_is_one_clear_error():
    import pytest

    from mav.shared import warm as w
    from mav.shared.errors import MavError

    with pytest.raises(MavError, match="the process compiling nowhere failed"):
        w._warm_in_processes([[w._Path("nowhere", "")], [w.PATHS[0]]], log=lambda line: None)
