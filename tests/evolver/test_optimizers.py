"""The optimiser protocol: every optimiser learns, and its JSON state resumes bit-identically."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mav.evolver.optimizers import (
    REGISTRY,
    CMAESOptimizer,
    GAOptimizer,
    OpenAIESOptimizer,
)
from mav.shared.config import OPTIMIZERS, Architecture, Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import GenerationStarts, summarise, validation_starts
from mav.shared.simulate import simulate

ALL = [GAOptimizer(), CMAESOptimizer(), OpenAIESOptimizer()]


def _fitness_of(pop: np.ndarray) -> np.ndarray:
    """A smooth toy fitness (maximum at genes = 1), with one NaN to count as the worst."""
    f = -((pop - 1.0) ** 2).sum(axis=1)
    f[-1] = np.nan
    return f


@pytest.mark.parametrize("opt", ALL, ids=lambda o: o.name)
def test_state_through_json_gives_the_same_next_generations(opt):
    """ask/tell, then a JSON round trip of the state: the next generations are bit-identical."""
    G, seed = 7, 3
    a = opt.init(G, seed)
    for _ in range(5):
        pa = opt.ask(a)
        a = opt.tell(a, pa, _fitness_of(pa))
    doc = json.loads(json.dumps({"optimizer": opt.name, "state": opt.state_dict(a)}))
    b = opt.load_state(doc["state"], G, seed)
    assert opt.generation(b) == opt.generation(a) == 5
    for _ in range(3):
        pa, pb = opt.ask(a), opt.ask(b)
        assert pa.shape == (opt.population, G)
        np.testing.assert_array_equal(pa, pb)
        a, b = opt.tell(a, pa, _fitness_of(pa)), opt.tell(b, pb, _fitness_of(pb))


@pytest.mark.parametrize("opt", ALL, ids=lambda o: o.name)
def test_same_seed_same_populations_other_seed_other(opt):
    a, b, c = opt.init(5, 1), opt.init(5, 1), opt.init(5, 2)
    for _ in range(3):
        pa, pb, pc = opt.ask(a), opt.ask(b), opt.ask(c)
        np.testing.assert_array_equal(pa, pb)
        a, b, c = (opt.tell(s, p, _fitness_of(p)) for s, p in ((a, pa), (b, pb), (c, pc)))
    assert not np.array_equal(opt.ask(a), opt.ask(c))


@pytest.mark.parametrize("opt", [CMAESOptimizer(), OpenAIESOptimizer()], ids=lambda o: o.name)
def test_strategies_climb_a_smooth_toy_fitness(opt):
    """From the origin (fitness -6), 60 generations bring a generation's best near the optimum."""
    s = opt.init(6, 0)
    for _ in range(60):
        s = opt.tell(s, _fitness_of(opt.ask(s)))
    assert np.nanmax(_fitness_of(opt.ask(s))) > -0.5


@pytest.mark.parametrize(("opt", "gens", "threshold"), [
    (CMAESOptimizer(), 60, 0.8),     # measured 0.955 at 50 generations, seed 0
    (OpenAIESOptimizer(), 150, 0.8),  # measured 0.92 at 125, 0.93 / 0.905 at 200, seeds 0, 1
], ids=["cma-es", "openai-es"])
def test_strategies_learn_the_static_task_with_roll(opt, gens, threshold):
    """Static target, architecture 5 (pitch and roll): validation success above the threshold."""
    exp = Experiment(architecture=Architecture.from_number(5), generations=gens, seed=0)
    starts, val = GenerationStarts(exp), validation_starts(exp)
    s, best = opt.init(exp.genome_length, exp.seed), 0.0
    for g in range(gens):
        pop = opt.ask(s)
        res, _ = simulate(pop, exp.scenario, exp.architecture, starts.get(g))
        if g % 10 == 9:
            v = summarise(simulate(pop[res.best], exp.scenario, exp.architecture, val)[0], exp)
            best = max(best, v.success_rate)
        s = opt.tell(s, pop, res.fitness)
    assert best >= threshold


def test_damaged_states_are_one_line_errors():
    G = 4
    ga, cma_, es = GAOptimizer(), CMAESOptimizer(population=4), OpenAIESOptimizer(pairs=2)
    bad = [
        (ga, {"generation": 1, "population": [[1.0] * G]}),
        (ga, {"generation": -1, "population": [[0.0] * G] * 30}),
        (ga, {"generation": 1, "population": [[float("nan")] * G] * 30}),
        (ga, {"generation": 1, "population": "x"}),
        (cma_, {"generation": 2, "told_fitness": [[0.0] * 4]}),
        (cma_, {"generation": 1, "told_fitness": [[0.0] * 3]}),
        (es, {"generation": 1, "centre": [0.0] * G, "adam_m": [0.0] * G}),
        (es, {"generation": 1, "centre": [0.0] * G, "adam_m": [0.0] * G, "adam_v": [-1.0] * G}),
    ]
    for opt, doc in bad:
        with pytest.raises(MavError) as e:
            opt.load_state(doc, G, 0)
        assert "\n" not in str(e.value) and str(e.value).startswith("checkpoint:")


def test_registry_names_match_the_classes_and_the_settings():
    assert {k: v().name for k, v in REGISTRY.items()} == {k: k for k in REGISTRY}
    assert list(REGISTRY) == list(OPTIMIZERS)  # every optimiser has settings and an implementation


@pytest.mark.parametrize("opt", ALL, ids=lambda o: o.name)
def test_ask_is_a_pure_function_of_the_state_and_tell_leaves_it_as_it_was(opt):
    """Asking twice gives the same genomes; telling makes a new state and the told one still asks
    what it asked (no optimiser keeps what it gave out in hidden state)."""
    s = opt.init(5, 4)
    p = opt.ask(s)
    np.testing.assert_array_equal(opt.ask(s), p)
    before = p.copy()
    n = opt.tell(s, p, _fitness_of(p))
    assert opt.generation(n) == 1 and opt.generation(s) == 0
    np.testing.assert_array_equal(opt.ask(s), before)


@pytest.mark.parametrize("opt", ALL, ids=lambda o: o.name)
def test_tell_refuses_a_generation_of_another_shape(opt):
    s = opt.init(5, 0)
    p = opt.ask(s)
    with pytest.raises(ValueError, match="tell expects"):
        opt.tell(s, p[:-1], _fitness_of(p)[:-1])


def _flat(pop: np.ndarray) -> np.ndarray:
    """A fitness that never improves: every generation-best equals the first."""
    return np.zeros(pop.shape[0])


def test_cma_es_restarts_after_a_stall_and_resumes_through_json():
    """``restart_after``: a stalled search starts again from mean0 and sigma0 with fresh noise; the
    restarts follow from the told fitness, so a JSON round trip gives the same next generations."""
    G, seed = 6, 2
    opt = CMAESOptimizer(population=8, restart_after=3, sigma0=2.0, mean0=1.0)
    s = opt.init(G, seed)
    for _ in range(8):  # generation 1 sets the best, none better after it: a restart at 4; then 5, and 8
        s = opt.tell(s, _flat(opt.ask(s)))
    assert s.restarts == 2 and opt.state_dict(s)["restarts"] == 2
    fresh = opt.ask(s)
    assert abs(fresh.mean() - 1.0) < 1.0 and 1.0 < fresh.std() < 3.0  # around mean0, spread ~ sigma0
    assert not np.array_equal(fresh, opt.ask(opt.init(G, seed)))  # the restart's own noise
    doc = json.loads(json.dumps(opt.state_dict(s)))
    b = opt.load_state(doc, G, seed)
    assert b.restarts == 2
    for _ in range(4):
        pa, pb = opt.ask(s), opt.ask(b)
        np.testing.assert_array_equal(pa, pb)
        s, b = opt.tell(s, _flat(pa)), opt.tell(b, _flat(pb))
    assert s.restarts == b.restarts == 3


def test_cma_es_without_restart_after_never_restarts_and_improving_searches_do_not():
    s = (opt := CMAESOptimizer(population=8)).init(5, 0)
    for _ in range(10):
        s = opt.tell(s, _flat(opt.ask(s)))
    assert s.restarts == 0
    s = (opt := CMAESOptimizer(population=8, restart_after=5)).init(5, 0)
    for k in range(12):  # a fitness that rises every generation
        s = opt.tell(s, np.full(8, float(k)))
    assert s.restarts == 0


@pytest.mark.parametrize("opt", ALL, ids=lambda o: o.name)
def test_tell_without_the_genomes_tells_what_ask_gives(opt):
    """``tell(state, fitness)`` reads the genomes from ``ask``: the same next generations."""
    a, b = opt.init(5, 6), opt.init(5, 6)
    for _ in range(4):
        pa, pb = opt.ask(a), opt.ask(b)
        np.testing.assert_array_equal(pa, pb)
        a, b = opt.tell(a, pa, _fitness_of(pa)), opt.tell(b, _fitness_of(pb))
    assert json.dumps(opt.state_dict(a)) == json.dumps(opt.state_dict(b))  # NaN != NaN, but its text is one
