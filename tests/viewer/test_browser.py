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

from mav.viewer.app import ViewerApp
from mav.viewer.camera import overview_camera
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port, run_devtools

H, W = 360, 480


SCREENS = Path("/tmp/mav-screens")
"""A copy of the screenshots for a human to look at (the tests' own copies are in their tmp dirs)."""


def drawn_share(img: np.ndarray) -> float:
    return float((img[..., 3] > 0).mean())


def subject_box_share(start: np.ndarray, end: np.ndarray, mask: tuple[float, float, float] | None = None) -> float:
    """Share of the frame covered by the bounding box (1st-99th percentile of rows and columns) of
    what the flight draws in colour: the coloured pixels that differ between two renders from one
    camera at the epoch's first and last step (the path, the aircraft's two places). The box, the
    target, the city and the axes marker are the same in both; the grey grid, the shadows and the
    drop lines do not count (a far grid's fine lines alias differently from render to render), nor
    pixels within ``mask`` = (x, y, radius), where the axes marker at the origin is (it aliases too)."""
    def coloured(img: np.ndarray) -> np.ndarray:
        rgb = img[..., :3].astype(int)
        return (rgb.max(axis=-1) - rgb.min(axis=-1)) > 50

    changed = (np.abs(start.astype(int) - end.astype(int)).sum(axis=-1) > 30) & (coloured(start) | coloured(end))
    if mask is not None:
        x, y, r = mask
        yy, xx = np.mgrid[: changed.shape[0], : changed.shape[1]]
        changed &= (xx - x) ** 2 + (yy - y) ** 2 > r**2
    ys, xs = np.nonzero(changed)
    if len(ys) < 20:
        return 0.0
    y0, y1 = np.percentile(ys, [1, 99])
    x0, x1 = np.percentile(xs, [1, 99])
    return float((y1 - y0 + 1) * (x1 - x0 + 1) / changed.size)


def render_when(client, ok, *, deadline_s: float = 30.0) -> np.ndarray:
    """The browser's render once ``ok(render)`` holds and the next render agrees with it (the scene's
    messages have arrived and drawn: polled, not slept), or the last render at the deadline."""
    end = time.monotonic() + deadline_s
    prev = None
    while True:
        img = client.get_render(H, W, transport_format="png", timeout=30)
        if prev is not None and ok(prev) and np.any(img != prev, axis=-1).mean() < 0.002:
            return img
        if time.monotonic() > end:
            return img
        prev = img
        time.sleep(0.05)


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
        before = render_when(client, lambda img: drawn_share(img) > 0.01)  # the scene has arrived and drawn
        assert before.shape == (H, W, 4)
        share = drawn_share(before)
        assert share > 0.01, f"only {share:.4f} of the pixels drawn"

        def moved_from(old):
            return lambda img: np.any(img != old, axis=-1).mean() > 0.01

        # follow the aircraft, then move it: the picture must change
        app.camera_dd.value = "follow MAV 1"
        app.step_slider.value = 5
        near = render_when(client, moved_from(before))
        app.step_slider.value = app.epoch.length
        after = render_when(client, moved_from(near))
        assert drawn_share(after) > 0.01
        changed = np.any(near != after, axis=-1).mean()
        assert changed > 0.01, f"only {changed:.4f} of the pixels changed with the step"
        # a negative control: an emptied scene draws nothing
        server.scene.reset()
        empty = render_when(client, lambda img: drawn_share(img) < share / 5)
        assert drawn_share(empty) < share / 5
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


@pytest.mark.slow
def test_overview_camera_frames_the_flight_in_a_screenshot(chromium, static_file, tmp_path):
    """The overview fills a good share of the window's free part (left of the panel) with the flight
    (the old whole-box view left it a speck); the screenshot is saved (tmp dir, and /tmp/mav-screens/
    for a person to look at)."""
    import asyncio

    from mav.viewer.camera import PANEL_PX, project

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(static_file), epochs=1)
        port, clients, connected = _viewer_in_chromium(chromium, server, 1440, 900)
        h, w = 450, 720  # the window's shape, at half its size

        async def body(dt):
            await _set_viewport(dt, 1440, 900)
            assert await asyncio.to_thread(connected.wait, 60), "chromium did not connect to the viewer"
            client = clients[0]
            for _ in range(40):  # until the browser reports the emulated window's shape
                if abs(client.camera.aspect - 1.6) < 0.01:
                    break
                await asyncio.sleep(0.25)
            app.camera_dd.value = "overview"
            # the same scene from a camera that frames the whole box (what the overview used to be)
            box_pos, box_look = overview_camera(app.replay.experiment.scenario)

            async def settled_render() -> np.ndarray:
                """A render once two in a row agree: camera and scene messages have all arrived."""
                prev = None
                for _ in range(12):
                    await asyncio.sleep(0.5)
                    img = await asyncio.to_thread(client.get_render, h, w, transport_format="png", timeout=30)
                    if prev is not None and np.any(img != prev, axis=-1).mean() < 0.002:
                        return img
                    prev = img
                return img

            renders = {"cameras": {"overview": (client.camera.position.copy(), client.camera.look_at.copy()),
                                   "whole-box": (box_pos, box_look)}}
            for name in ("overview", "whole-box"):
                if name == "whole-box":
                    with client.atomic():
                        client.camera.position, client.camera.look_at = tuple(box_pos), tuple(box_look)
                for t in (0, app.epoch.length):
                    app.step_slider.value = t
                    renders[name, t] = await settled_render()
            return renders

        renders = run_devtools(port, body)
        end = app.epoch.length
        save_screen(renders["overview", end], tmp_path / "overview.png")
        save_screen(renders["whole-box", end], tmp_path / "whole-box.png")
        free = round(w * (1 - PANEL_PX / 1440))  # the part of the render the panel leaves free

        def share(name: str) -> float:
            # the axes marker: the origin and its three 100-GU axes, in pixels
            ndc = project(np.vstack([np.zeros(3), 100.0 * np.eye(3)]), *renders["cameras"][name], aspect=w / h)
            px = np.stack([(ndc[:, 0] + 1) / 2 * w, (1 - ndc[:, 1]) / 2 * h], axis=1)
            origin = (px[0, 0], px[0, 1], float(np.linalg.norm(px[1:] - px[0], axis=1).max()) + 8.0)
            return subject_box_share(renders[name, 0][:, :free], renders[name, end][:, :free], origin)

        near_share, far_share = share("overview"), share("whole-box")
        print(f"flight's bounding box: {near_share:.3f} of the free frame (whole box: {far_share:.3f})")
        assert near_share > 0.12, f"the flight covers only {near_share:.3f} of the frame"
        assert near_share > 3 * far_share
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _viewer_in_chromium(chromium, server, width: int, height: int):
    """Open the viewer in headless Chromium with a ``width`` x ``height`` viewport (DevTools port
    returned); the first client and its connection event."""
    from tests.viewer.conftest import free_port

    connected = threading.Event()
    clients = []
    server.on_client_connect(lambda c: (clients.append(c), connected.set()))
    port = free_port()
    chromium(f"http://127.0.0.1:{server.get_port()}", f"--window-size={width},{height + 200}",
             f"--remote-debugging-port={port}")
    return port, clients, connected


async def _set_viewport(dt, width: int, height: int) -> None:
    await dt.call("Emulation.setDeviceMetricsOverride", width=width, height=height, deviceScaleFactor=1,
                  mobile=False)


_CHARTS = """JSON.stringify(Object.values(window.__viserTestpoints?.uplots ?? {}).map(({chart: u}) => {
  const c = u.ctx.canvas, img = u.ctx.getImageData(0, 0, c.width, c.height).data;
  let curve = 0;  // pixels of MAV 1's colour, rgb(40, 110, 230)
  for (let i = 0; i < img.length; i += 4)
    if (Math.abs(img[i] - 40) < 45 && Math.abs(img[i + 1] - 110) < 45 && Math.abs(img[i + 2] - 230) < 45
        && img[i + 3] > 128) curve++;
  return {title: u.root.querySelector('.u-title')?.textContent ?? '', y: [u.scales.y.min, u.scales.y.max],
          curve: curve};
}))"""


@pytest.mark.slow
def test_distance_chart_draws_its_curve_at_later_steps(chromium, static_file):
    """D3: uPlot's automatic y-range broke on the NaN-filled 'now' marker, so the distance chart lost
    its curve and y-ticks at every step but 0. Read from the page: the chart's y-scale (uPlot's own,
    through viser's test point) covers the distances, and the canvas holds the curve's colour."""
    import asyncio

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(static_file), epochs=1)
        port, _, connected = _viewer_in_chromium(chromium, server, 1440, 900)
        top = float(np.nanmax(app.epoch.dist_gu))

        async def body(dt):
            await _set_viewport(dt, 1440, 900)
            assert await asyncio.to_thread(connected.wait, 60), "chromium did not connect to the viewer"
            seen = {}
            for t in (0, 120, app.epoch.length):
                app.step_slider.value = t
                chart = None
                for _ in range(40):  # until the chart has redrawn with its curve (or 20 s)
                    await asyncio.sleep(0.5)
                    charts = await dt.value(_CHARTS) or []
                    chart = next((c for c in charts if c["title"].startswith("distance")), None)
                    if chart and chart["y"][0] is not None and chart["curve"] > 50:
                        break
                seen[t] = chart
            return seen

        seen = run_devtools(port, body)
        print({t: (c["y"], c["curve"]) for t, c in seen.items() if c})
        for t, chart in seen.items():
            assert chart is not None, "no distance chart in the page"
            y0, y1 = chart["y"]
            assert y0 is not None and y1 is not None, f"step {t}: the chart has no y-range {chart['y']}"
            assert y0 <= 0.0 and top <= y1 <= 1.2 * top, (t, chart["y"], top)
            assert chart["curve"] > 50, f"step {t}: the curve is not drawn ({chart['curve']} pixels)"
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _orange(img: np.ndarray) -> np.ndarray:
    """Pixels of the target's colour, rgb(245, 170, 0), lit or shaded."""
    r, g, b = (img[..., i].astype(float) for i in range(3))
    return (r > 120) & (g > 0.55 * r) & (g < 0.82 * r) & (b < 0.35 * r)


@pytest.mark.slow
@pytest.mark.parametrize("width, height", [(1440, 900), (1440, 1600)])
def test_city_overview_shows_the_target_whole_and_left_of_the_panel(chromium, city_file, tmp_path, width, height):
    """D9: at the end of city_arch5's first epoch the target and aircraft sat half out of the frame at
    the top, and a tall window cut the target off on the left. In the browser's own render of the
    overview: the target is drawn where the camera's projection puts it, clear of every edge and of
    the control panel."""
    import asyncio

    from mav.viewer.camera import PANEL_PX, project

    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = ViewerApp(server, open_source(city_file), epochs=1)
        app.step_slider.value = app.epoch.length
        port, clients, connected = _viewer_in_chromium(chromium, server, width, height)

        def target(img, pos, look):
            """Where the camera's projection puts the target, and the target's pixels (xs, ys)."""
            (x, y), = project(app.epoch.target_pos_world[-1][None], pos, look, aspect=width / height)
            mask = _orange(img)
            mask[:, width - PANEL_PX :] = False  # the panel (its charts have orange series)
            mask[height - 80 :, :80] = False  # viser's orientation gizmo (a yellow centre)
            ys, xs = np.nonzero(mask)
            return np.array([(x + 1) / 2 * width, (1 - y) / 2 * height]), xs, ys

        def drawn_where_projected(img, pos, look) -> bool:
            want, xs, ys = target(img, pos, look)
            return len(xs) > 30 and np.linalg.norm(np.array([xs.mean(), ys.mean()]) - want) < 0.04 * width

        async def body(dt):
            await _set_viewport(dt, width, height)
            assert await asyncio.to_thread(connected.wait, 60), "chromium did not connect to the viewer"
            cam = clients[0].camera
            for _ in range(40):  # until the browser reports the emulated window's shape
                if abs(cam.aspect - width / height) < 0.01:
                    break
                await asyncio.sleep(0.25)
            app.camera_dd.value = "overview"  # framed for that window
            await dt.value("JSON.stringify(document.querySelectorAll('.mantine-Notification-closeButton')"
                           ".forEach(b => b.click()))")  # the software-rendering notice
            prev = None
            for _ in range(80):  # polled: the overview has drawn and two screenshots agree (or 20 s)
                await asyncio.sleep(0.25)
                img, pos, look = await dt.screenshot(), cam.position.copy(), cam.look_at.copy()
                if (prev is not None and drawn_where_projected(img, pos, look)
                        and np.any(img != prev, axis=-1).mean() < 0.002):
                    break
                prev = img
            return img, pos, look

        img, pos, look = run_devtools(port, body)
        save_screen(img, tmp_path / f"city-overview-{width}x{height}.png")
        H_px, W_px = img.shape[:2]
        assert (W_px, H_px) == (width, height)
        want, xs, ys = target(img, pos, look)
        assert len(xs) > 30, f"the target is not in the picture ({len(xs)} pixels)"
        got = np.array([xs.mean(), ys.mean()])
        assert np.linalg.norm(got - want) < 0.04 * width, (got, want)
        assert xs.min() > 2 and ys.min() > 2 and ys.max() < height - 3, "the target touches an edge"
        assert xs.max() < width - PANEL_PX - 2, "the target is under the control panel"
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
