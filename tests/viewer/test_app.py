"""The live viewer's logic without a browser: GUI controls drive the scene (ECOSYSTEM: setting a
slider's value runs its callbacks)."""

from __future__ import annotations

import contextlib
import io

import pytest
import viser

from mav.viewer.app import ViewerApp
from mav.viewer.replay import open_source
from tests.viewer.conftest import free_port


@pytest.fixture()
def server():
    with contextlib.redirect_stdout(io.StringIO()):
        s = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        yield s
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            s.stop()


def test_step_slider_poses_the_scene_and_fills_the_panel(server, static_file):
    app = ViewerApp(server, open_source(static_file), epochs=2)
    ep = app.epoch
    t = ep.length // 2
    app.step_slider.value = t
    assert app.scene.step == t
    mav = app.scene._mavs[0]
    assert tuple(round(v, 4) for v in mav.position) == tuple(round(float(v) * 0.01, 4) for v in ep.pos_world[0, t])
    text = app.panel_text()
    assert f"Step {t} / {ep.length}" in text
    assert f"{ep.dist_gu[0, t]:.1f}" in text
    for name in ("psi", "theta", "phi", "distance", "yaw", "pitch", "roll", "end"):
        assert name in text
    assert f"ended: **{ep.outcome_name}**" in text


def test_epoch_choice_play_and_camera(server, team_file):
    app = ViewerApp(server, open_source(team_file), epochs=3)
    app.epoch_dd.value = app.epoch_dd.options[2]
    assert app.epoch.index == 2 and app.scene.step == 0
    assert app.step_slider.max == app.epoch.length
    n_nodes = len(server.scene._handle_from_node_name)
    app.epoch_dd.value = app.epoch_dd.options[1]
    app.epoch_dd.value = app.epoch_dd.options[2]
    assert len(server.scene._handle_from_node_name) == n_nodes  # switching epochs leaks no nodes
    app.toggle_play()
    app.tick(0.5)  # 0.5 s at the default 200 steps/s
    assert app.scene.step == min(100, app.epoch.length)
    app.toggle_play()
    app.tick(1.0)
    assert app.scene.step == min(100, app.epoch.length)  # paused
    app.camera_dd.value = "follow MAV 2"
    assert app._followed() == 1
    assert "MAV 2" in app.out_plot.title
    app.step_slider.value = app.epoch.length
    assert "Epoch 3 ended" in app.panel_text()


def test_run_directory_generation_choice(server, run_dir):
    app = ViewerApp(server, open_source(run_dir), epochs=2)
    assert app.individual_dd.options == ("champion", "generation 0", "generation 40")
    app.individual_dd.value = "generation 0"
    assert app.replay.individual.generation == 0
    assert "generation 0" in app.title.content


def test_drawn_path_is_the_flight_up_to_the_step_forwards_and_backwards(server, static_file):
    """Visible path chunks plus the tail draw exactly rows 0..t of the flight, whatever the order
    in which steps are shown."""
    import numpy as np

    from mav.viewer.scene import to_scene

    app = ViewerApp(server, open_source(static_file), epochs=1)
    ep, sc = app.epoch, app.scene
    for t in (0, 7, ep.length, 45, 44, 40, 1, 60, ep.length // 2):
        app.step_slider.value = t
        segs = [h.points for h in sc._chunks[0] if h.visible] + [sc._tails[0].points]
        pts = np.concatenate([s.reshape(-1, 2, 3) for s in segs])
        if t > 0:  # a tail that starts at t is one zero-length segment: nothing drawn
            pts = pts[np.linalg.norm(pts[:, 1] - pts[:, 0], axis=1) > 0]
        expected = to_scene(ep.pos_world[0, : t + 1])
        if t == 0:
            assert len(pts) == 1 and np.allclose(pts[0], expected[0])
            continue
        want = np.stack([expected[:-1], expected[1:]], axis=1)
        want = want[np.linalg.norm(want[:, 1] - want[:, 0], axis=1) > 0]  # the end unit's step: no move
        assert len(pts) == len(want) >= t - 1  # one segment per step flown
        np.testing.assert_allclose(pts, want, atol=1e-5)


def test_reload_finds_generations_saved_since_the_start(server, run_dir):
    """A run that is still evolving: the reload button offers the generation-bests saved since."""
    import shutil

    app = ViewerApp(server, open_source(run_dir), epochs=1)
    assert app.reload_btn.visible
    shutil.copy(run_dir / "bests" / "gen_000040.json", run_dir / "bests" / "gen_000050.json")
    app.reload_source()
    assert "generation 50" in app.individual_dd.options
    app.individual_dd.value = "generation 50"
    assert app.replay.label == "generation 50"
