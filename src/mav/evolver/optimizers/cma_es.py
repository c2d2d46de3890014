"""CMA-ES (Hansen), the reference implementation pycma, through ask/tell (docs/model.md §7).

pycma's ``CMAEvolutionStrategy`` cannot be written to JSON (its state is a graph of Python objects,
normally pickled), so the state a checkpoint stores is what determines it: the told fitness of
every generation so far. ``load_state`` replays ask/tell from the seed with the same normal draws,
which rebuilds the identical search distribution (a few milliseconds a generation).

A state holds the genomes of its generation, drawn when the state is made, so ``ask`` only reads
them. pycma's object itself is advanced in place by ``tell``: a state is told once.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from mav.evolver.optimizers.base import OptimizerBase, int_field, told_rows, worst_for_nan
from mav.shared import seeding
from mav.shared.config import CMAES
from mav.shared.errors import MavError


@dataclass(frozen=True)
class CMAState:
    """pycma's strategy, the genomes (P, G) it asked for this generation, and what rebuilds it:
    every generation's told fitness (a resume replays them). ``restarts``, ``best`` and ``best_at``
    (the best generation-best fitness of the current search, and when) follow from the told fitness too."""

    es: Any
    genomes: np.ndarray
    generation: int
    told: tuple[list, ...]
    seed: int
    restarts: int = 0
    best: float = -math.inf
    best_at: int = 0


class CMAESOptimizer(OptimizerBase):
    """CMA-ES, the reference implementation (pycma), through ask/tell."""

    name: ClassVar[str] = "cma-es"

    def __init__(self, config: CMAES | None = None, **fields: Any) -> None:
        self.config = config if config is not None else CMAES(**fields)
        c = self.config
        self.population, self.sigma0, self.mean0, self.diagonal = c.population, c.sigma0, c.mean0, c.diagonal
        self.restart_after = c.restart_after

    def init(self, n_genes: int, seed: int) -> CMAState:
        es = self._strategy(n_genes, seed)
        return CMAState(es, _ask(es), generation=0, told=(), seed=seed)

    def _strategy(self, n_genes: int, seed: int, restart: int = 0):
        try:
            import cma
        except ImportError:  # pragma: no cover - cma is a dependency
            raise MavError("the cma-es optimiser needs the 'cma' package (pip install cma)") from None
        # the first search draws from the run's noise stream; restart k from its own (k, ) sub-stream
        rng = seeding.stream(seed, seeding.OPTIMIZER_NOISE, *((restart,) if restart else ()))

        def randn(*shape):
            return rng.standard_normal(shape)

        opts = {"popsize": self.population, "randn": randn, "verbose": -9, "verb_disp": 0,
                "verb_log": 0, "verb_filenameprefix": "", "tolfun": 0, "tolfunhist": 0,
                "tolx": 0, "tolstagnation": 10**9, "tolflatfitness": 10**9, "maxiter": math.inf,
                "CMA_diagonal": self.diagonal}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            es = cma.CMAEvolutionStrategy(np.full(n_genes, self.mean0), self.sigma0, opts)
        return es

    def ask(self, state: CMAState) -> np.ndarray:
        return state.genomes

    def _tell(self, state: CMAState, genomes: np.ndarray, fitness: np.ndarray) -> CMAState:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            state.es.tell(list(genomes), (-worst_for_nan(fitness)).tolist())  # pycma minimises
        g = state.generation + 1
        es, restarts, best, best_at = state.es, state.restarts, state.best, state.best_at
        finite = np.isfinite(fitness)
        top = float(np.max(fitness[finite])) if finite.any() else -math.inf
        if top > best:
            best, best_at = top, g
        if self.restart_after and g - best_at >= self.restart_after:  # stalled: a new search
            restarts += 1
            es = self._strategy(genomes.shape[1], state.seed, restarts)
            best, best_at = -math.inf, g
        return CMAState(es, _ask(es), g, (*state.told, fitness.tolist()), state.seed, restarts, best, best_at)

    def state_dict(self, state: CMAState) -> dict:
        # "restarts" is for the reader: a resume derives it again from the told fitness
        return {"generation": state.generation, "restarts": state.restarts, "told_fitness": list(state.told)}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> CMAState:
        g = int_field(doc, "generation")
        state = self.init(n_genes, seed)
        for f in told_rows(doc, g, self.population):
            state = self.tell(state, state.genomes, f)
        return state


def _ask(es) -> np.ndarray:
    """The strategy's next generation of genomes (P, G)."""
    return np.asarray(es.ask(), dtype=np.float64)
