"""The perturbations (docs/model.md §14): off, the paper's model; on, one perturbed model on every driver.

Each perturbation is checked for what it does (the lag's step response, the wind's drift, the
noise's spread, the epoch's factors within their ranges), the drivers against each other bit for
bit (the SIMD lanes, the scalar driver, threads, the env's per-step kernel), and bad values are one
line.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numba
import numpy as np
import pytest
from pydantic import ValidationError

import mav.envs as E
from mav.shared import kernel as K
from mav.shared.config import Architecture
from mav.shared.evaluate import evaluation_starts
from mav.shared.individual import load_individual
from mav.shared.kernel import perturb, stepper
from mav.shared.kernel.params import kernel_params
from mav.shared.scenarios import Scenario
from mav.shared.seeding import stream
from mav.shared.simulate import flee_directions, sample_starts, simulate

ROOT = Path(__file__).resolve().parents[2]
ALL = dict(perturb_sensor_noise_deg=2.0, perturb_sensor_noise_gu=3.0, perturb_rotation_lag_steps=3.0,
           perturb_turn_rate_spread=0.2, perturb_speed_spread=0.1, perturb_wind_gu_per_step=0.3,
           perturb_gust_gu_per_step=0.1)


def _champion(name):
    ind = load_individual(ROOT / "saved_individuals" / f"{name}.json")
    exp = ind.experiment
    return ind, exp, Scenario.model_validate({**exp.scenario.model_dump(), **ALL})


def _results(r):
    return [getattr(r, k) for k in ("ending", "d_start", "d_end", "steps", "outcome", "length", "fitness")]


def test_off_by_default_and_out_of_the_files():
    """The paper's model: no perturbation, ``Params.perturbed`` False, no field in the serialised scenario."""
    sc = Scenario(kind="static")
    assert not sc.perturbed and not kernel_params(sc, Architecture.from_number(5)).perturbed
    assert not any(k.startswith("perturb_") for k in sc.model_dump())
    on = Scenario(kind="static", perturb_wind_gu_per_step=0.5)
    assert on.perturbed and on.model_dump()["perturb_wind_gu_per_step"] == 0.5
    assert on.nominal() == sc and sc.nominal() is sc


@pytest.mark.parametrize("name", ["static_arch5", "static_arch11", "evasive_third_arch5"])
def test_lanes_scalar_and_threads_fly_the_same_perturbed_episodes(name):
    """The perturbed step is one model: the lanes, the scalar driver and 1 or 2 threads agree to the
    bit, and the perturbations change the results (they are flown)."""
    ind, exp, sc = _champion(name)
    starts = sample_starts(sc, exp.architecture, 48, stream(3, 1))
    g = np.repeat(ind.genome_array[None, :], 3, axis=0)
    lanes, _ = simulate(g, sc, exp.architecture, starts)
    scalar, _ = simulate(g, sc, exp.architecture, starts, lanes=False)
    for a, b in zip(_results(lanes), _results(scalar), strict=True):
        np.testing.assert_array_equal(a, b)
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        two, _ = simulate(g, sc, exp.architecture, starts)
    finally:
        numba.set_num_threads(old)
    for a, b in zip(_results(lanes), _results(two), strict=True):
        np.testing.assert_array_equal(a, b)
    nominal, _ = simulate(g, exp.scenario, exp.architecture, starts)
    assert not np.array_equal(nominal.steps, lanes.steps)
    rec, recording = simulate(g[:1], sc, exp.architecture, starts.subset(list(range(6))), record=True)  # a replay
    assert recording is not None
    for a, b in zip(_results(rec)[:-1], _results(lanes)[:-1], strict=True):  # per epoch: all but the fitness
        np.testing.assert_array_equal(a, b[:1, :6])


@pytest.mark.parametrize("number", [3, 6, 9, 18, 23])
def test_lanes_equal_scalar_on_random_genomes(number):
    """Discrete and continuous inputs, pitch and roll, memory: random genomes, perturbed, lanes = scalar."""
    arch = Architecture.from_number(number)
    sc = Scenario(kind="static", energy_steps=400, **ALL)
    starts = sample_starts(sc, arch, 20, stream(5, number))
    from mav.shared.config import Experiment

    G = Experiment(scenario=sc, architecture=arch).genome_length
    g = np.random.default_rng(number).normal(0.0, 1.0, (6, G))
    g[:, -1] -= 3.0  # most end units stay quiet: the episodes fly
    a, _ = simulate(g, sc, arch, starts)
    b, _ = simulate(g, sc, arch, starts, lanes=False)
    for x, y in zip(_results(a), _results(b), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("name", ["static_arch5", "evasive_third_arch5"])
def test_env_flies_the_kernels_perturbed_episodes(name):
    """The env's per-step kernel (``stepper``) flies the perturbed model as the batch kernel does."""
    ind, exp, sc = _champion(name)
    starts = evaluation_starts(exp, epochs=8, seed=1)
    res, _ = simulate(ind.genome_array, sc, exp.architecture, starts)
    env = gymnasium.make("mav/Static-v0" if sc.kind == "static" else "mav/Evasive-v0", arch=exp.architecture,
                         scenario=sc)
    policy = E.ChampionPolicy(ind)
    for e in range(starts.n_epochs):
        obs, info = env.reset(options={"starts": starts, "epoch": e})
        policy.reset()
        terminated = False
        while not terminated:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
        assert K.ENDING_NAMES.index(info["ending"]) == res.ending[0, e, 0]
        assert info["steps"] == res.steps[0, e, 0]
        assert info["d_end"] == res.d_end[0, e, 0]


def _stepper(sc, arch, action, steps, seed=7):
    """One episode of the per-step kernel from a level start in the box's middle, the same action
    every step; the MAV's (position, forward) after each step and the observations."""
    p = kernel_params(sc, arch)
    M, n_in = 1, sc.n_inputs
    mav = np.zeros((1, M, stepper.F_N))
    ep = np.zeros((1, stepper.E_N))
    status = np.zeros((1, stepper.S_N), np.int64)
    seeds = np.zeros(1, np.uint64)
    obs = np.zeros((1, M, n_in))
    w = sc.world
    pos0 = np.array([[w.size_x_gu / 2, w.size_y_gu / 2, w.size_z_gu / 2]])
    stepper.begin(p, flee_directions(False), 0, pos0, np.zeros(1), np.array([10.0, 10.0, 10.0]), np.uint64(seed),
                  mav, ep, status, seeds, obs)
    acts = np.array([[action]], dtype=np.float64)
    pos, fwd, seen = [mav[0, 0, :3].copy()], [mav[0, 0, 3:6].copy()], [obs[0, 0].copy()]
    for _ in range(steps):
        stepper.advance(p, flee_directions(False), 0, acts, mav, ep, status, seeds, obs)
        pos.append(mav[0, 0, :3].copy())
        fwd.append(mav[0, 0, 3:6].copy())
        seen.append(obs[0, 0].copy())
    return np.array(pos), np.array(fwd), np.array(seen)


def _heading_steps(fwd):
    a = np.unwrap(np.arctan2(fwd[:, 0], fwd[:, 2]))
    return np.diff(a)


def test_lag_is_a_first_order_response():
    """A full yaw from rest: the turn per step rises as 1 - (1 - alpha)^k toward the limit (§14.2)."""
    arch = Architecture.from_number(13)  # continuous, yaw only
    tau = 4.0
    sc = Scenario(kind="static", energy_steps=100, perturb_rotation_lag_steps=tau)
    _, fwd, _ = _stepper(sc, arch, [1.0, -1.0], 12)
    turn = np.abs(_heading_steps(fwd))
    alpha = 1.0 - math.exp(-1.0 / tau)
    expect = math.radians(1.0) * (1.0 - (1.0 - alpha) ** np.arange(1, 13))
    np.testing.assert_allclose(turn, expect, rtol=1e-9)
    plain = np.abs(_heading_steps(_stepper(Scenario(kind="static", energy_steps=100), arch, [1.0, -1.0], 12)[1]))
    np.testing.assert_allclose(plain, math.radians(1.0), rtol=1e-9)


def test_steady_wind_drifts_the_mav_horizontally():
    """Straight flight in a steady wind: each step is the speed along the heading plus the epoch's own
    horizontal wind, at most ``perturb_wind_gu_per_step`` (§14.4)."""
    arch = Architecture.from_number(13)
    sc = Scenario(kind="static", energy_steps=100, perturb_wind_gu_per_step=0.5)
    winds = []
    for seed in range(20):
        pos, fwd, _ = _stepper(sc, arch, [0.0, -1.0], 10, seed=seed)
        step = np.diff(pos, axis=0) - sc.speed_gu_per_step * fwd[1:]
        np.testing.assert_allclose(step, np.repeat(step[:1], 10, axis=0), atol=1e-12)  # steady
        assert step[0, 1] == 0.0 and np.hypot(step[0, 0], step[0, 2]) <= 0.5
        winds.append(step[0])
    winds = np.array(winds)
    assert np.ptp(np.arctan2(winds[:, 0], winds[:, 2])) > 3.0  # directions all round


def test_epoch_factors_within_their_ranges():
    """Each epoch's rotation factor and speed stay within [1 - s, 1 + s] and spread across it (§14.3)."""
    sc = Scenario(kind="static", perturb_turn_rate_spread=0.3, perturb_speed_spread=0.2)
    p = kernel_params(sc, Architecture.from_number(5))
    f = np.array([perturb.epoch_factors(np.uint64(s), p) for s in range(2000)])
    assert 0.7 <= f[:, 0].min() < 0.72 and 1.28 < f[:, 0].max() <= 1.3
    v = f[:, 1] / sc.speed_gu_per_step
    assert 0.8 <= v.min() < 0.82 and 1.18 < v.max() <= 1.2
    assert abs(np.corrcoef(f[:, 0], v)[0, 1]) < 0.1  # independent channels


def test_deviates():
    """The noise's deviates: mean 0, variance 1, bounded at sqrt(6), the four of a draw and the
    channels uncorrelated (§14)."""
    z = np.array([[v for ch in range(2) for v in perturb.deviates(np.uint64(11), t, ch)] for t in range(20000)])
    assert abs(z.mean()) < 0.02 and abs(z.std() - 1.0) < 0.02
    assert np.abs(z).max() <= math.sqrt(6)
    c = np.corrcoef(z.T)
    assert np.abs(c - np.eye(8)).max() < 0.04
    other = np.array([perturb.deviates(np.uint64(12), t, 0)[0] for t in range(20000)])
    assert abs(np.corrcoef(z[:, 0], other)[0, 1]) < 0.04  # epochs' seeds: their own streams


def test_sensor_noise_spreads_the_inputs():
    """Continuous inputs carry the noise's spread (angles in fractions of pi, §3); the truth does not."""
    arch = Architecture.from_number(2)  # continuous, yaw only
    sc = Scenario(kind="static", energy_steps=400, perturb_sensor_noise_deg=3.0, perturb_sensor_noise_gu=5.0)
    _, _, seen = _stepper(sc, arch, [0.0, -1.0], 300)
    _, _, truth = _stepper(Scenario(kind="static", energy_steps=400), arch, [0.0, -1.0], 300)
    err = seen - truth
    assert abs(np.degrees(np.std(err[:, 0] * math.pi)) - 3.0) < 0.4  # azimuth
    assert abs(np.degrees(np.std(err[:, 2] * math.pi)) - 3.0) < 0.4  # bank
    assert abs(np.std(err[:, 3] * sc.world.diagonal_gu) - 5.0) < 0.7  # distance


@pytest.mark.parametrize("bad, words", [
    (dict(kind="team", perturb_wind_gu_per_step=0.2), "applies only to the"),
    (dict(kind="static", perturb_sensor_noise_deg=-1.0), "greater than or equal to 0"),
    (dict(kind="static", perturb_turn_rate_spread=1.5), "less than or equal to 0.9"),
    (dict(kind="static", perturb_gust_time_steps=0.0), "greater than 0"),
    (dict(kind="static", perturb_speed_spread=float("nan")), "finite"),
    (dict(kind="static", perturb_wind_gu_per_step=0.2, world={"city": {"density": 0.3}}), "not flown in a city"),
])
def test_bad_perturbations_are_one_line(bad, words):
    with pytest.raises(ValidationError, match=words):
        Scenario.model_validate(bad)


def test_mav_evolve_perturbed_flies_and_writes_the_perturbations(tmp_path):
    """``mav evolve --perturbed`` evolves with every perturbation on at TRANSFER_PERTURBATIONS, the
    run's config and champion say so; a team refuses it in one line."""
    import json

    from typer.testing import CliRunner

    from mav.cli import app
    from mav.shared.scenarios.base import TRANSFER_PERTURBATIONS

    runner = CliRunner()
    r = runner.invoke(app, ["evolve", "--perturbed", "--arch", "3", "--generations", "2", "--epochs", "2",
                            "--validation-epochs", "4", "--validate-every", "1", "--out", str(tmp_path / "r"),
                            "--quiet"])
    assert r.exit_code == 0, r.output
    sc = json.loads((tmp_path / "r" / "champion.json").read_text())["experiment"]["scenario"]
    assert {k: sc[k] for k in TRANSFER_PERTURBATIONS} == TRANSFER_PERTURBATIONS
    r = runner.invoke(app, ["evolve", "--perturbed", "--scenario", "team", "--out", str(tmp_path / "t")])
    assert r.exit_code != 0 and "--perturbed applies only to the static or evasive scenario" in r.output
