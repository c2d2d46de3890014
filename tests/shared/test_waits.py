"""Long waits said while they happen (``mav.shared.waits``): one line after two seconds, none before."""

from __future__ import annotations

import time

from mav.shared import waits


def test_a_wait_longer_than_the_threshold_is_said_once_and_a_short_one_not(monkeypatch):
    monkeypatch.setattr(waits, "AFTER_S", 0.05)
    lines: list[str] = []
    with waits.listen(lines.append):
        with waits.long_wait("starting the Dask cluster"):
            time.sleep(0.3)
        with waits.long_wait("a quick thing"):
            pass
        time.sleep(0.2)  # a cancelled line would have come by now
    assert lines == ["starting the Dask cluster ..."]


def test_without_a_listener_a_wait_is_silent_and_the_block_still_runs(monkeypatch):
    monkeypatch.setattr(waits, "AFTER_S", 0.0)
    ran = []
    with waits.long_wait("anything"):
        ran.append(1)
    assert ran == [1] and waits._listeners == []


def test_an_error_in_the_block_cancels_the_line_and_propagates(monkeypatch):
    monkeypatch.setattr(waits, "AFTER_S", 0.1)
    lines: list[str] = []
    with waits.listen(lines.append):
        try:
            with waits.long_wait("doomed"):
                raise KeyError("x")
        except KeyError:
            pass
        time.sleep(0.3)
    assert lines == []
