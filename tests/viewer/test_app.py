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
    assert f"ended: <b>{ep.outcome_words}</b>" in text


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
    app.tick(0.5)  # 0.5 s at the default 50 steps/s
    assert app.scene.step == min(25, app.epoch.length)
    app.toggle_play()
    app.tick(1.0)
    assert app.scene.step == min(25, app.epoch.length)  # paused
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


def test_the_page_opens_on_the_overview_of_the_epoch_shown_first(server, static_file):
    """The initial camera is the shared overview (camera.py) of the first epoch shown, for a typical
    window until a browser reports its own."""
    from mav.viewer.camera import overview_camera

    app = ViewerApp(server, open_source(static_file), epochs=2)
    pos, look = overview_camera(app.replay.experiment.scenario, [app.epoch], mav_scale=app.scene.mav_scale)
    assert tuple(server.initial_camera.look_at) == pytest.approx(tuple(look))
    assert tuple(server.initial_camera.position) == pytest.approx(tuple(pos))


def test_legend_explains_the_markers(server, team_file):
    app = ViewerApp(server, open_source(team_file), epochs=1)
    text = app.legend.content
    for words in ("start", "target", "damaged", "shadow", "drop lines", "one colour per MAV"):
        assert words in text


def test_default_playback_speed_is_50_steps_per_second(server, static_file):
    """A 300-step epoch plays in 6 s by default (200 steps/s ended it in 1.5 s); the control stays."""
    import inspect

    from mav.viewer import app as app_module
    from mav.viewer.cli import view_command
    from mav.viewer.html import replay_html

    app = ViewerApp(server, open_source(static_file), epochs=1)
    assert app.speed_dd.value == "50" and "200" in app.speed_dd.options
    assert inspect.signature(view_command).parameters["speed"].default == 50
    assert inspect.signature(app_module.serve).parameters["speed"].default == 50
    assert inspect.signature(replay_html).parameters["speed"].default == 50
    app.toggle_play()
    app.tick(1.0)
    assert app.scene.step == 50


def test_distance_chart_has_a_fixed_y_range_from_the_epochs_distances(server, team_file):
    """The 'now' marker is NaN but at one step, which breaks uPlot's automatic y-range (the chart
    went blank at every step but 0): the chart's range is set from the epoch's distances instead."""
    import numpy as np

    app = ViewerApp(server, open_source(team_file), epochs=3)
    for e in range(3):
        app.epoch_dd.value = app.epoch_dd.options[e]
        app.step_slider.value = app.epoch.length // 2
        y = app.dist_plot.scales["y"]
        top = float(np.nanmax(app.epoch.dist_gu))
        assert y["auto"] is False and y["range"][0] == 0.0
        assert top <= y["range"][1] <= 1.1 * top
        assert app.dist_plot.scales["x"]["time"] is False


def test_team_panel_has_spaced_columns_coloured_mav_headers_and_unbroken_counts(server, team_file):
    """D7: every cell is padded and unbreakable (no "MAV 2MAV 3", no "+1.000-0.972"); each MAV's
    header carries its path colour; "0 half-successes" is written out and kept on one line."""
    import re

    from mav.viewer.app import _rgb_css
    from mav.viewer.scene import MAV_COLORS

    app = ViewerApp(server, open_source(team_file), epochs=2)
    app.step_slider.value = app.epoch.length // 2
    text = app.panel.content
    for m in range(4):
        assert f'<span style="color:{_rgb_css(MAV_COLORS[m])}">■</span>&nbsp;MAV&nbsp;{m + 1}</th>' in text
    cells = re.findall(r'<t[dh] style="([^"]*)"', text)
    assert cells and all("padding:1px 6px" in c for c in cells)
    numbers = re.findall(r'<td style="([^"]*)">[+-]\d\.\d{3}</td>', text)
    assert numbers and all("white-space:nowrap" in c for c in numbers)
    assert '<span style="white-space:nowrap">0 half\\-successes</span>' in app.title.content
    assert app.replay.summary().endswith("2/2 epochs successful, 0 half-successes")


def test_a_champion_whose_first_epoch_fails_opens_on_its_first_success(server):
    """D8: city_quarter_arch10's first validation epoch fires away at once; the viewer opens on
    epoch 2, says why, and the list still offers every epoch with its outcome."""
    from tests.viewer.conftest import SAVED

    app = ViewerApp(server, open_source(SAVED / "city_quarter_arch10.json"))
    assert app.epoch.index == 1 and app.epoch_dd.value == app.epoch_dd.options[1]
    assert app.epoch_dd.options[0] == "1: failed (fired away from the target) after 1 step"
    assert app.epoch_dd.options[1].startswith("2: success after ")
    assert app.epoch_note.visible
    assert "Opened on epoch 2, the first successful one" in app.epoch_note.content
    assert "after 1 step" in app.epoch_note.content
    assert app.step_slider.max == app.epoch.length
    app.epoch_dd.value = app.epoch_dd.options[0]
    assert "fired away from the target at step 1" in app.panel.content


def test_every_text_counts_steps_the_same_way(server, static_file, team_file):
    """D8: step t is the state after t steps. A MAV that fires in the epoch's last step is flying
    at step N - 1 (its end unit at +1) and has hit at step N: "Step N / N", "hit the target at
    step N", "after N steps" agree (they said 286 / 286 against "at step 285")."""
    app = ViewerApp(server, open_source(static_file), epochs=1)
    ep = app.epoch
    N = ep.length
    assert app.epoch_dd.value.endswith(f"after {N} steps")
    app.step_slider.value = N
    text = app.panel.content
    assert f"Step {N} / {N}" in text and f"MAV 1 hit the target at step {N})" in text
    assert app.scene.status_line(N).startswith(f"epoch 1  step {N}/{N}")
    app.step_slider.value = N - 1
    assert ep.status(0, N - 1) == "flying" and ep.thinks(0, N - 1)
    assert "+1.000</td></tr></table>" in app.panel.content  # out: end, the last row, fires
    # a team: every MAV's ending step is the first step at which it is no longer flying
    team = ViewerApp(server, open_source(team_file), epochs=1)
    tep = team.epoch
    team.step_slider.value = tep.length
    for m in range(tep.n_mavs):
        k = int(tep.ended_at[m])
        if tep.ending_name(m) == "still_flying":
            assert f"MAV {m + 1} still flying" in team.panel.content and k == tep.length
            continue
        assert f"MAV {m + 1} {tep.ending_words(m)} at step {k}" in team.panel.content
        assert tep.status(m, k - 1) == "flying" and tep.status(m, k) == tep.ending_words(m)


def test_inputs_and_outputs_carry_their_meaning_as_hints(server, team_file):
    """D13: each input and output name in the panel has a tooltip with its meaning, and the folder
    "What the inputs and outputs mean" lists them all."""
    import html as html_module

    from mav.viewer.replay import input_meanings, output_meanings

    app = ViewerApp(server, open_source(team_file), epochs=1)
    exp = app.replay.experiment
    text = app.panel.content
    pairs = list(zip(app.replay.input_names, input_meanings(exp), strict=True))
    pairs += list(zip(app.replay.output_names, output_meanings(exp), strict=True))
    for name, meaning in pairs:
        assert f'title="{html_module.escape(f"{name}: {meaning}", quote=True)}"' in text
        assert html_module.escape(meaning) in app.meanings.content
    assert "teammate_near" in app.meanings.content and "within 60 GU" in app.meanings.content
