"""The 6-DoF flight beside the kinematic one (``--six-dof``): in the Rerun recording, in the viser
scene (growing with the step), in the HTML export's legend, and its user errors as one line."""

from __future__ import annotations

import numpy as np
import pytest
import rerun as rr
import viser
from typer.testing import CliRunner

from mav.cli import app
from mav.shared.individual import load_individual
from mav.viewer.replay import Replay, choose_starts
from mav.viewer.rrd import write_rrd
from mav.viewer.scene import ReplayScene
from mav.viewer.six_dof import fly_replay, six_dof_summary
from tests.viewer.conftest import free_port

runner = CliRunner()


@pytest.fixture(scope="module")
def replay(static_file) -> Replay:
    ind = load_individual(static_file)
    return fly_replay(Replay.build(ind, choose_starts(ind.experiment, epochs=2)))


def test_each_epoch_is_flown_again_from_its_own_start(replay):
    from mav.transfer import fly_epoch

    assert len(replay.six_dof) == len(replay.epochs) == 2
    exp, st = replay.experiment, replay.starts
    for e, (ep, six) in enumerate(zip(replay.epochs, replay.six_dof, strict=True)):
        np.testing.assert_allclose(six.pos_world[0, 0], ep.pos_world[0, 0], atol=1e-6)  # the same start
        assert six.pos_world.shape[:2] == six.bank_deg.shape == (1, six.steps[0] + 1)
        again = fly_epoch(replay.individual.genome_array, exp.scenario, exp.architecture, st.mav_pos[e, 0],
                          float(st.mav_azimuth_rad[e, 0]), st.target_pos[e], record=True)
        np.testing.assert_array_equal(again.path_gu, six.pos_world[0])  # nothing but fly_epoch's flight
    assert six_dof_summary(replay).startswith("6-DoF: ")


def test_the_recording_holds_the_6dof_path_and_bank_of_every_epoch(replay, tmp_path):
    path = write_rrd(replay, tmp_path / "six.rrd")
    chunks = list(rr.chunk.RrdReader(path).stream())
    for ep, six in zip(replay.epochs, replay.six_dof, strict=True):
        root = f"/epoch_{ep.index + 1}"
        rows = [c for c in chunks if c.entity_path == f"{root}/six_dof_path_1" and not c.is_static]
        steps = sorted(s for c in rows for s in c.to_record_batch().column("step").to_pylist())
        assert steps == list(range(six.length + 1))  # the path grows with the step
        bank = [c for c in chunks if c.entity_path == f"{root}/six_dof_bank/mav_1" and not c.is_static]
        assert sum(c.to_record_batch().num_rows for c in bank) == six.length + 1
        summary = [c for c in chunks if c.entity_path == f"{root}/summary"]
        text = str(summary[0].to_record_batch().column("TextDocument:text").to_pylist())
        assert six.summary in text


def test_the_scene_draws_the_6dof_path_up_to_the_step_and_all_of_it_at_the_end(replay):
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        scene = ReplayScene(server.scene, replay.experiment.scenario, chunk_steps=5, label=True)
        ep, six = replay.epochs[0], replay.six_dof[0]
        scene.set_epoch(ep, six)
        assert scene.six_dof_rows(0) == 1 and scene._six_tails[0] is not None
        t = min(ep.length - 1, 12)
        scene.set_step(t)
        assert scene.six_dof_rows(t) == min(six.length + 1, t + 1)
        chunks = scene._six_chunks[0]
        assert sum(h.visible for h in chunks) == sum((i + 1) * 5 < scene.six_dof_rows(t) for i in range(len(chunks)))
        scene.set_step(ep.length)
        assert scene.six_dof_rows(ep.length) == six.length + 1
        assert all(h.visible for h in chunks)
        assert six.summary in scene.status_line(ep.length)
        scene.set_epoch(ep)  # without: no 6-DoF path left
        assert scene._six_chunks == [] and scene._six_tails == []
    finally:
        server.stop()


def test_record_and_view_say_the_6dof_outcome(static_file, tmp_path):
    r = runner.invoke(app, ["record", str(static_file), "-o", str(tmp_path / "a.rrd"), "--epochs", "1",
                            "--six-dof"])
    assert r.exit_code == 0, r.output
    assert "6-DoF: " in r.output.splitlines()[-1]
    r = runner.invoke(app, ["view", str(static_file), "--html", str(tmp_path / "a.html"), "--epochs", "1",
                            "--six-dof"])
    assert r.exit_code == 0, r.output
    assert "6-DoF flight model" in (tmp_path / "a.html").read_text()  # the legend's line


@pytest.mark.parametrize("args, message", [
    (["--aircraft", "somewhere"], "--aircraft is for the 6-DoF flight: add --six-dof"),
    (["--six-dof", "--aircraft", "/nonexistent"], "/nonexistent"),
])
def test_bad_6dof_options_are_one_line(static_file, tmp_path, args, message):
    r = runner.invoke(app, ["record", str(static_file), "-o", str(tmp_path / "a.rrd"), "--epochs", "1", *args])
    assert r.exit_code != 0
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], r.output
    assert "Traceback" not in r.output and not (tmp_path / "a.rrd").exists()


def test_a_city_is_refused_with_what_the_6dof_model_flies(city_file, tmp_path):
    r = runner.invoke(app, ["record", str(city_file), "-o", str(tmp_path / "a.rrd"), "--six-dof"])
    assert r.exit_code != 0
    lines = [line for line in r.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "the static target and the team in the empty box" in lines[0], r.output


def test_a_team_flies_four_aircraft_each_drawn_and_recorded(team_file, tmp_path):
    ind = load_individual(team_file)
    replay = fly_replay(Replay.build(ind, choose_starts(ind.experiment, epochs=1)))
    six = replay.six_dof[0]
    M = ind.experiment.scenario.team_size
    assert six.pos_world.shape == (M, six.length + 1, 3) and len(six.endings) == M
    np.testing.assert_allclose(six.pos_world[:, 0], replay.epochs[0].pos_world[:, 0], atol=1e-6)
    assert six.summary.startswith(f"6-DoF: {six.outcome.replace('_', ' ')} after {six.length} steps (MAV 1: ")
    chunks = list(rr.chunk.RrdReader(write_rrd(replay, tmp_path / "team.rrd")).stream())
    entities = {c.entity_path for c in chunks}
    assert {f"/epoch_1/six_dof_path_{m + 1}" for m in range(M)} <= entities
    assert {f"/epoch_1/six_dof_bank/mav_{m + 1}" for m in range(M)} <= entities


def test_a_perturbed_champion_is_replayed_in_the_papers_model_beside_the_6dof_flight():
    """``--six-dof`` on a champion evolved with perturbations (docs/model.md §14.5): both paths in the
    paper's model, as mav transfer compares them; without it, its own perturbed scenario."""
    from pathlib import Path

    from mav.viewer.app import build_replay
    from mav.viewer.replay import open_source

    src = open_source(Path(__file__).resolve().parents[2] / "saved_individuals" / "transfer_arch5.json")
    assert build_replay(src, epochs=1, seed=1).experiment.scenario.perturbed
    both = build_replay(src, epochs=1, seed=1, six_dof="")
    assert not both.experiment.scenario.perturbed and len(both.six_dof) == 1
