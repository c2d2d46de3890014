"""The paper's simple genetic algorithm (SPEC 7), as state plus plain functions.

``GAState`` holds what evolves (population and generation); ``GA`` (mav.shared.config) holds the
hyperparameters. ``initial`` makes generation 0, ``tell`` turns a tested generation into the next.
Every draw comes from a stream that is a pure function of (seed, purpose, generation), so a resumed
run continues exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mav.shared import seeding
from mav.shared.config import GA


@dataclass(frozen=True)
class GAState:
    """population (P, G) of ``generation``, not yet tested."""

    population: np.ndarray
    generation: int


def initial(ga: GA, n_genes: int, seed: int) -> GAState:
    """Generation 0: genes uniform in [-init_range, init_range]."""
    rng = seeding.stream(seed, seeding.INIT)
    return GAState(rng.uniform(-ga.init_range, ga.init_range, size=(ga.population, n_genes)), 0)


def rank(fitness: np.ndarray) -> np.ndarray:
    """Indices from best to worst; NaN counts as the worst; ties keep the lower index first."""
    f = np.where(np.isnan(fitness), -np.inf, fitness)
    return np.argsort(-f, kind="stable")


def tell(state: GAState, fitness: np.ndarray, ga: GA, seed: int) -> GAState:
    """The next generation: offspring of the top ``parents``, then immigrants (SPEC 7).

    Layout of the result: parent 0's offspring first (the first of them the unmutated elite when
    ``elitism``), then parent 1's, ..., then the immigrants.
    """
    pop = state.population
    order = rank(fitness)
    parents = pop[order[: ga.parents]]
    offspring = np.repeat(parents, ga.offspring_per_parent, axis=0)
    rng = seeding.stream(seed, seeding.MUTATION, state.generation)
    mutate = rng.random(offspring.shape) < ga.mutation_probability
    delta = rng.uniform(-ga.mutation_range, ga.mutation_range, size=offspring.shape)
    if ga.elitism:
        mutate[0] = False
    offspring = offspring + np.where(mutate, delta, 0.0)
    rng_imm = seeding.stream(seed, seeding.IMMIGRANTS, state.generation)
    immigrants = rng_imm.uniform(-ga.init_range, ga.init_range, size=(ga.immigrants, pop.shape[1]))
    return GAState(np.concatenate([offspring, immigrants]), state.generation + 1)
