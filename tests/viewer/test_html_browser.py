"""`mav view --html`: the file plays in headless Chromium from file://, with no server running.

Driven through the DevTools protocol (``--remote-debugging-port``): the player's clock must run
(the recording plays) and a screenshot must show a drawn scene in the 3D area. (Screenshots take
seconds each under SwiftShader, so the playing is checked on the clock, not on pictures.)
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import time
import urllib.request

import numpy as np
import pytest
import websockets
from PIL import Image

from mav.shared.individual import load_individual
from mav.viewer.html import write_html
from mav.viewer.replay import Replay, choose_starts
from tests.viewer.conftest import free_port


def _page_ws(port: int, deadline: float) -> str:
    while time.monotonic() < deadline:
        try:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json", timeout=2) as r:
                pages = [t for t in json.load(r) if t.get("type") == "page"]
            if pages:
                return pages[0]["webSocketDebuggerUrl"]
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError("chromium's DevTools endpoint did not come up")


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


async def _watch(ws_url: str, deadline: float) -> tuple[list[float], np.ndarray]:
    """Poll the player's clock (the playback bar's time field) until it has advanced twice and passed
    1.5 s, then take one screenshot. Returns the clock readings and the screenshot's 3D area."""
    async with websockets.connect(ws_url, max_size=2**28) as ws:
        n = 0

        async def call(method: str, **params) -> dict:
            nonlocal n
            n += 1
            await ws.send(json.dumps({"id": n, "method": method, "params": params}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == n:
                    return msg["result"]

        clock: list[float] = []
        # three distinct readings, the last past 1.5 s: the page has faded in and is playing
        while time.monotonic() < deadline and (len(set(clock)) < 3 or clock[-1] < 1.5):
            r = await call("Runtime.evaluate", expression=_PROBE, returnByValue=True)
            canvas, values = json.loads(r["result"]["value"])
            times = [v for v in values if v is not None and np.isfinite(v)]
            if canvas and times and times[0] > 0:
                clock.append(times[0])
            await asyncio.sleep(0.3)
        shot = await call("Page.captureScreenshot", format="png")
        img = Image.open(io.BytesIO(base64.b64decode(shot["data"]))).convert("RGB")
        return clock, _area(np.asarray(img))


@pytest.mark.slow
def test_html_replay_plays_without_a_server(chromium, static_file, tmp_path):
    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=1))
    path = write_html(replay, tmp_path / "replay.html", speed=100.0)
    port = free_port()
    chromium(path.as_uri(), f"--remote-debugging-port={port}")
    deadline = time.monotonic() + 60
    ws_url = _page_ws(port, deadline)
    clock, area = asyncio.run(_watch(ws_url, deadline))
    assert len(set(clock)) >= 3, f"the player's clock did not run: {clock}"
    assert _drawn(area) > 0.01, f"only {_drawn(area):.4f} of the 3D area drawn"
