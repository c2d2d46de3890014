"""Evasive target (docs/model.md §6.2) and team (docs/model.md §6.3) scenarios, in the same batch kernel."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.evaluate import evaluate, evaluation_starts
from mav.shared.simulate import fitness, flee_directions, kernel_params, simulate
from tests.helpers import pursuit_genome, starts

ARCH1 = Architecture.from_number(1)
ARCH5 = Architecture.from_number(5)


def _flee(target, mav, speed=2.0, planar=False, box=(1000.0, 600.0, 1500.0)):
    sc = Scenario(kind="evasive", target_speed_fraction=speed / 2.0,
                  world={"size_x_gu": box[0], "size_y_gu": box[1], "size_z_gu": box[2]},
                  start_margin_gu=0.1, target_margin_gu=0.1, target_radius_gu=0.1)
    t = np.array(target, dtype=float)
    K.flee(t, np.array([mav], dtype=float), 0, flee_directions(planar), kernel_params(sc, ARCH5))
    return t


def test_26_flee_candidates_up_down_and_8_azimuths_at_three_elevations():
    d = flee_directions(planar=False)
    assert d.shape == (26, 3)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert {tuple(np.round(v, 12)) for v in d[:2]} == {(0.0, 1.0, 0.0), (0.0, -1.0, 0.0)}
    elev = np.degrees(np.arcsin(d[2:, 1]))
    assert sorted(set(np.round(elev, 9))) == [-45.0, 0.0, 45.0]
    az = np.degrees(np.arctan2(d[2:, 0], d[2:, 2])) % 360
    for e in (-45.0, 0.0, 45.0):
        assert sorted(np.round(az[np.isclose(elev, e)], 9)) == [45.0 * k for k in range(8)]
    planar = flee_directions(planar=True)
    assert planar.shape == (8, 3) and np.all(planar[:, 1] == 0)


@pytest.mark.parametrize("mav", [(480, 300, 700), (500, 320, 700), (510, 290, 690), (500, 300, 650)])
def test_the_target_moves_by_its_speed_to_the_farthest_candidate(mav):
    target = (500.0, 300.0, 700.0)
    moved = _flee(target, mav, speed=0.4)
    assert math.isclose(np.linalg.norm(moved - target), 0.4, rel_tol=1e-12)
    cands = np.array(target) + 0.4 * flee_directions(False)
    best = cands[np.argmax(np.linalg.norm(cands - np.array(mav), axis=1))]
    assert np.allclose(moved, best)


def test_candidates_outside_the_box_are_skipped_and_with_none_left_the_target_stays():
    # in the corner at the origin, with the MAV on the far side: the best candidates leave the box
    moved = _flee((0.5, 0.5, 0.5), (10, 10, 10), speed=1.0)
    assert np.all(moved >= 0) and not np.allclose(moved, 0.5)
    stuck = _flee((1.0, 1.0, 1.0), (1.5, 1.5, 1.5), speed=2.0, box=(2.0, 2.0, 2.0))
    assert np.allclose(stuck, 1.0)


def test_planar_target_stays_at_the_mav_altitude():
    moved = _flee((500, 300, 700), (500, 300, 690), speed=1.0, planar=True)
    assert moved[1] == 300.0 and math.isclose(moved[2], 701.0)


def _evasive_recording(n_epochs=60, speed_fraction=1.0, energy=800, seed=3):
    sc = Scenario(kind="evasive", target_speed_fraction=speed_fraction, energy_steps=energy)
    exp = Experiment(scenario=sc, architecture=ARCH5)
    st = evaluation_starts(exp, epochs=n_epochs, seed=seed)
    g = pursuit_genome(ARCH5, fire=False)
    res, rec = simulate(g, sc, ARCH5, st, record=True)
    return res, rec


def test_detection_never_beyond_the_radius_and_fleeing_every_step_while_near():
    res, rec = _evasive_recording()
    near_steps = 0
    for k in range(rec.target.shape[0]):
        n = res.length[0, k]
        det = rec.target[k, :n, 3] == 1.0
        dist = rec.mav[k, 0, :n, K.R_DIST]
        assert not np.any(det & (dist > 35.0))
        moves = np.linalg.norm(np.diff(rec.target[k, : n, :3], axis=0), axis=1)
        # detected at step t (and the MAV still within the radius then): the target moves at t + 1
        for t in np.flatnonzero(det[:-1]):
            assert math.isclose(moves[t], 2.0, rel_tol=1e-9) or np.any(rec.target[k, t + 1, :3] in (0, 1000))
            near_steps += 1
        # not detected: it does not move
        assert np.all(moves[~det[:-1]] == 0.0)
    assert near_steps > 100


def test_detection_probability_is_one_half():
    res, rec = _evasive_recording(n_epochs=400, energy=600)
    trials = hits = 0
    for k in range(rec.target.shape[0]):
        n = res.length[0, k]
        det = rec.target[k, :n, 3] == 1.0
        dist = rec.mav[k, 0, :n, K.R_DIST]
        for t in range(1, n):
            if not det[t - 1] and dist[t] <= 35.0:
                trials += 1
                hits += det[t]
    assert trials > 300
    assert abs(hits / trials - 0.5) < 4 * math.sqrt(0.25 / trials)


def test_evasive_replay_repeats_the_targets_moves():
    a = _evasive_recording(n_epochs=10)[1]
    b = _evasive_recording(n_epochs=10)[1]
    assert np.array_equal(a.target, b.target)
    c = _evasive_recording(n_epochs=10, seed=4)[1]
    assert not np.array_equal(a.target, c.target)


# --- team (docs/model.md §6.3) ---

TEAM = Scenario(kind="team")


def _homing_genome():
    """Arch 1, 6 inputs: fly straight, fire within the target radius."""
    W = np.zeros((2, 6))
    W[1, 3] = 10.0
    return np.concatenate([W.ravel(), [0.0, -5.0]])


def _team_case(d1: float, d0: float = 50.0):
    """MAV 0 at d0 and MAV 1 at d1 behind it on one line towards the target; 2 and 3 far away."""
    target = [500.0, 300.0, 800.0]
    mavs = [[500, 300, 800 - d0], [500, 300, 800 - d1], [150, 300, 150], [850, 300, 1350]]
    st = starts([mavs], [[0.0, 0.0, 180.0, 0.0]], [target])
    return simulate(_homing_genome(), TEAM, ARCH1, st, record=True)


def test_a_hit_on_a_sane_target_damages_it_and_a_second_hit_is_a_success():
    res, rec = _team_case(80.0)
    assert res.outcome[0, 0] == K.SUCCESS and res.hits[0, 0] == 2
    assert list(res.ending[0, 0]) == [K.HIT, K.HIT, K.FLYING, K.FLYING]
    assert res.steps[0, 0, 0] == 35 and res.steps[0, 0, 1] == 65  # 1 GU per step, fire at 15 GU
    assert res.length[0, 0] == 66  # the success ends the epoch at once
    assert rec.target[0, 35, 3] == 0.0 and rec.target[0, 36, 3] == 1.0  # damaged after the first hit


def test_the_target_is_sane_again_after_200_steps():
    res, _ = _team_case(50.0 + 199.0)  # second MAV fires 199 steps after the first: still damaged
    assert res.outcome[0, 0] == K.SUCCESS
    res, rec = _team_case(50.0 + 200.0)  # 200 steps after: sane again, so this hit only damages it
    assert res.outcome[0, 0] == K.HALF_SUCCESS and res.hits[0, 0] == 2
    assert rec.target[0, 234, 3] == 1.0 and rec.target[0, 235, 3] == 0.0


def test_each_mav_fires_once_and_the_epoch_ends_when_none_flies():
    res, _ = _team_case(600.0)
    assert res.outcome[0, 0] == K.HALF_SUCCESS
    assert (res.ending[0, 0] != K.FLYING).all()  # MAVs 2 and 3 eventually left the box
    assert res.length[0, 0] == res.steps[0, 0, 1] + 1  # the last MAV to end fired at step 585


def test_teammate_input_counts_only_flying_teammates_within_60_gu():
    res, rec = _team_case(80.0)
    team_in = rec.net[0, :, :, 5]
    damaged_in = rec.net[0, :, :, 4]
    assert team_in[0, 0] == 1.0 and team_in[1, 0] == 1.0  # MAVs 0 and 1 are 30 GU apart
    assert team_in[2, 0] == 0.0 and team_in[3, 0] == 0.0
    assert team_in[1, 36] == 0.0  # MAV 0 has ended: it no longer counts
    assert damaged_in[1, 35] == 0.0 and damaged_in[1, 36] == 1.0
    res2, rec2 = _team_case(111.0)  # 61 GU apart: not a teammate in range
    assert rec2.net[0, 1, 0, 5] == 0.0


def test_team_fitness_follows_equation_2():
    res, _ = _team_case(80.0)
    a = res.d_start[0, 0] - res.d_end[0, 0]
    assert np.allclose(a[:2], [35.0, 65.0])
    # MAVs 2 and 3 were still flying when the success ended the epoch: their current distance counts
    assert np.all(res.d_end[0, 0, 2:] != res.d_start[0, 0, 2:])
    expected = a.mean() + 50 * 0 + 100 * 1
    assert fitness(res, TEAM)[0] == pytest.approx(expected, abs=1e-9)
    assert res.fitness[0] == pytest.approx(expected, abs=1e-9)  # the kernel's own scoring
    assert res.successes[0] == 1 and res.half_successes[0] == 0
    res_h, _ = _team_case(600.0)
    lost = np.isin(res_h.ending[0, 0], [K.LEFT_BOX, K.OUT_OF_ENERGY])
    a_h = np.where(lost, 0.0, res_h.d_start[0, 0] - res_h.d_end[0, 0])
    assert fitness(res_h, TEAM)[0] == pytest.approx(a_h.mean() + 50 * 1, abs=1e-9)
    assert res_h.fitness[0] == pytest.approx(a_h.mean() + 50 * 1, abs=1e-9)
    assert res_h.half_successes[0] == 1


@pytest.mark.parametrize("kind", ["static", "evasive", "team"])
def test_kernel_scoring_equals_the_numpy_reference(kind):
    sc = Scenario(kind=kind)
    exp = Experiment(scenario=sc, architecture=ARCH1)
    g = np.random.default_rng(5).uniform(-4, 4, (12, exp.genome_length))
    g[:6, -1] = -20.0  # half of them never fire
    res, _ = simulate(g, sc, ARCH1, evaluation_starts(exp, epochs=6, seed=2))
    assert np.allclose(res.fitness, fitness(res, sc), rtol=1e-12, atol=1e-9)
    assert res.best == int(np.argmax(res.fitness))
    assert np.array_equal(res.successes, (res.outcome == K.SUCCESS).sum(axis=1))
    assert np.array_equal(res.half_successes, (res.outcome == K.HALF_SUCCESS).sum(axis=1))


@pytest.mark.parametrize("kind", ["static", "evasive", "team"])
def test_an_evaluation_repeated_with_the_same_seed_gives_identical_outcomes(kind):
    sc = Scenario(kind=kind)
    exp = Experiment(scenario=sc, architecture=ARCH1)
    rng = np.random.default_rng(0)
    g = rng.uniform(-3, 3, exp.genome_length)
    a = evaluate(g, exp, evaluation_starts(exp, epochs=40, seed=7))
    b = evaluate(g, exp, evaluation_starts(exp, epochs=40, seed=7))
    assert a == b
    assert a.endings == b.endings and a.per_epoch_outcome == b.per_epoch_outcome


def test_team_starts_share_one_altitude_without_pitch():
    exp = Experiment(scenario=TEAM, architecture=ARCH1)
    st = evaluation_starts(exp, epochs=20, seed=1)
    assert st.mav_pos.shape == (20, 4, 3)
    assert np.all(st.mav_pos[:, :, 1] == st.target_pos[:, None, 1])
    d = np.linalg.norm(st.mav_pos - st.target_pos[:, None, :], axis=2)
    assert d.min() >= 100.0
