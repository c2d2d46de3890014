"""`mav view --html`: the file plays in headless Chromium from file://, with no server running.

Driven through the DevTools protocol (``--remote-debugging-port``): screenshots of the page over
time must show a drawn scene in the 3D area, and change as the recording plays.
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


async def _screenshots(ws_url: str, times_s: list[float]) -> list[np.ndarray]:
    shots = []
    async with websockets.connect(ws_url, max_size=2**28) as ws:
        t0 = time.monotonic()
        for i, t in enumerate(times_s):
            await asyncio.sleep(max(0.0, t - (time.monotonic() - t0)))
            await ws.send(json.dumps({"id": i + 1, "method": "Page.captureScreenshot",
                                      "params": {"format": "png"}}))
            while True:
                msg = json.loads(await ws.recv())
                if msg.get("id") == i + 1:
                    break
            img = Image.open(io.BytesIO(base64.b64decode(msg["result"]["data"]))).convert("RGB")
            shots.append(np.asarray(img))
    return shots


@pytest.mark.slow
def test_html_replay_plays_without_a_server(chromium, static_file, tmp_path):
    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=1))
    path = write_html(replay, tmp_path / "replay.html", speed=100.0)
    port = free_port()
    t0 = time.monotonic()
    chromium(path.as_uri(), f"--remote-debugging-port={port}")
    ws_url = _page_ws(port, time.monotonic() + 40)
    t1 = time.monotonic()
    shots = asyncio.run(_screenshots(ws_url, [6.0, 8.5]))
    print(f"devtools after {t1 - t0:.1f} s, screenshots done after {time.monotonic() - t0:.1f} s")
    h, w, _ = shots[0].shape
    # the 3D area: the middle of the page (no notification, no playback bar)
    area = [s[h // 5 : 4 * h // 5, w // 4 : 3 * w // 4].astype(int) for s in shots]
    for a in area:
        drawn = (np.abs(a - 255).sum(axis=-1) > 30).mean()
        assert drawn > 0.01, f"only {drawn:.4f} of the 3D area drawn"
    changed = (np.abs(area[0] - area[1]).sum(axis=-1) > 30).mean()
    assert changed > 0.0005, f"the replay did not move ({changed:.5f} of the pixels changed)"
