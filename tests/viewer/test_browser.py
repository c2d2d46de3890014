"""A real browser: headless Chromium opens the viser page and the replay scene renders.

ECOSYSTEM: wait for ``on_client_connect``, ask that client for a PNG render (RGBA, transparent
background), count drawn pixels. Chromium missing is a failure, not a skip (CI installs it).
"""

from __future__ import annotations

import contextlib
import io
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import viser

from mav.viewer.app import ViewerApp, overview_camera
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port

H, W = 360, 480


SCREENS = Path("/tmp/mav-screens")
"""A copy of the screenshots for a human to look at (the tests' own copies are in their tmp dirs)."""


def drawn_share(img: np.ndarray) -> float:
    return float((img[..., 3] > 0).mean())


def subject_box_share(img: np.ndarray) -> float:
    """Share of the frame covered by the bounding box (5th-95th percentile of rows and columns) of
    the coloured pixels: paths, aircraft, target, start. The box, the grid and the drop lines are
    grey, and the percentiles ignore the few pixels of the axes marker at the origin."""
    rgb = img[..., :3].astype(int)
    colored = (img[..., 3] > 0) & ((rgb.max(axis=-1) - rgb.min(axis=-1)) > 60)
    ys, xs = np.nonzero(colored)
    if len(ys) < 20:
        return 0.0
    y0, y1 = np.percentile(ys, [5, 95])
    x0, x1 = np.percentile(xs, [5, 95])
    return float((y1 - y0 + 1) * (x1 - x0 + 1) / (img.shape[0] * img.shape[1]))


def save_screen(img: np.ndarray, path: Path) -> None:
    from PIL import Image

    Image.fromarray(img).save(path)
    SCREENS.mkdir(exist_ok=True)
    shutil.copy(path, SCREENS / path.name)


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


@pytest.mark.slow
def test_overview_camera_frames_the_flight_in_a_screenshot(chromium, static_file, tmp_path):
    """The overview fills a good share of the frame with the flight (the old whole-box view left it a
    speck); the screenshot is saved (tmp dir, and /tmp/mav-screens/ for a person to look at)."""
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(static_file), epochs=1)
        app.step_slider.value = app.epoch.length  # the whole flight drawn
        connected = threading.Event()
        clients = []
        server.on_client_connect(lambda c: (clients.append(c), connected.set()))
        chromium(f"http://127.0.0.1:{server.get_port()}")
        assert connected.wait(60), "chromium did not connect to the viewer"
        client = clients[0]
        app.camera_dd.value = "overview"
        time.sleep(2.0)
        framed = client.get_render(H, W, transport_format="png", timeout=30)
        save_screen(framed, tmp_path / "overview.png")
        # the same scene from a camera that frames the whole box (what the overview used to be)
        pos, look = overview_camera(app.replay.experiment.scenario)
        with client.atomic():
            client.camera.position, client.camera.look_at = tuple(2.0 * pos - look), tuple(look)
        time.sleep(1.5)
        far = client.get_render(H, W, transport_format="png", timeout=30)
        save_screen(far, tmp_path / "whole-box.png")
        near_share, far_share = subject_box_share(framed), subject_box_share(far)
        print(f"flight's bounding box: {near_share:.3f} of the frame (whole box: {far_share:.3f})")
        assert near_share > 0.08, f"the flight covers only {near_share:.3f} of the frame"
        assert near_share > 3 * far_share
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
