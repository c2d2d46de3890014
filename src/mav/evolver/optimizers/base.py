"""What every optimiser shares (docs/model.md §7.1): the protocol, the base and the checkpoint checks.

:class:`Optimizer` is what the evolution loop knows. :class:`OptimizerBase` does the work every
algorithm needs, as evosax's base does: ``tell`` checks that it was handed a generation of the
asked shape, ``generation`` reads the state's counter, and the helpers below check a checkpoint's
JSON state. A subclass writes ``init``, ``ask``, ``_tell``, ``state_dict`` and ``load_state``.

Shapes: P individuals a generation, G genes.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol

import numpy as np

from mav.shared.errors import MavError


class Optimizer(Protocol):
    """init / ask / tell / state_dict / load_state. ``ask`` is a pure function of the state (ask
    twice, get the same genomes); ``tell`` gets back what ``ask`` gave."""

    name: ClassVar[str]
    population: int

    def init(self, n_genes: int, seed: int) -> Any:
        """The state before generation 0."""

    def ask(self, state: Any) -> np.ndarray:
        """The genomes (P, G) of the state's generation, to be tested."""

    def tell(self, state: Any, genomes: np.ndarray, fitness: np.ndarray | None = None) -> Any:
        """The state of the next generation, from the asked genomes (P, G) and their fitness (P,)."""

    def generation(self, state: Any) -> int:
        """The generation the state will ask next."""

    def state_dict(self, state: Any) -> dict:
        """The state as plain JSON values (lists, floats, ints)."""

    def load_state(self, doc: dict, n_genes: int, seed: int) -> Any:
        """The state back from ``state_dict``'s output; a damaged one is a MavError."""


class OptimizerBase:
    """The shared half of an optimiser: its settings, and ``tell``'s checks around ``_tell``."""

    name: ClassVar[str]
    population: int

    def tell(self, state: Any, genomes: np.ndarray, fitness: np.ndarray | None = None) -> Any:
        """The next state, from the genomes (P, G) that ``ask`` gave and their fitness (P,); NaN
        fitness counts as the worst. ``tell(state, fitness)`` (the genomes left out) reads them
        from ``ask``, which is a pure function of the state."""
        if fitness is None:
            genomes, fitness = self.ask(state), genomes
        genomes = np.asarray(genomes, dtype=np.float64)
        fitness = np.asarray(fitness, dtype=np.float64)
        if genomes.ndim != 2 or genomes.shape[0] != self.population or fitness.shape != (self.population,):
            raise ValueError(f"{self.name}: tell expects genomes ({self.population}, G) and fitness "
                             f"({self.population},), not {genomes.shape} and {fitness.shape}")
        return self._tell(state, genomes, fitness)

    def _tell(self, state: Any, genomes: np.ndarray, fitness: np.ndarray) -> Any:
        raise NotImplementedError

    def generation(self, state: Any) -> int:
        """The generation the state will ask next."""
        return state.generation


def worst_for_nan(fitness: np.ndarray) -> np.ndarray:
    """Fitness with NaN (and -inf) replaced by one below the lowest finite value, +inf by one above
    the highest: the ranking the GA's ``rank`` gives, as numbers a strategy can weigh."""
    f = np.asarray(fitness, dtype=np.float64).copy()
    bad = ~np.isfinite(f)
    if bad.any():
        finite = f[~bad]
        low = finite.min() if finite.size else 0.0
        f[bad & ~(f == np.inf)] = low - 1.0
        f[f == np.inf] = (finite.max() if finite.size else 0.0) + 1.0
    return f


# --- checks of a checkpoint's optimiser state ------------------------------------------------


def only_numbers(value: Any) -> bool:
    """True for a number or nested lists of numbers (JSON's: no strings, no booleans)."""
    if isinstance(value, list):
        return all(only_numbers(v) for v in value)
    return type(value) in (int, float)


def float_matrix(value: Any, what: str, shape: tuple[int, ...]) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape``; anything else is a one-line MavError."""
    if not only_numbers(value):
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


def int_field(doc: dict, key: str) -> int:
    """``doc[key]`` as a non-negative integer, or a one-line MavError."""
    v = doc.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or v < 0:
        raise MavError(f"checkpoint: {key!r} must be a non-negative integer")
    return v


def told_rows(doc: dict, g: int, population: int):
    """The checkpoint's ``told_fitness``, checked: ``g`` rows of ``population`` numbers each, as arrays."""
    told = doc.get("told_fitness")
    if not isinstance(told, list) or len(told) != g:
        raise MavError(f"checkpoint: told_fitness must list the fitness of {g} generations")
    for i, row in enumerate(told):
        try:
            if not only_numbers(row):
                raise ValueError
            f = np.asarray(row, dtype=np.float64)
        except (TypeError, ValueError):
            raise MavError(f"checkpoint: told_fitness[{i}] is not a list of numbers") from None
        if f.shape != (population,):
            raise MavError(f"checkpoint: told_fitness[{i}] has {f.size} values, expected {population}")
        yield f
