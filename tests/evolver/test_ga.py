"""The genetic algorithm (docs/model.md §7)."""

from __future__ import annotations

import numpy as np

from mav.evolver.optimizers import ga as GA
from mav.shared.config import GA as GAConfig


def _tell(fitness, seed=0, n_genes=20):
    cfg = GAConfig()
    state = GA.initial(cfg, n_genes, seed)
    return cfg, state, GA.tell(state, np.asarray(fitness, dtype=float), cfg)


def test_initial_genes_are_uniform_in_the_init_range():
    cfg = GAConfig()
    s = GA.initial(cfg, 500, 1)
    assert s.population.shape == (30, 500) and s.generation == 0 and s.seed == 1
    assert s.population.min() >= -10 and s.population.max() <= 10
    assert abs(s.population.mean()) < 0.3 and s.population.std() > 5.5


def test_one_unmutated_elite_24_mutants_and_5_immigrants():
    fitness = np.arange(30.0)  # individual 29 is the best
    cfg, old, new = _tell(fitness, n_genes=200)
    pop = new.population
    assert pop.shape == (30, 200) and new.generation == 1
    parents = old.population[[29, 28, 27, 26, 25]]
    assert np.array_equal(pop[0], parents[0])  # the elite
    mutated = [i for i in range(25) if not np.array_equal(pop[i], parents[i // 5])]
    assert len(mutated) == 24 and 0 not in mutated
    for i in range(25):  # every offspring is near its own parent
        assert np.abs(pop[i] - parents[i // 5]).max() <= 0.05 + 1e-12
    imm = pop[25:]
    assert all(np.abs(imm[j] - old.population).max(axis=1).min() > 1.0 for j in range(5))
    assert imm.min() >= -10 and imm.max() <= 10


def test_mutation_statistics():
    """Each gene mutates with probability 0.1 by a uniform value in [-0.05, 0.05]."""
    cfg, old, new = _tell(np.arange(30.0), n_genes=4000)
    parents = old.population[[29, 28, 27, 26, 25]]
    delta = new.population[1:25] - np.repeat(parents, 5, axis=0)[1:25]
    changed = delta != 0
    frac = changed.mean()
    n = changed.size
    assert abs(frac - 0.1) < 4 * np.sqrt(0.1 * 0.9 / n)
    d = delta[changed]
    assert d.min() >= -0.05 and d.max() <= 0.05
    assert abs(d.mean()) < 0.002 and abs(d.std() - 0.1 / np.sqrt(12)) < 0.002


def test_nan_fitness_counts_as_the_worst():
    f = np.full(30, np.nan)
    f[7] = -1e9
    assert GA.rank(f)[0] == 7
    f = np.arange(30.0)
    f[29] = np.nan
    assert GA.rank(f)[0] == 28 and GA.rank(f)[-1] == 29


def test_ties_keep_the_lower_index_first():
    f = np.zeros(30)
    f[[4, 9, 2]] = 5.0
    assert list(GA.rank(f)[:3]) == [2, 4, 9]


def test_same_seed_same_next_generation_and_different_seeds_differ():
    _, _, a = _tell(np.arange(30.0), seed=3)
    _, _, b = _tell(np.arange(30.0), seed=3)
    _, _, c = _tell(np.arange(30.0), seed=4)
    assert np.array_equal(a.population, b.population)
    assert not np.array_equal(a.population, c.population)


def test_compiled_rank_equals_a_stable_numpy_sort():
    rng = np.random.default_rng(1)
    for _ in range(200):
        f = rng.integers(0, 6, 30).astype(float)  # many ties
        f[rng.random(30) < 0.1] = np.nan
        ref = np.argsort(-np.where(np.isnan(f), -np.inf, f), kind="stable")
        assert np.array_equal(GA.rank(f), ref)
