"""One physics: an env driven by a champion's network flies exactly the episodes ``mav evaluate`` measures.

For a static, an evasive and a team champion (shipped in ``saved_individuals/``), every epoch of
``evaluation_starts`` run through the env gives the same steps, endings and fitness as the batch
kernel, bit for bit, and the env's results summarise to ``evaluate_individual``'s figures.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium
import numpy as np
import pytest

import mav.envs as E
from mav.shared import kernel as K
from mav.shared.evaluate import ending_counts, evaluate_individual, evaluation_starts
from mav.shared.individual import load_individual
from mav.shared.simulate import simulate

ROOT = Path(__file__).resolve().parents[2]
EPOCHS, SEED = 24, 1


def _kernel(ind, starts):
    """The kernel's per-epoch results and each epoch's own fitness (a one-epoch batch)."""
    exp = ind.experiment
    res, _ = simulate(ind.genome_array, exp.scenario, exp.architecture, starts)
    fit = [simulate(ind.genome_array, exp.scenario, exp.architecture, starts.subset([e]))[0].fitness[0]
           for e in range(starts.n_epochs)]
    return res, np.array(fit)


def _check_summary(ind, endings, steps, outcomes, fitness_per_epoch, alpha_mean):
    """The env's results give ``mav evaluate``'s figures."""
    ev = evaluate_individual(ind, epochs=EPOCHS, seed=SEED)
    assert ending_counts(np.asarray(endings), ind.experiment.scenario) == ev.endings
    assert int(np.sum(steps)) == ev.agent_steps
    assert [int(o) for o in outcomes] == ev.per_epoch_outcome
    sc, exp = ind.experiment.scenario, ind.experiment
    succ = sum(o == K.SUCCESS for o in outcomes)
    half = sum(o == K.HALF_SUCCESS for o in outcomes)
    assert ev.successes == succ and ev.half_successes == half
    expected = alpha_mean + exp.epochs * (sc.success_bonus * succ + sc.half_success_bonus * half) / EPOCHS
    assert ev.mean_fitness == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("name", ["static_arch5", "evasive_third_arch5"])
def test_single_env_with_champion_matches_mav_evaluate(name):
    """Static and evasive: each epoch through ``gymnasium.make`` equals the kernel, bit for bit."""
    ind = load_individual(ROOT / "saved_individuals" / f"{name}.json")
    exp = ind.experiment
    starts = evaluation_starts(exp, epochs=EPOCHS, seed=SEED)
    res, fit = _kernel(ind, starts)
    env_id = "mav/Static-v0" if exp.scenario.kind == "static" else "mav/Evasive-v0"
    env = gymnasium.make(env_id, arch=exp.architecture, scenario=exp.scenario)
    policy = E.ChampionPolicy(ind)
    endings, steps, outcomes, alphas = [], [], [], []
    for e in range(EPOCHS):
        obs, info = env.reset(options={"starts": starts, "epoch": e})
        policy.reset()
        ret, terminated = 0.0, False
        while not terminated:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            assert not truncated
            ret += reward
        code = K.ENDING_NAMES.index(info["ending"])
        assert code == res.ending[0, e, 0]
        assert info["steps"] == res.steps[0, e, 0]
        assert info["d_end"] == res.d_end[0, e, 0]
        assert ret == fit[e]  # the return is the epoch's fitness, exactly
        assert info["fitness"] == fit[e]
        endings.append(code)
        steps.append(info["steps"])
        outcomes.append(("fail", "half_success", "success").index(info["outcome"]))
        lost = code in (K.LEFT_BOX, K.OUT_OF_ENERGY)
        alphas.append(0.0 if lost else info["d_start"] - info["d_end"])
    np.testing.assert_array_equal(outcomes, res.outcome[0])
    _check_summary(ind, endings, steps, outcomes, fit, float(np.mean(alphas)))


def test_vector_env_with_champion_matches_kernel():
    """The vector env, all epochs in one compiled call per step, equals the kernel bit for bit."""
    ind = load_individual(ROOT / "saved_individuals" / "static_arch5.json")
    exp = ind.experiment
    starts = evaluation_starts(exp, epochs=EPOCHS, seed=SEED)
    res, fit = _kernel(ind, starts)
    env = gymnasium.make_vec("mav/Static-v0", num_envs=EPOCHS, vectorization_mode="vector_entry_point",
                             arch=exp.architecture, scenario=exp.scenario)
    policy = E.ChampionPolicy(ind, batch=EPOCHS)
    obs, _ = env.reset(options={"starts": starts})
    returns = np.zeros(EPOCHS)
    first = np.zeros(EPOCHS, dtype=bool)
    ending = np.zeros(EPOCHS, dtype=int)
    steps = np.zeros(EPOCHS, dtype=int)
    while not first.all():
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        returns += np.where(first, 0.0, reward)
        new = terminated & ~first
        ending[new] = info["ending"][new]
        steps[new] = info["steps"][new]
        first |= terminated
    np.testing.assert_array_equal(ending, res.ending[0, :, 0])
    np.testing.assert_array_equal(steps, res.steps[0, :, 0])
    np.testing.assert_array_equal(returns, fit)


def test_team_env_with_champion_matches_mav_evaluate():
    """Team: every agent's steps and ending, and the epoch's fitness, equal the kernel's."""
    ind = load_individual(ROOT / "saved_individuals" / "team_arch1.json")
    exp = ind.experiment
    starts = evaluation_starts(exp, epochs=EPOCHS, seed=SEED)
    res, fit = _kernel(ind, starts)
    env = E.MavTeamEnv(arch=exp.architecture, scenario=exp.scenario)
    M = exp.scenario.team_size
    policy = E.ChampionPolicy(ind, batch=M)
    all_endings, all_steps, outcomes, alphas = [], [], [], []
    for e in range(EPOCHS):
        obs, infos = env.reset(options={"starts": starts, "epoch": e})
        policy.reset()
        x = np.zeros((M, len(env.observation_names)))
        returns = dict.fromkeys(env.possible_agents, 0.0)
        last = {}
        while env.agents:
            for a, o in obs.items():
                x[int(a.split("_")[1])] = o
            acts = policy(x)
            obs, rewards, terms, truncs, infos = env.step({a: acts[int(a.split("_")[1])] for a in env.agents})
            for a in rewards:
                returns[a] += rewards[a]
                last[a] = infos[a]
            obs = {a: o for a, o in obs.items() if not terms[a]}
        endings = [K.ENDING_NAMES.index(last[a]["ending"]) for a in env.possible_agents]
        steps = [last[a]["steps"] for a in env.possible_agents]
        np.testing.assert_array_equal(endings, res.ending[0, e])
        np.testing.assert_array_equal(steps, res.steps[0, e])
        final = [i for i in last.values() if "fitness" in i]
        assert final and all(i["fitness"] == fit[e] for i in final)
        assert sum(returns.values()) == pytest.approx(fit[e], rel=1e-12)
        all_endings.append(endings)
        all_steps.append(steps)
        outcomes.append(("fail", "half_success", "success").index(final[0]["outcome"]))
        alphas += [0.0 if en in (K.LEFT_BOX, K.OUT_OF_ENERGY) else last[a]["d_start"] - last[a]["d_end"]
                   for en, a in zip(endings, env.possible_agents, strict=True)]
    np.testing.assert_array_equal(outcomes, res.outcome[0])
    _check_summary(ind, all_endings, all_steps, outcomes, fit, float(np.mean(alphas)))
