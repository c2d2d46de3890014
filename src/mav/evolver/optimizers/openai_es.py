"""OpenAI-ES (Salimans et al. 2017, https://arxiv.org/abs/1703.03864) as evorobotpy2 runs it
(docs/model.md §7): antithetic pairs, centred-rank fitness shaping, Adam, weight decay. Each
generation also evaluates the centre.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from mav.evolver.optimizers.base import (
    OptimizerBase,
    float_matrix,
    int_field,
    told_rows,
    worst_for_nan,
)
from mav.shared import seeding
from mav.shared.config import OpenAIES
from mav.shared.errors import MavError


@dataclass(frozen=True)
class ESState:
    """The centre (G,), Adam's moments (G,) and the generation; ``told`` is every generation's
    fitness (P,), centre first: what the state must replay to (``load_state``)."""

    centre: np.ndarray
    m: np.ndarray
    v: np.ndarray
    generation: int
    seed: int
    told: tuple[list, ...] = ()


class OpenAIESOptimizer(OptimizerBase):
    """OpenAI-ES (Salimans et al. 2017) as evorobotpy2 runs it."""

    name: ClassVar[str] = "openai-es"

    def __init__(self, config: OpenAIES | None = None, **fields: Any) -> None:
        self.config = c = config if config is not None else OpenAIES(**fields)
        self.pairs, self.sigma, self.learning_rate, self.weight_decay = c.pairs, c.sigma, c.learning_rate, c.weight_decay
        self.beta1, self.beta2, self.epsilon, self.init_range = c.beta1, c.beta2, c.epsilon, c.init_range
        self.population = c.population

    def init(self, n_genes: int, seed: int) -> ESState:
        rng = seeding.stream(seed, seeding.INIT)
        centre = rng.uniform(-self.init_range, self.init_range, n_genes) if self.init_range else np.zeros(n_genes)
        return ESState(centre, np.zeros(n_genes), np.zeros(n_genes), 0, seed)

    def _noise(self, state: ESState) -> np.ndarray:
        """The generation's perturbations (pairs, G), a pure function of (seed, generation)."""
        return seeding.stream(state.seed, seeding.OPTIMIZER_NOISE, state.generation).standard_normal(
            (self.pairs, state.centre.size))

    def ask(self, state: ESState) -> np.ndarray:
        eps = self._noise(state)
        out = np.empty((self.population, state.centre.size))
        out[0] = state.centre
        out[1::2] = state.centre + self.sigma * eps
        out[2::2] = state.centre - self.sigma * eps
        return out

    def _tell(self, state: ESState, genomes: np.ndarray, fitness: np.ndarray) -> ESState:
        # the gradient weighs the generation's own noise (what ask added to the centre), drawn again
        util = _centred_ranks(worst_for_nan(fitness)[1:])
        w = util[0::2] - util[1::2]
        eps = self._noise(state)
        grad = (w @ eps) / (2 * self.pairs * self.sigma)
        step_dir = -grad + self.weight_decay * state.centre  # Adam minimises
        t = state.generation + 1
        m = self.beta1 * state.m + (1 - self.beta1) * step_dir
        v = self.beta2 * state.v + (1 - self.beta2) * step_dir * step_dir
        a = self.learning_rate * math.sqrt(1 - self.beta2**t) / (1 - self.beta1**t)
        centre = state.centre - a * m / (np.sqrt(v) + self.epsilon)
        return ESState(centre, m, v, t, state.seed, (*state.told, fitness.tolist()))

    def state_dict(self, state: ESState) -> dict:
        return {"generation": state.generation, "centre": state.centre.tolist(),
                "adam_m": state.m.tolist(), "adam_v": state.v.tolist(), "told_fitness": list(state.told)}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> ESState:
        """The state as written; with ``told_fitness`` (mav 0.3 and later) it must also be the state
        that replaying every told generation from the seed gives, bit for bit (milliseconds a
        generation), so an edited centre or Adam moment is refused, not resumed."""
        g = int_field(doc, "generation")
        c = float_matrix(doc.get("centre"), "centre", (n_genes,))
        m = float_matrix(doc.get("adam_m"), "adam_m", (n_genes,))
        v = float_matrix(doc.get("adam_v"), "adam_v", (n_genes,))
        if (v < 0).any():
            raise MavError("checkpoint: adam_v holds negative numbers")
        if "told_fitness" not in doc:  # written before mav kept them: trusted as it is
            return ESState(c, m, v, g, seed)
        state = self.init(n_genes, seed)
        for f in told_rows(doc, g, self.population):
            state = self.tell(state, self.ask(state), f)
        for name, got, want in (("centre", c, state.centre), ("adam_m", m, state.m), ("adam_v", v, state.v)):
            if not np.array_equal(got, want):
                raise MavError(f"checkpoint: {name} is not what its told fitness gives (edited or corrupted)")
        return state


def _centred_ranks(f: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5], highest fitness highest (ties broken by position)."""
    n = f.size
    ranks = np.empty(n)
    ranks[np.argsort(f, kind="stable")] = np.arange(n)
    return ranks / (n - 1) - 0.5 if n > 1 else np.zeros(n)
