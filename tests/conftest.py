"""Suite-wide: the time numba spent compiling during the run, in the closing summary (the compile's
share of a run; ``mav warm`` before the tests moves most of it out); the tests over ``SLOW_S`` not
marked ``slow``, in the same summary (tests/README.md: a test states its cost); and tests that start
a process share the test run's compiled kernel (``_share_the_kernel``)."""

from __future__ import annotations

import os
import re
import subprocess
import time

import pytest
from numba.core import event


class _CompileClock(event.Listener):
    def __init__(self):
        self.depth = 0
        self.t0 = 0.0
        self.total = 0.0
        self.count = 0

    def on_start(self, ev):
        if self.depth == 0:
            self.t0 = time.perf_counter()
        self.depth += 1

    def on_end(self, ev):
        self.depth -= 1
        if self.depth == 0:
            self.total += time.perf_counter() - self.t0
            self.count += 1


_CLOCK = _CompileClock()
event.register("numba:compile", _CLOCK)


SLOW_S = 10.0
"""A test over this (setup, call and teardown together) is marked ``slow`` (tests/README.md)."""
_took: dict[str, float] = {}
_marked_slow: set[str] = set()


_workers_compiled = [0, 0.0]
"""Functions and seconds the workers of ``pytest -n`` (pytest-xdist) compiled, summed as they end."""


def pytest_runtest_logreport(report):
    """Every test's report, in the process that prints the summary (a worker's reaches it too)."""
    _took[report.nodeid] = _took.get(report.nodeid, 0.0) + report.duration
    if "slow" in report.keywords:
        _marked_slow.add(report.nodeid)


def pytest_sessionfinish(session):
    workeroutput = getattr(session.config, "workeroutput", None)  # in a worker of pytest -n
    if workeroutput is not None:
        workeroutput["compiled"] = [_CLOCK.count, _CLOCK.total]


@pytest.hookimpl(optionalhook=True)
def pytest_testnodedown(node, error):
    count, seconds = getattr(node, "workeroutput", {}).get("compiled", (0, 0.0))
    _workers_compiled[0] += count
    _workers_compiled[1] += seconds


def pytest_terminal_summary(terminalreporter):
    count, seconds = _CLOCK.count + _workers_compiled[0], _CLOCK.total + _workers_compiled[1]
    where = "in the test processes" if _workers_compiled[0] else "in this process"
    terminalreporter.write_line(f"numba compiled {count} functions for {seconds:.1f} s {where} "
                                "(processes the tests start not counted)")
    unmarked = sorted(((t, n) for n, t in _took.items() if t > SLOW_S and n not in _marked_slow), reverse=True)
    if unmarked:
        terminalreporter.write_line(f"{len(unmarked)} tests took over {SLOW_S:.0f} s and are not marked slow "
                                    "(tests/README.md):")
        for t, n in unmarked:
            terminalreporter.write_line(f"  {t:6.1f} s  {n}")


# ----------------------------------------------------------------------------- processes

_RUNS_MAV = re.compile(r"\bmav\b")
_CACHE = os.environ.get("NUMBA_CACHE_DIR")
"""The test run's numba cache (None: ``__pycache__`` beside the sources)."""
_kernel_ready = False


def _share_the_kernel(args, env) -> None:
    """Before a test starts a process that runs mav (``mav ...``, ``python -m mav.cli ...``,
    ``python -c "from mav..."``): every path of the kernel compiled in this process, or loaded from
    numba's cache (half a second once ``mav warm`` has run), so that the process loads it from the
    same cache (``NUMBA_CACHE_DIR`` as the test run has it, else ``__pycache__`` beside the sources)
    instead of compiling it cold under the test's timeout. The process may not point numba at
    another cache (an empty one compiles cold: minutes on a busy 2-core machine)."""
    text = args if isinstance(args, (str, bytes)) else " ".join(map(str, args))
    if not _RUNS_MAV.search(str(text)):
        return
    env = os.environ if env is None else env
    if env.get("NUMBA_DISABLE_JIT") != "1":
        assert env.get("NUMBA_CACHE_DIR") == _CACHE, (
            "a test that starts a process shares the test run's compiled kernel: leave NUMBA_CACHE_DIR "
            f"as the test run has it ({_CACHE!r}), not {env.get('NUMBA_CACHE_DIR')!r}")
    compile_the_kernel()


def compile_the_kernel() -> None:
    """Every path of the kernel (``mav warm``'s) compiled in this process or loaded from the cache, once."""
    global _kernel_ready
    if not _kernel_ready:
        from mav.shared.warm import warm

        warm(None, log=lambda line: None)
        _kernel_ready = True


@pytest.fixture
def compiled_kernel() -> None:
    """For a test that times a command in this process: the compile happens before, untimed."""
    compile_the_kernel()


@pytest.fixture(scope="session", autouse=True)
def _processes_share_the_kernel():
    """Every ``subprocess.Popen`` (``subprocess.run`` too) of the suite goes through ``_share_the_kernel``."""
    original = subprocess.Popen.__init__

    def popen_init(self, args, *rest, **kwargs):
        _share_the_kernel(args, kwargs.get("env"))
        original(self, args, *rest, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(subprocess.Popen, "__init__", popen_init)
        yield
