"""The paper's simple genetic algorithm (docs/model.md §7): its state, its operators and its optimiser.

``GAState`` holds what evolves (population, generation and the run's seed); ``GA``
(mav.shared.config) holds the hyperparameters. ``initial`` makes generation 0, ``tell`` turns a
tested generation into the next. Every draw is a pure function of (seed, generation)
(``reproduction_draws``), so a resumed run continues exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import ClassVar

import numpy as np
from numba import njit

from mav.evolver.optimizers.base import OptimizerBase, float_matrix, int_field
from mav.shared import seeding
from mav.shared.config import GA


@dataclass(frozen=True)
class GAState:
    """population (P, G) of ``generation``, not yet tested, and the run's seed."""

    population: np.ndarray
    generation: int
    seed: int


def initial(ga: GA, n_genes: int, seed: int) -> GAState:
    """Generation 0: genes uniform in [-init_range, init_range]."""
    rng = seeding.stream(seed, seeding.INIT)
    return GAState(rng.uniform(-ga.init_range, ga.init_range, size=(ga.population, n_genes)), 0, seed)


def rank(fitness: np.ndarray) -> np.ndarray:
    """Indices from best to worst; NaN counts as the worst; ties keep the lower index first."""
    return _rank(np.ascontiguousarray(fitness, dtype=np.float64))


@njit(cache=True)
def _rank(fitness):
    """Stable insertion sort, best first (populations are small); NaN sorts last."""
    n = fitness.shape[0]
    order = np.arange(n)
    key = np.empty(n)
    for i in range(n):
        key[i] = -np.inf if np.isnan(fitness[i]) else fitness[i]
    for i in range(1, n):
        j = i
        while j > 0 and key[order[j - 1]] < key[order[j]]:
            order[j - 1], order[j] = order[j], order[j - 1]
            j -= 1
    return order


@njit(cache=True)
def _reproduce(pop, order, u, parents, per_parent, immigrants, p_mut, r_mut, r_init, elitism):
    """Offspring of the ranked parents, mutated from the uniforms u, then immigrants (docs/model.md §7)."""
    G = pop.shape[1]
    n_off = parents * per_parent
    out = np.empty((n_off + immigrants, G))
    n = n_off * G
    for i in range(n_off):
        src = order[i // per_parent]
        for j in range(G):
            v = pop[src, j]
            k = i * G + j
            if u[k] < p_mut and not (elitism and i == 0):
                v += (2.0 * u[n + k] - 1.0) * r_mut
            out[i, j] = v
    for i in range(immigrants):
        for j in range(G):
            out[n_off + i, j] = (2.0 * u[2 * n + i * G + j] - 1.0) * r_init
    return out


def reproduction_draws(ga: GA, n_genes: int, seed: int) -> seeding.BlockUniforms:
    """The uniforms ``tell`` consumes, per generation: mutation coins, mutation sizes, immigrants."""
    n_off = ga.parents * ga.offspring_per_parent
    return seeding.BlockUniforms(seed, seeding.REPRODUCTION, (2 * n_off + ga.immigrants) * n_genes)


def tell(state: GAState, fitness: np.ndarray, ga: GA, draws: seeding.BlockUniforms | None = None) -> GAState:
    """The next generation: offspring of the top ``parents``, then immigrants (docs/model.md §7).

    Layout of the result: parent 0's offspring first (the first of them the unmutated elite when
    ``elitism``), then parent 1's, ..., then the immigrants. ``draws`` (from
    ``reproduction_draws``) may be kept across generations; the result is the same without it.
    """
    pop = state.population
    if draws is None:
        draws = reproduction_draws(ga, pop.shape[1], state.seed)
    u = draws.row(state.generation)
    new = _reproduce(pop, rank(fitness), u, ga.parents, ga.offspring_per_parent, ga.immigrants,
                     ga.mutation_probability, ga.mutation_range, ga.init_range, ga.elitism)
    return GAState(new, state.generation + 1, state.seed)


@lru_cache(maxsize=4)
def _draws(ga: GA, n_genes: int, seed: int) -> seeding.BlockUniforms:
    """The GA's reproduction uniforms, kept across generations (a pure function of its key)."""
    return reproduction_draws(ga, n_genes, seed)


class GAOptimizer(OptimizerBase):
    """The paper's GA as an optimiser (docs/model.md §7.1)."""

    name: ClassVar[str] = "ga"

    def __init__(self, config: GA | None = None) -> None:
        self.ga = config if config is not None else GA()
        self.population = self.ga.population

    def init(self, n_genes: int, seed: int) -> GAState:
        return initial(self.ga, n_genes, seed)

    def ask(self, state: GAState) -> np.ndarray:
        return state.population

    def _tell(self, state: GAState, genomes: np.ndarray, fitness: np.ndarray) -> GAState:
        told = GAState(genomes, state.generation, state.seed)  # the population ask gave
        return tell(told, fitness, self.ga, _draws(self.ga, genomes.shape[1], state.seed))

    def state_dict(self, state: GAState) -> dict:
        return {"generation": state.generation, "population": state.population.tolist()}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> GAState:
        pop = float_matrix(doc.get("population"), "population", (self.ga.population, n_genes))
        return GAState(pop, int_field(doc, "generation"), seed)
