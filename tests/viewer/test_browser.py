"""A real browser: headless Chromium opens the viser page and the replay scene renders.

ECOSYSTEM: wait for ``on_client_connect``, ask that client for a PNG render (RGBA, transparent
background), count drawn pixels. Chromium missing is a failure, not a skip (CI installs it).
"""

from __future__ import annotations

import contextlib
import io
import threading
import time

import numpy as np
import pytest
import viser

from mav.viewer.app import ViewerApp
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port

H, W = 360, 480


def drawn_share(img: np.ndarray) -> float:
    return float((img[..., 3] > 0).mean())


@pytest.mark.slow
def test_scene_renders_in_chromium_and_follows_the_step_slider(chromium, static_file):
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(static_file), epochs=1)
        connected = threading.Event()
        clients = []
        server.on_client_connect(lambda c: (clients.append(c), connected.set()))
        chromium(f"http://127.0.0.1:{server.get_port()}")
        assert connected.wait(60), "chromium did not connect to the viewer"
        client = clients[0]
        time.sleep(1.5)  # let the scene arrive and draw
        before = client.get_render(H, W, transport_format="png", timeout=30)
        assert before.shape == (H, W, 4)
        share = drawn_share(before)
        assert share > 0.01, f"only {share:.4f} of the pixels drawn"
        # follow the aircraft, then move it: the picture must change
        app.camera_dd.value = "follow MAV 1"
        app.step_slider.value = 5
        time.sleep(0.8)
        near = client.get_render(H, W, transport_format="png", timeout=30)
        app.step_slider.value = app.epoch.length
        time.sleep(0.8)
        after = client.get_render(H, W, transport_format="png", timeout=30)
        assert drawn_share(after) > 0.01
        changed = np.any(near != after, axis=-1).mean()
        assert changed > 0.01, f"only {changed:.4f} of the pixels changed with the step"
        # a negative control: an emptied scene draws nothing
        server.scene.reset()
        time.sleep(0.8)
        empty = client.get_render(H, W, transport_format="png", timeout=30)
        assert drawn_share(empty) < share / 5
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
