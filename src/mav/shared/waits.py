"""Long waits said while they happen: one line once a wait has lasted ``AFTER_S`` seconds.

Library code marks a wait that can be long (``with long_wait("starting the Dask cluster")``); a
program that talks to a person says where the line goes (``with listen(log)``: ``mav.cli.main``
does, for every command, beside the kernel's compile notice of ``mav.shared.warm``). A wait that
ends sooner, or one with no listener, says nothing.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["AFTER_S", "listen", "long_wait"]

AFTER_S = 2.0
"""A wait is said once it has lasted this many seconds."""
_listeners: list[Callable[[str], None]] = []


@contextmanager
def listen(log: Callable[[str], None]) -> Iterator[None]:
    """While open, the line of every long wait goes to ``log``."""
    _listeners.append(log)
    try:
        yield
    finally:
        _listeners.remove(log)


@contextmanager
def long_wait(what: str) -> Iterator[None]:
    """Say "``what`` ..." to the listeners if the block still runs ``AFTER_S`` seconds after it started."""
    logs = list(_listeners)
    if not logs:
        yield
        return

    def say() -> None:
        for log in logs:
            log(f"{what} ...")

    timer = threading.Timer(AFTER_S, say)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
