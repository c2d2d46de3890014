"""The standards' own checkers, seeding, options and clear errors of ``mav.envs``."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

import mav.envs as E
from mav.envs import EnvOptionError


@pytest.mark.parametrize("env_id", E.ENV_IDS)
@pytest.mark.parametrize("arch", [5, 2])
def test_check_env_passes_on_every_registered_id(env_id, arch):
    """Gymnasium's checker passes without a warning (a discrete 3-D and a continuous planar architecture)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gymnasium.make(env_id, arch=arch).unwrapped, skip_render_check=True)


def test_team_env_passes_pettingzoo_parallel_api_and_seed_tests():
    """PettingZoo's parallel_api_test and parallel_seed_test pass on the team env."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # parallel_api_test resets with an arbitrary option: a warning
        parallel_api_test(E.MavTeamEnv(arch=1), num_cycles=300)
    parallel_seed_test(lambda: E.MavTeamEnv(arch=1))


def test_spaces_are_named_and_bounded():
    """Observation and action names match the Boxes; the end unit is the last action component."""
    env = gymnasium.make("mav/Static-v0", arch=6).unwrapped  # continuous, yaw + pitch + roll
    assert env.observation_names == ("psi_over_pi", "theta_over_pi", "phi_over_pi", "distance_over_diagonal")
    assert env.action_names == ("yaw", "pitch", "roll", "end")
    assert env.action_space.shape == (4,) and env.observation_space.shape == (4,)
    team = E.MavTeamEnv(arch=1)
    assert team.observation_names[-2:] == ("damaged", "teammate_near")
    assert team.action_space("mav_0").shape == (2,)


def _episode(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        if term:
            break
    return np.array(out), info


def test_same_seed_same_episode_and_fitness_paid_at_the_end():
    """reset(seed=s) is reproducible; other seeds give other starts; only the last step pays."""
    env = gymnasium.make("mav/Evasive-v0", arch=5)
    acts = [np.array([0.5, -0.2, 0.1, -1.0])] * 3000
    a, ia = _episode(env, 7, acts)
    b, ib = _episode(env, 7, acts)
    c, _ = _episode(env, 8, acts)
    np.testing.assert_array_equal(a, b)
    assert ia == ib and ia["ending"] in ("left_box", "out_of_energy") and ia["fitness"] == 0.0
    assert not np.array_equal(a[:1], c[:1]) or a.shape != c.shape
    env.reset(seed=3)
    _, r, term, _, info = env.step(np.array([0.0, 0.0, 0.0, 1.0]))  # fire at once
    assert term and info["ending"] in ("success", "fired_away") and r == info["fitness"]


def test_scenario_fields_are_env_options():
    """Any scenario field is a constructor option, nested world included."""
    env = gymnasium.make("mav/Static-v0", arch=1, target_radius_gu=30.0, energy_steps=50,
                         world={"size_x_gu": 800.0, "size_y_gu": 600.0, "size_z_gu": 900.0}).unwrapped
    assert env.scenario.target_radius_gu == 30.0 and env.scenario.world.size_x_gu == 800.0
    env.reset(seed=0)
    for _ in range(49):
        _, _, term, _, info = env.step(np.array([0.0, -1.0]))
        assert not term
    _, _, term, _, info = env.step(np.array([0.0, -1.0]))
    assert term and info["ending"] == "out_of_energy" and info["steps"] == 50


def test_every_scenario_field_is_an_option():
    """Each field of the env's scenario kind, given by name with its current value, is accepted and kept."""
    for kind, make in (("evasive", lambda **kw: gymnasium.make("mav/Evasive-v0", **kw).unwrapped),
                       ("team", lambda **kw: E.MavTeamEnv(**kw))):
        base = make().scenario
        for name in (f for f in type(base).model_fields if f != "kind"):
            value = getattr(base, name)
            assert getattr(make(**{name: value}).scenario, name) == value, (kind, name)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"target_radius": 3.0}, "unknown scenario field 'target_radius'"),
    ({"energy_steps": -1}, "bad scenario option"),
    ({"arch": 99}, "bad architecture"),
    ({"team_size": 3}, "team_size"),
    ({"render_mode": "human"}, "render_mode"),
])
def test_bad_options_are_clear_errors(kwargs, match):
    with pytest.raises(EnvOptionError, match=match):
        gymnasium.make("mav/Static-v0", **kwargs)


def test_bad_actions_and_resets_are_clear_errors():
    env = gymnasium.make("mav/Static-v0", arch=5, disable_env_checker=True)
    with pytest.raises(EnvOptionError, match="call reset"):
        env.unwrapped.step(np.zeros(4))  # gymnasium.make's OrderEnforcing says it first
    env.reset(seed=0)
    with pytest.raises(EnvOptionError, match=r"shape \(3,\), this env needs \(4,\)"):
        env.step(np.zeros(3))
    with pytest.raises(EnvOptionError, match="NaN"):
        env.step(np.array([0.0, np.nan, 0.0, -1.0]))
    with pytest.raises(EnvOptionError, match="numbers"):
        env.step("left")
    with pytest.raises(EnvOptionError, match="unknown reset option"):
        env.reset(options={"target_radius_gu": 3})
    with pytest.raises(EnvOptionError, match="world box"):
        env.reset(options={"mav_pos": [[-5.0, 1.0, 1.0]], "mav_azimuth_rad": [0.0], "target_pos": [1.0, 1.0, 1.0]})
    team = E.MavTeamEnv(arch=1)
    team.reset(seed=0)
    with pytest.raises(EnvOptionError, match="missing"):
        team.step({"mav_0": np.zeros(2)})
    vec = E.MavVectorEnv("static", 4, arch=5)
    vec.reset(seed=0)
    with pytest.raises(EnvOptionError, match="NaN"):
        vec.step(np.full((4, 4), np.nan))


def test_vector_env_autoresets_and_is_seeded():
    """Next-step autoreset: an ended env restarts on the next step paying 0; same seed, same rollout."""
    def roll(seed):
        vec = gymnasium.make_vec("mav/Static-v0", num_envs=8, vectorization_mode="vector_entry_point", arch=5)
        assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
        obs, _ = vec.reset(seed=seed)
        vec.action_space.seed(seed)
        trace = [obs]
        prev_done = np.zeros(8, dtype=bool)
        for _ in range(20):
            obs, rew, term, trunc, info = vec.step(vec.action_space.sample())
            assert vec.observation_space.contains(obs)
            assert (rew[prev_done] == 0).all() and not term[prev_done].any()
            assert ("fitness" in info) == term.any()
            prev_done = term
            trace.append(obs)
        return np.array(trace)
    np.testing.assert_array_equal(roll(1), roll(1))


def test_distance_shaping_adds_the_closing_distance():
    """The shaped return is the fitness plus scale * (d_start - d_final)."""
    env = E.DistanceShaping(gymnasium.make("mav/Static-v0", arch=5), scale=0.5)
    _, info0 = env.reset(seed=2)
    ret, term = 0.0, False
    while not term:
        _, r, term, _, info = env.step(np.array([0.3, 0.0, 0.0, -1.0]))
        ret += r
    assert ret == pytest.approx(info["fitness"] + 0.5 * (info0["distance"] - info["distance"]))


def test_render_mode_rerun_returns_the_recording():
    """render_mode="rerun": render() gives the episodes so far as .rrd bytes."""
    env = gymnasium.make("mav/Static-v0", arch=5, render_mode="rerun")
    env.reset(seed=0)
    for _ in range(5):
        env.step(np.array([0.1, 0.0, 0.0, -1.0]))
    data = env.render()
    assert data[:4] == b"RRF2" and len(data) > 1000
    env.close()


def test_team_env_seeds_and_actions_are_checked_as_the_gymnasium_envs_do():
    """Audit defect 11: a bad seed is gymnasium's error, actions that are not a dict an EnvOptionError
    (not numpy's or SeedSequence's exceptions); a valid seed gives the stream it gave before."""
    team = E.MavTeamEnv(arch=1)
    for seed, words in ((-1, "greater or equal to zero"), (1.5, "python integer")):
        with pytest.raises(gymnasium.error.Error, match=words):
            team.reset(seed=seed)
    obs, _ = team.reset(seed=7)
    again = E.MavTeamEnv(arch=1)
    again.np_random = np.random.Generator(np.random.PCG64(np.random.SeedSequence(7)))  # the stream of before
    assert all((obs[a] == again.reset()[0][a]).all() for a in obs)
    for bad in (None, [np.zeros(2)] * 4, np.zeros((4, 2))):
        with pytest.raises(EnvOptionError, match="actions must be a dict of agent -> action"):
            team.step(bad)


@pytest.mark.parametrize("option, value", [("epoch", "x"), ("epoch", 1.9), ("epoch", True),
                                           ("target_seed", 1.5), ("target_seed", "3"), ("target_seed", -1)])
def test_a_reset_option_that_counts_must_be_an_integer(option, value):
    """``epoch`` 1.9 is not epoch 1, nor ``target_seed`` 1.5 seed 1: each is one EnvOptionError."""
    from mav.shared.simulate import sample_starts

    env = E.MavEnv(arch=5)
    st = sample_starts(env.scenario, env.arch, 3, np.random.default_rng(0))
    given = {"starts": st} if option == "epoch" else {
        "mav_pos": st.mav_pos[0], "mav_azimuth_rad": st.mav_azimuth_rad[0], "target_pos": st.target_pos[0]}
    with pytest.raises(EnvOptionError, match=f"reset option {option} must be an integer"):
        env.reset(options={**given, option: value})
    env.reset(options={**given, option: np.int64(1)})  # numpy integers count


@pytest.mark.parametrize("action", [["0.5", "0.5", "0", "1"], [True, 0, 0, 0], [0.5 + 1j, 0, 0, 0],
                                    np.array([1, 0, 0, 0], dtype=complex), np.array([1, 0, 0, 1], dtype=bool)])
def test_actions_must_be_real_numbers(action):
    """Audit defect 14: numeric strings, booleans and complex numbers are not actions (the imaginary
    part used to be dropped); ints and floats are."""
    env = E.MavEnv(arch=5)
    env.reset(seed=0)
    with pytest.raises(EnvOptionError, match="must be real numbers"):
        env.step(action)
    vec = E.MavVectorEnv("static", 2, arch=5)
    vec.reset(seed=0)
    with pytest.raises(EnvOptionError, match="must be real numbers"):
        vec.step([action, action])
    env.step([1, 0, 0, -1])


def test_batch_sizes_are_bounded_before_anything_is_allocated():
    """``num_envs`` and ``ChampionPolicy(batch=)`` are integers from 1 to MAX_NUM_ENVS (a billion
    envs asked for 29.8 GiB; batch=-1 was numpy's negative dimensions)."""
    from pathlib import Path

    from mav.envs.core import MAX_NUM_ENVS
    from mav.envs.policy import ChampionPolicy

    champion = Path(__file__).resolve().parents[2] / "saved_individuals" / "static_arch5.json"
    for n in (0, -1, 10**9, MAX_NUM_ENVS + 1, True, 2.0):
        with pytest.raises(EnvOptionError, match="num_envs must be an integer from 1 to 1,000,000"):
            E.MavVectorEnv("static", n)
        with pytest.raises(EnvOptionError, match="batch must be an integer from 1 to 1,000,000"):
            ChampionPolicy(champion, batch=n)
    assert ChampionPolicy(champion, batch=3).batch == 3


def test_pydantic_errors_in_env_options_are_one_line():
    """Defect 16: EnvOptionError from a scenario option holds no literal newline escapes."""
    with pytest.raises(EnvOptionError) as e:
        E.MavEnv(arch=5, world={"size_x_gu": float("nan")})
    text = str(e.value)
    assert "\\n" not in text and "\n" not in text and "world.size_x_gu" in text and "finite" in text


@pytest.mark.parametrize("scale", [float("nan"), float("inf"), "1.0", True, 1 + 0j])
def test_distance_shaping_needs_a_finite_real_scale(scale):
    with pytest.raises(EnvOptionError, match="finite real number"):
        E.DistanceShaping(E.MavEnv(arch=5), scale=scale)
