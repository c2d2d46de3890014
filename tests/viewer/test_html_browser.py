"""`mav view --html`: the file plays in headless Chromium from file://, with no server running.

Driven through the DevTools protocol (``--remote-debugging-port``): the player's clock must run
(the recording plays) and a screenshot must show a drawn scene in the 3D area. (Screenshots take
seconds each under SwiftShader, so the playing is checked on the clock, not on pictures.)
"""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mav.shared.individual import load_individual
from mav.viewer.html import write_html
from mav.viewer.replay import Replay, choose_starts
from tests.viewer.conftest import DevTools, free_port, run_devtools


def _area(img: np.ndarray) -> np.ndarray:
    """The 3D area: the middle of the page, clear of the software-rendering notification (top left)
    and the playback bar (bottom), as int RGB."""
    h, w, _ = img.shape
    return img[h // 3 : 4 * h // 5, w // 4 : 3 * w // 4].astype(int)


def _drawn(area: np.ndarray) -> float:
    """Share of pixels that are not the white background (the page may still be fading in: faint
    lines count)."""
    return float((np.abs(area - 255).sum(axis=-1) > 10).mean())


_PROBE = ("JSON.stringify([!!document.querySelector('canvas'), "
          "Array.from(document.querySelectorAll('input')).map(i => parseFloat(i.value))])")


_HUD = ("JSON.stringify([document.querySelector('#mav-hud .mav-title')?.textContent ?? null, "
        "(() => { const r = document.querySelector('#mav-hud')?.getBoundingClientRect(); "
        "return r ? [r.left, r.top, r.right, r.bottom] : null; })()])")


def subject_box_share(start: np.ndarray, end: np.ndarray, masks: list[tuple[int, int, int, int]]) -> float:
    """Share of the frame covered by the bounding box (1st-99th percentiles) of what the flight drew:
    the pixels that differ between the epoch's first and last frame (path, its shadow and drop lines,
    the aircraft's two positions), outside the ``masks`` (the HUD, the player bar)."""
    colored = np.abs(start.astype(int) - end.astype(int)).sum(axis=-1) > 30
    for x0, y0, x1, y1 in masks:
        colored[max(0, y0) : max(0, y1), max(0, x0) : max(0, x1)] = False
    ys, xs = np.nonzero(colored)
    if len(ys) < 20:
        return 0.0
    y0, y1 = np.percentile(ys, [1, 99])
    x0, x1 = np.percentile(xs, [1, 99])
    return float((y1 - y0 + 1) * (x1 - x0 + 1) / colored.size)


async def _watch(dt: DevTools, deadline: float) -> dict:
    """Poll the player's clock (the playback bar's time field) until it has advanced twice and passed
    1.5 s; read the HUD; press the HUD's "epoch 2" button and read it again; take a screenshot."""
    clock: list[float] = []
    # three distinct readings, the last past 1.5 s: the page has faded in and is playing
    while time.monotonic() < deadline and (len(set(clock)) < 3 or clock[-1] < 1.5):
        canvas, values = await dt.value(_PROBE)
        times = [v for v in values if v is not None and np.isfinite(v)]
        if canvas and times and times[0] > 0:
            clock.append(times[0])
        await asyncio.sleep(0.3)
    hud_before, _ = await dt.value(_HUD)
    await dt.call("Runtime.evaluate", expression="document.querySelectorAll('#mav-hud button')[1].click()")
    await asyncio.sleep(1.5)
    hud_after, _ = await dt.value(_HUD)
    start = await dt.screenshot()
    # the last frame of epoch 2 (the player stays paused after a seek): the whole flight drawn
    await dt.call("Runtime.evaluate", expression="mavHud.seek(mavHud.data.frames.t.at(-1) + 0.01)")
    await asyncio.sleep(2.0)
    hud_end, hud_rect = await dt.value(_HUD)
    img = await dt.screenshot()
    return {"start": start, "clock": clock, "hud_before": hud_before, "hud_after": hud_after, "hud_end": hud_end,
            "hud_rect": hud_rect, "img": img}


@pytest.mark.slow
def test_html_replay_plays_without_a_server_with_a_hud_in_steps_and_epoch_buttons(chromium, static_file, tmp_path):
    """The page plays from file:// with no server; the HUD (screen space, not over the target) counts
    steps; its epoch buttons jump the player; the camera moves to each epoch's overview, so the flight
    fills a good share of the screenshot."""
    import shutil

    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=2))
    path = write_html(replay, tmp_path / "replay.html", speed=100.0)
    port = free_port()
    chromium(path.as_uri(), f"--remote-debugging-port={port}")
    deadline = time.monotonic() + 90
    got = run_devtools(port, lambda dt: _watch(dt, deadline), timeout_s=120)
    clock, img = got["clock"], got["img"]
    assert len(set(clock)) >= 3, f"the player's clock did not run: {clock}"
    assert _drawn(_area(img)) > 0.01, f"only {_drawn(_area(img)):.4f} of the 3D area drawn"
    assert got["hud_before"] and got["hud_before"].startswith("epoch 1 of 2   step "), got["hud_before"]
    assert got["hud_after"] and got["hud_after"].startswith("epoch 2 of 2   step "), got["hud_after"]
    assert got["hud_end"] == f"epoch 2 of 2   step {replay.epochs[1].length} / {replay.epochs[1].length}"
    Image.fromarray(img).save(tmp_path / "html-export.png")
    screens = Path("/tmp/mav-screens")
    screens.mkdir(exist_ok=True)
    shutil.copy(tmp_path / "html-export.png", screens / "html-export.png")
    h = img.shape[0]
    masks = [tuple(int(v) for v in got["hud_rect"]), (0, h - 70, img.shape[1], h)]  # the HUD, the player
    share = subject_box_share(got["start"], img, masks)
    print(f"HTML export: flight's bounding box {share:.3f} of the frame; {path.stat().st_size / 1e6:.2f} MB")
    # each epoch's own overview (the live viewer's camera): about 0.6; the camera that framed every
    # epoch at once, nearly the whole box, gave about 0.13
    assert share > 0.3, f"the flights cover only {share:.3f} of the frame"
