"""The replay library: same outcomes as evaluation, consistent arrays, one frame convention."""

from __future__ import annotations

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.errors import MavError
from mav.shared.evaluate import evaluate, evaluation_starts, validation_starts
from mav.shared.individual import load_individual
from mav.viewer.replay import (
    Replay,
    choose_starts,
    open_source,
    quat_wxyz_from_frame,
    world_from_body,
)


@pytest.mark.parametrize("name", ["static_file", "team_file", "evasive_file", "city_file"])
def test_replay_reproduces_evaluate_outcomes(name, request):
    """Replaying on the same epochs gives evaluate's endings, successes and half-successes."""
    ind = load_individual(request.getfixturevalue(name))
    starts = validation_starts(ind.experiment).subset(slice(0, 12))
    replay = Replay.build(ind, starts)
    ev = evaluate(ind.genome_array, ind.experiment, starts)
    assert replay.successes == ev.successes
    assert replay.half_successes == ev.half_successes
    counts = replay.ending_counts()
    for ending, n in ev.endings.items():
        assert counts[ending] == n, ending
    assert [ep.outcome for ep in replay.epochs] == ev.per_epoch_outcome
    assert replay.successes > 0  # the shipped champions do succeed: the test is not vacuous


def test_replay_on_fresh_epochs_matches_evaluate(static_file):
    """--epochs N --seed S replays the epochs `evaluation_starts` draws, with the same outcomes."""
    ind = load_individual(static_file)
    starts = choose_starts(ind.experiment, epochs=10, seed=3)
    np.testing.assert_array_equal(starts.mav_pos, evaluation_starts(ind.experiment, epochs=10, seed=3).mav_pos)
    replay = Replay.build(ind, starts)
    ev = evaluate(ind.genome_array, ind.experiment, starts)
    assert replay.successes == ev.successes
    assert [ep.outcome for ep in replay.epochs] == ev.per_epoch_outcome


def test_epoch_arrays_are_consistent_with_the_kernel_result(team_file):
    """Rows 0..length per epoch; starts and d_start agree; ended MAVs keep their final state."""
    ind = load_individual(team_file)
    starts = choose_starts(ind.experiment, epochs=5)
    replay = Replay.build(ind, starts)
    sc = ind.experiment.scenario
    for e, ep in enumerate(replay.epochs):
        T = int(replay.result.length[0, e])
        assert ep.length == T and ep.pos_world.shape == (sc.team_size, T + 1, 3)
        np.testing.assert_allclose(ep.pos_world[:, 0], starts.mav_pos[e])
        np.testing.assert_allclose(ep.dist_gu[:, 0], replay.result.d_start[0, e])
        np.testing.assert_allclose(ep.target_pos_world[0], starts.target_pos[e])
        # the body frame stays orthonormal in every row, including the filled ones
        np.testing.assert_allclose(np.linalg.norm(ep.fwd_world, axis=-1), 1.0, atol=1e-9)
        np.testing.assert_allclose(np.einsum("mti,mti->mt", ep.fwd_world, ep.up_world), 0.0, atol=1e-9)
        for m in range(ep.n_mavs):
            s = int(ep.end_step[m])
            # after its end a MAV does not move, and the last row is where it ended
            assert np.ptp(ep.pos_world[m, s:], axis=0).max() < 1e-9
            assert ep.status(m, T) == ("flying" if ep.ending[m] == K.FLYING else ep.ending_words(m))
            if s > 0:
                assert ep.status(m, s - 1) == "flying"
            # flying MAVs move by exactly the speed per step
            if s > 1:
                steps = np.linalg.norm(np.diff(ep.pos_world[m, :s], axis=0), axis=1)
                np.testing.assert_allclose(steps, sc.speed_gu_per_step, rtol=1e-9)
            if ep.ending[m] == K.HIT:
                assert ep.dist_gu[m, s] <= sc.target_radius_gu
                assert ep.net[m, s, -1] == 1.0  # the end unit fired in that row


def test_static_epochs_end_where_the_result_says(static_file):
    """Single MAV: the end unit fires in row length-1 for a hit, and the final distance is d_end."""
    ind = load_individual(static_file)
    replay = Replay.build(ind, choose_starts(ind.experiment, epochs=6))
    for e, ep in enumerate(replay.epochs):
        np.testing.assert_allclose(ep.dist_gu[0, -1], replay.result.d_end[0, e])
        if ep.ending[0] == K.HIT:
            assert ep.net[0, ep.length - 1, -1] == 1.0


def test_quaternion_maps_body_axes_to_forward_up_right():
    """quat_wxyz_from_frame: body x -> f, y -> u, z -> r = f x u, for arbitrary attitudes."""
    import viser.transforms as vtf

    rng = np.random.default_rng(0)
    f = rng.normal(size=(200, 3))
    f /= np.linalg.norm(f, axis=1, keepdims=True)
    u = rng.normal(size=(200, 3))
    u -= np.einsum("ij,ij->i", u, f)[:, None] * f
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    # include the level frames of the kernel's starts and the 180-degree turns Shepperd must handle
    f = np.vstack([f, [[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0]]])
    u = np.vstack([u, [[0, 1, 0], [0, 1, 0], [0, 1, 0], [0, -1, 0]]])
    q = quat_wxyz_from_frame(f, u)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0)
    R = vtf.SO3(q).as_matrix()  # viser's own reading of wxyz
    np.testing.assert_allclose(R[:, :, 0], f, atol=1e-9)
    np.testing.assert_allclose(R[:, :, 1], u, atol=1e-9)
    np.testing.assert_allclose(R[:, :, 2], np.cross(f, u), atol=1e-9)
    np.testing.assert_allclose(world_from_body(f, u), R, atol=1e-9)


def test_a_level_aircraft_heading_x_has_right_wing_towards_plus_z():
    """docs/model.md §2 frames: heading +X level, up +Y, so right = f x u = +Z (the mesh's right wing)."""
    R = world_from_body(np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    np.testing.assert_allclose(R[:, 2], [0, 0, 1])


def test_run_directory_offers_champion_and_every_saved_generation(run_dir):
    src = open_source(run_dir)
    assert list(src.choices) == ["champion", "generation 0", "generation 40"]
    assert src.default == "champion"
    assert src.load("generation 0").generation == 0


def test_epoch_choices_are_checked(static_file):
    exp = load_individual(static_file).experiment
    with pytest.raises(MavError, match="at least 1"):
        choose_starts(exp, epochs=0)
    with pytest.raises(MavError, match="at most"):
        choose_starts(exp, epochs=10_000, seed=1)
    with pytest.raises(MavError, match="no such file"):
        open_source("/nonexistent/champion.json")


def test_status_values_are_words_a_reader_understands():
    from mav.viewer.replay import ENDING_WORDS

    assert ENDING_WORDS == {"still_flying": "flying", "success": "hit the target",
                            "fired_away": "fired away from the target", "left_box": "left the box",
                            "out_of_energy": "out of energy", "crashed": "crashed into a building or the ground"}
    assert set(ENDING_WORDS) == set(K.ENDING_NAMES)


def test_ended_at_is_the_first_step_a_mav_no_longer_flies(team_file, static_file):
    """The viewers' one step numbering (docs/model.md §10.4): a MAV that fired its end unit ends one
    step after its last move (that step made no move), one that left the box or crashed ends at its
    last move; a MAV still flying ends with the epoch."""
    from mav.evolver.experiment_options import build_experiment
    from mav.shared.individual import make_individual

    exp = build_experiment({"scenario": {"world": {"city": {"file": "business_quarter"}}}, "validation_epochs": 8})
    bad = make_individual(exp, np.random.default_rng(1).uniform(-1, 1, exp.genome_length))
    replays = [Replay.build(load_individual(f), choose_starts(load_individual(f).experiment, epochs=3))
               for f in (team_file, static_file)] + [Replay.build(bad, choose_starts(exp, epochs=8))]
    seen = set()
    for replay in replays:
        for ep in replay.epochs:
            for m in range(ep.n_mavs):
                name, moves, k = ep.ending_name(m), int(ep.end_step[m]), int(ep.ended_at[m])
                seen.add(name)
                want = {"success": moves + 1, "fired_away": moves + 1, "still_flying": ep.length}.get(name, moves)
                assert k == want, (name, moves, k)
                assert ep.flying[m, :k].all() and not ep.flying[m, k:].any() or name == "still_flying"
    assert {"success", "still_flying"} <= seen and seen & {"left_box", "crashed"}


def test_steps_are_counted_in_words_with_the_right_number():
    from mav.viewer.replay import steps_text

    assert (steps_text(1), steps_text(0), steps_text(286)) == ("1 step", "0 steps", "286 steps")


def test_input_meanings_follow_the_encoding_and_the_scenario():
    """D13: each input's hint comes from the model's definitions (docs/model.md §3, §6.3, §11.3) with
    this experiment's encoding and values, one per input name, for every scenario kind."""
    from mav.shared.config import Architecture, Experiment, Scenario
    from mav.shared.scenarios import SCENARIOS
    from mav.viewer.replay import input_meanings, input_names, output_meanings, output_names

    def experiment(arch: int, **scenario) -> Experiment:
        return Experiment(scenario=Scenario(**scenario), architecture=Architecture.from_number(arch))

    city = {"world": {"city": {"file": "business_quarter"}}}
    for kind in SCENARIOS:
        for arch in (5, 10):
            exp = experiment(arch, kind=kind, **city)
            assert len(input_meanings(exp)) == len(input_names(exp))
            assert len(output_meanings(exp)) == len(output_names(exp))
    exp = experiment(5, **city)
    discrete = dict(zip(input_names(exp), input_meanings(exp), strict=True))
    assert "target is to the right" in discrete["psi"] and "its sign, -1, 0 or +1, 0 within ±1°" in discrete["psi"]
    assert "docs/model.md §3" in discrete["psi"]
    assert "1 inside the target (within 15 GU), else 0" in discrete["distance"]
    assert discrete["ray_-60_0"] == ("range sensor at azimuth -60° (+: towards the right wing), elevation 0°; "
                                     "reads 1 when a building or the ground is within 200 GU, else 0 "
                                     "(docs/model.md §11.3)")
    exp = experiment(10, **city)
    continuous = dict(zip(input_names(exp), input_meanings(exp), strict=True))
    assert "the angle / 180°" in continuous["theta"]
    assert "the distance / the box diagonal (1900 GU)" in continuous["distance"]
    assert continuous["ray_30_0"].endswith("reads distance to the nearest building or the ground / 200 GU, "
                                           "1 = nothing within range (docs/model.md §11.3)")
    team = experiment(1, kind="team", teammate_radius_gu=45)
    meaning = dict(zip(input_names(team), input_meanings(team), strict=True))
    assert "within 45 GU" in meaning["teammate_near"] and "200 steps" in meaning["damaged"]
    out = dict(zip(output_names(team), output_meanings(team), strict=True))
    assert "times 3° per step; positive turns the nose to the right" in out["yaw"]
