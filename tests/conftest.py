"""Suite-wide: the time numba spent compiling during the run, in the closing summary (the compile's
share of a run; ``mav warm`` before the tests moves most of it out)."""

from __future__ import annotations

import time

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


def pytest_terminal_summary(terminalreporter):
    terminalreporter.write_line(f"numba compiled {_CLOCK.count} functions for {_CLOCK.total:.1f} s in this process "
                                "(subprocesses not counted)")
