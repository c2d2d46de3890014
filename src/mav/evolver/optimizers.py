"""Optimisers behind one protocol: init / ask / tell / state_dict / load_state (docs/model.md §7.1).

The evolution loop knows only :class:`Optimizer`. Each optimiser is a small object holding its
hyperparameters (a frozen pydantic model, so it is a field of the experiment and of every
champion file) and a separate *state* (what evolves). ``state_dict`` turns the state into plain
JSON values and ``load_state`` back, bit for bit: a checkpoint stores
``{"optimizer": name, "state": state_dict}`` and nothing is pickled.

- ``ga``: the paper's simple genetic algorithm (mav.evolver.ga).
- ``cma-es``: the reference CMA-ES, pycma's ``CMAEvolutionStrategy`` through ask/tell. pycma's
  object cannot be written to JSON (its state is a graph of Python objects, normally pickled), so
  the state is what determines it: the told fitness of every generation so far. ``load_state``
  replays ask/tell from the seed with the same normal draws, which rebuilds the identical search
  distribution (a few milliseconds a generation).
- ``openai-es``: OpenAI-ES (Salimans et al. 2017) as evorobotpy2 runs it: antithetic pairs,
  centred-rank fitness shaping, Adam, weight decay. Each generation also evaluates the centre.

Fitness is maximised; NaN fitness counts as the worst. Every draw is a pure function of (seed,
purpose, generation), so results do not depend on threads, interruptions or resumes.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, ClassVar, Protocol

import numpy as np

from mav.evolver import ga as GA
from mav.shared import seeding
from mav.shared.config import CMAES, OpenAIES
from mav.shared.config import GA as GAConfig
from mav.shared.errors import MavError

OPTIMIZER_NOISE = 5
"""Seeding purpose of the normal draws of CMA-ES and OpenAI-ES (the GA uses INIT/REPRODUCTION)."""


class Optimizer(Protocol):
    """What the evolution loop needs of an optimiser. ``P`` individuals a generation, ``G`` genes."""

    name: ClassVar[str]

    def init(self, n_genes: int, seed: int) -> Any:
        """The state before generation 0."""

    def ask(self, state: Any) -> np.ndarray:
        """The genomes (P, G) of the state's generation, to be tested."""

    def tell(self, state: Any, fitness: np.ndarray) -> Any:
        """The state of the next generation, from the fitness (P,) of the asked genomes."""

    def generation(self, state: Any) -> int:
        """The generation the state will ask next."""

    def state_dict(self, state: Any) -> dict:
        """The state as plain JSON values (lists, floats, ints)."""

    def load_state(self, doc: dict, n_genes: int, seed: int) -> Any:
        """The state back from ``state_dict``'s output; a damaged one is a MavError."""


def _worst_for_nan(fitness: np.ndarray) -> np.ndarray:
    """Fitness with NaN (and -inf) replaced by one below the lowest finite value."""
    f = np.asarray(fitness, dtype=np.float64).copy()
    bad = ~np.isfinite(f)
    if bad.any():
        finite = f[~bad]
        low = finite.min() if finite.size else 0.0
        f[bad & ~(f == np.inf)] = low - 1.0
        f[f == np.inf] = (finite.max() if finite.size else 0.0) + 1.0
    return f


def _only_numbers(value: Any) -> bool:
    """True for a number or nested lists of numbers (JSON's: no strings, no booleans)."""
    if isinstance(value, list):
        return all(_only_numbers(v) for v in value)
    return type(value) in (int, float)


def _float_matrix(value: Any, what: str, shape: tuple[int, ...]) -> np.ndarray:
    if not _only_numbers(value):
        raise MavError(f"checkpoint: {what} is not an array of numbers")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise MavError(f"checkpoint: {what} is not an array of numbers") from None
    if arr.shape != shape:
        raise MavError(f"checkpoint: {what} has shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise MavError(f"checkpoint: {what} holds non-finite numbers")
    return arr


def _int_field(doc: dict, key: str) -> int:
    v = doc.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or v < 0:
        raise MavError(f"checkpoint: {key!r} must be a non-negative integer")
    return v


# --- the paper's GA -------------------------------------------------------------------------


class GAOptimizer:
    """The paper's GA as an optimiser (docs/model.md §7.1)."""

    name: ClassVar[str] = "ga"

    def __init__(self, config: GAConfig | None = None) -> None:
        self.ga = config if config is not None else GAConfig()
        self.population = self.ga.population

    def init(self, n_genes: int, seed: int) -> _GAState:
        st = GA.initial(self.ga, n_genes, seed)
        return _GAState(st.population, st.generation, seed)

    def ask(self, state: _GAState) -> np.ndarray:
        return state.population

    def tell(self, state: _GAState, fitness: np.ndarray) -> _GAState:
        draws = _ga_draws(self.ga, state.population.shape[1], state.seed)
        st = GA.tell(GA.GAState(state.population, state.generation), fitness, self.ga, state.seed, draws)
        return _GAState(st.population, st.generation, state.seed)

    def generation(self, state: _GAState) -> int:
        return state.generation

    def state_dict(self, state: _GAState) -> dict:
        return {"generation": state.generation, "population": state.population.tolist()}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> _GAState:
        pop = _float_matrix(doc.get("population"), "population", (self.ga.population, n_genes))
        return _GAState(pop, _int_field(doc, "generation"), seed)


@dataclass(frozen=True)
class _GAState:
    population: np.ndarray
    generation: int
    seed: int


@lru_cache(maxsize=4)
def _ga_draws(ga: GAConfig, n_genes: int, seed: int) -> seeding.BlockUniforms:
    """The GA's reproduction uniforms, kept across generations (a pure function of its key)."""
    return GA.reproduction_draws(ga, n_genes, seed)


# --- CMA-ES (pycma) -------------------------------------------------------------------------


class CMAESOptimizer:
    """CMA-ES, the reference implementation (pycma), through ask/tell."""

    name: ClassVar[str] = "cma-es"

    def __init__(self, config: CMAES | None = None, **fields: Any) -> None:
        self.config = config if config is not None else CMAES(**fields)
        c = self.config
        self.population, self.sigma0, self.mean0, self.diagonal = c.population, c.sigma0, c.mean0, c.diagonal
        self.restart_after = c.restart_after

    def init(self, n_genes: int, seed: int) -> _CMAState:
        return _CMAState(self._strategy(n_genes, seed), generation=0, told=[], pending=None, seed=seed)

    def _strategy(self, n_genes: int, seed: int, restart: int = 0):
        try:
            import cma
        except ImportError:  # pragma: no cover - cma is a dependency
            raise MavError("the cma-es optimiser needs the 'cma' package (pip install cma)") from None
        # the first search draws from the run's noise stream; restart k from its own (k, ) sub-stream
        rng = seeding.stream(seed, OPTIMIZER_NOISE, *((restart,) if restart else ()))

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

    def ask(self, state: _CMAState) -> np.ndarray:
        if state.pending is None:
            state.pending = np.asarray(state.es.ask(), dtype=np.float64)
        return state.pending

    def tell(self, state: _CMAState, fitness: np.ndarray) -> _CMAState:
        x = self.ask(state)
        f = np.asarray(fitness, dtype=np.float64)
        _tell_cma(state.es, x, f)
        g = state.generation + 1
        es, restarts, best, best_at = state.es, state.restarts, state.best, state.best_at
        top = float(np.max(f[np.isfinite(f)])) if np.isfinite(f).any() else -math.inf
        if top > best:
            best, best_at = top, g
        if self.restart_after and g - best_at >= self.restart_after:  # stalled: a new search
            restarts += 1
            es = self._strategy(x.shape[1], state.seed, restarts)
            best, best_at = -math.inf, g
        return _CMAState(es, g, [*state.told, f.tolist()], None, state.seed, restarts, best, best_at)

    def generation(self, state: _CMAState) -> int:
        return state.generation

    def state_dict(self, state: _CMAState) -> dict:
        # "restarts" is for the reader: a resume derives it again from the told fitness
        return {"generation": state.generation, "restarts": state.restarts, "told_fitness": state.told}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> _CMAState:
        g = _int_field(doc, "generation")
        state = self.init(n_genes, seed)
        for f in _told_rows(doc, g, self.population):
            state = self.tell(state, f)
        return state


def _told_rows(doc: dict, g: int, population: int):
    """The checkpoint's ``told_fitness``, checked: ``g`` rows of ``population`` numbers each, as arrays."""
    told = doc.get("told_fitness")
    if not isinstance(told, list) or len(told) != g:
        raise MavError(f"checkpoint: told_fitness must list the fitness of {g} generations")
    for i, row in enumerate(told):
        try:
            if not _only_numbers(row):
                raise ValueError
            f = np.asarray(row, dtype=np.float64)
        except (TypeError, ValueError):
            raise MavError(f"checkpoint: told_fitness[{i}] is not a list of numbers") from None
        if f.shape != (population,):
            raise MavError(f"checkpoint: told_fitness[{i}] has {f.size} values, expected {population}")
        yield f


@dataclass
class _CMAState:
    """pycma's strategy and what rebuilds it: every generation's told fitness (a resume replays
    them). ``restarts``, ``best`` and ``best_at`` (the best generation-best fitness of the current
    search, and when) follow from the told fitness too."""

    es: Any
    generation: int
    told: list = field(default_factory=list)
    pending: np.ndarray | None = None
    seed: int = 0
    restarts: int = 0
    best: float = -math.inf
    best_at: int = 0


def _tell_cma(es, x: np.ndarray, fitness: np.ndarray) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        es.tell(list(x), (-_worst_for_nan(fitness)).tolist())  # pycma minimises


# --- OpenAI-ES ------------------------------------------------------------------------------


class OpenAIESOptimizer:
    """OpenAI-ES (Salimans et al. 2017) as evorobotpy2 runs it."""

    name: ClassVar[str] = "openai-es"

    def __init__(self, config: OpenAIES | None = None, **fields: Any) -> None:
        self.config = c = config if config is not None else OpenAIES(**fields)
        self.pairs, self.sigma, self.learning_rate, self.weight_decay = c.pairs, c.sigma, c.learning_rate, c.weight_decay
        self.beta1, self.beta2, self.epsilon, self.init_range = c.beta1, c.beta2, c.epsilon, c.init_range
        self.population = c.population

    def init(self, n_genes: int, seed: int) -> _ESState:
        rng = seeding.stream(seed, seeding.INIT)
        centre = rng.uniform(-self.init_range, self.init_range, n_genes) if self.init_range else np.zeros(n_genes)
        return _ESState(centre, np.zeros(n_genes), np.zeros(n_genes), 0, seed)

    def _noise(self, state: _ESState) -> np.ndarray:
        return seeding.stream(state.seed, OPTIMIZER_NOISE, state.generation).standard_normal(
            (self.pairs, state.centre.size))

    def ask(self, state: _ESState) -> np.ndarray:
        eps = self._noise(state)
        out = np.empty((self.population, state.centre.size))
        out[0] = state.centre
        out[1::2] = state.centre + self.sigma * eps
        out[2::2] = state.centre - self.sigma * eps
        return out

    def tell(self, state: _ESState, fitness: np.ndarray) -> _ESState:
        f = _worst_for_nan(fitness)[1:]
        util = _centred_ranks(f)
        w = util[0::2] - util[1::2]
        eps = self._noise(state)
        grad = (w @ eps) / (2 * self.pairs * self.sigma)
        step_dir = -grad + self.weight_decay * state.centre  # Adam minimises
        t = state.generation + 1
        m = self.beta1 * state.m + (1 - self.beta1) * step_dir
        v = self.beta2 * state.v + (1 - self.beta2) * step_dir * step_dir
        a = self.learning_rate * math.sqrt(1 - self.beta2**t) / (1 - self.beta1**t)
        centre = state.centre - a * m / (np.sqrt(v) + self.epsilon)
        return _ESState(centre, m, v, t, state.seed, [*state.told, np.asarray(fitness, dtype=np.float64).tolist()])

    def generation(self, state: _ESState) -> int:
        return state.generation

    def state_dict(self, state: _ESState) -> dict:
        return {"generation": state.generation, "centre": state.centre.tolist(),
                "adam_m": state.m.tolist(), "adam_v": state.v.tolist(), "told_fitness": state.told}

    def load_state(self, doc: dict, n_genes: int, seed: int) -> _ESState:
        """The state as written; with ``told_fitness`` (mav 0.3 and later) it must also be the state
        that replaying every told generation from the seed gives, bit for bit (milliseconds a
        generation), so an edited centre or Adam moment is refused, not resumed."""
        g = _int_field(doc, "generation")
        c = _float_matrix(doc.get("centre"), "centre", (n_genes,))
        m = _float_matrix(doc.get("adam_m"), "adam_m", (n_genes,))
        v = _float_matrix(doc.get("adam_v"), "adam_v", (n_genes,))
        if (v < 0).any():
            raise MavError("checkpoint: adam_v holds negative numbers")
        if "told_fitness" not in doc:  # written before mav kept them: trusted as it is
            return _ESState(c, m, v, g, seed)
        state = self.init(n_genes, seed)
        for f in _told_rows(doc, g, self.population):
            state = self.tell(state, f)
        for name, got, want in (("centre", c, state.centre), ("adam_m", m, state.m), ("adam_v", v, state.v)):
            if not np.array_equal(got, want):
                raise MavError(f"checkpoint: {name} is not what its told fitness gives (edited or corrupted)")
        return state


@dataclass
class _ESState:
    centre: np.ndarray
    m: np.ndarray
    v: np.ndarray
    generation: int
    seed: int
    told: list = field(default_factory=list)
    """Every generation's fitness (P,), centre first: what the state must replay to (``load_state``)."""


def _centred_ranks(f: np.ndarray) -> np.ndarray:
    """Ranks scaled to [-0.5, 0.5], highest fitness highest (ties broken by position)."""
    n = f.size
    ranks = np.empty(n)
    ranks[np.argsort(f, kind="stable")] = np.arange(n)
    return ranks / (n - 1) - 0.5 if n > 1 else np.zeros(n)


REGISTRY: dict[str, type] = {"ga": GAOptimizer, "cma-es": CMAESOptimizer, "openai-es": OpenAIESOptimizer}
"""Optimiser name -> its implementation (built from the config of that name, mav.shared.config)."""


def make_optimizer(config: GAConfig | CMAES | OpenAIES) -> Optimizer:
    """The optimiser an experiment's ``optimizer`` field describes."""
    return REGISTRY[config.name](config)


def population_size(opt) -> int:
    """Individuals tested a generation."""
    return opt.population
