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

    from mav.viewer.scene import MAV_COLORS, to_scene

    app = ViewerApp(server, open_source(static_file), epochs=1)
    ep, sc = app.epoch, app.scene
    for t in (0, 7, ep.length, 45, 44, 40, 1, 60, ep.length // 2):
        app.step_slider.value = t
        nodes = [h for h in sc._chunks[0] if h.visible] + [sc._tails[0]]
        pts = np.concatenate([h.points.reshape(-1, 2, 3) for h in nodes])
        cols = np.concatenate([np.broadcast_to(np.asarray(h.colors), h.points.shape) for h in nodes])
        pts = pts[np.all(cols[:, 0] == MAV_COLORS[0], axis=1)]  # the path itself, not its altitude cues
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


def test_path_pieces_carry_a_floor_shadow_and_drop_lines(server, static_file):
    """The altitude cue: each drawn piece of path has its shadow at y = 0 and a vertical drop line
    from the path to the floor; the aircraft's own drop line moves with it."""
    import numpy as np

    from mav.viewer.scene import SHADOW_COLOR, to_scene

    app = ViewerApp(server, open_source(static_file), epochs=1)
    t = app.epoch.length // 2
    app.step_slider.value = t
    tail = app.scene._tails[0]
    pts, cols = tail.points, np.broadcast_to(np.asarray(tail.colors), tail.points.shape)
    shadow = pts[np.all(cols[:, 0] == SHADOW_COLOR, axis=1)]
    assert len(shadow) and np.allclose(shadow[..., 1], 0.0)
    p = to_scene(app.epoch.pos_world[0, t])
    drop = pts[-1]
    np.testing.assert_allclose(drop[0], p, atol=1e-5)
    np.testing.assert_allclose(drop[1], [p[0], 0.0, p[2]], atol=1e-5)


def test_charts_have_steps_on_x_and_a_marker_at_the_current_step(server, static_file):
    """uPlot's x is Unix time by default: the charts turn that off; a 'now' series marks the step."""
    import numpy as np

    app = ViewerApp(server, open_source(static_file), epochs=1)
    for plot in (app.dist_plot, app.out_plot):
        assert plot.scales["x"]["time"] is False
        assert plot.axes[0]["label"] == "step"
    t = app.epoch.length // 3
    app.step_slider.value = t
    for plot in (app.dist_plot, app.out_plot):
        assert plot.series[-1]["label"] == "now"
        marker = plot.data[-1]
        assert np.flatnonzero(np.isfinite(marker)).tolist() == [t]
        np.testing.assert_array_equal(plot.data[0], np.arange(app.epoch.n_steps))


def test_overview_camera_frames_the_flights_not_the_whole_box(server, static_file):
    """The overview looks at the centre of the epochs' paths, from a distance set by their extent."""
    import numpy as np

    from mav.viewer.app import flight_bounds, overview_camera
    from mav.viewer.scene import SCENE_PER_GU

    app = ViewerApp(server, open_source(static_file), epochs=2)
    sc = app.replay.experiment.scenario
    lo, hi = flight_bounds(sc, app.replay.epochs)
    pos, look = overview_camera(sc, app.replay.epochs)
    np.testing.assert_allclose(look, (lo + hi) / 2 * SCENE_PER_GU)
    box_pos, _ = overview_camera(sc)
    flight_extent = np.linalg.norm(hi - lo)
    box_extent = np.linalg.norm(np.array([sc.world.size_x_gu, sc.world.size_y_gu, sc.world.size_z_gu]))
    ratio = np.linalg.norm(pos - look) / np.linalg.norm(box_pos - overview_camera(sc)[1])
    assert ratio == pytest.approx(max(flight_extent, 0) / box_extent, rel=0.05)
    # the page opens on the overview of the first epoch; choosing "overview" frames the current one
    first = overview_camera(sc, app.replay.epochs[:1])[1]
    assert tuple(server.initial_camera.look_at) == pytest.approx(tuple(first))


def test_legend_explains_the_markers(server, team_file):
    app = ViewerApp(server, open_source(team_file), epochs=1)
    text = app.legend.content
    for words in ("start", "target", "damaged", "shadow", "drop lines", "one colour per MAV"):
        assert words in text
