"""Clean stops on SIGINT/SIGTERM for long commands (evolve, sweep)."""

from __future__ import annotations

import signal
from types import FrameType


class StopFlag:
    """Set by the first SIGINT/SIGTERM: the work finishes its generation, checkpoints and returns.

    With ``second_aborts``, a second signal stops at once (KeyboardInterrupt).
    """

    def __init__(self, *, second_aborts: bool = False) -> None:
        self.stop = False
        self.signal_name = ""
        self.second_aborts = second_aborts

    def __call__(self) -> bool:
        return self.stop

    def install(self) -> None:
        """Catch SIGINT and SIGTERM in this (main) thread."""
        def handler(signum: int, _frame: FrameType | None) -> None:
            if self.stop and self.second_aborts:
                signal.signal(signal.SIGINT, signal.SIG_DFL)
                raise KeyboardInterrupt
            self.stop = True
            self.signal_name = signal.Signals(signum).name

        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)
