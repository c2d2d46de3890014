"""The claims' statistics (mav.studies.claims): one-sided permutation and sign-flip tests over
seeds, exact or Monte Carlo, and the verdict of a comparison."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mav.studies.claims_spec import _EPS, RESAMPLES

# ---------------------------------------------------------------------------------------------
# Tests


@dataclass(frozen=True)
class Comparison:
    """One directional test: is ``d`` = mean(higher) - mean(lower) - shift above 0?"""

    d: float
    p: float
    """One-sided p-value for d > 0."""
    p_reverse: float
    """One-sided p-value for d < 0."""
    exact: bool


def _splits(n: int, sizes: list[int]) -> Iterator[tuple[int, ...]]:
    """Every assignment of n items to cells of these sizes, as an order of the indices."""

    def rec(pool: tuple[int, ...], sizes: list[int]) -> Iterator[tuple[int, ...]]:
        if len(sizes) == 1:
            yield pool
            return
        for first in itertools.combinations(pool, sizes[0]):
            left = tuple(i for i in pool if i not in first)
            for tail in rec(left, sizes[1:]):
                yield first + tail

    yield from rec(tuple(range(n)), sizes)


def _count(sizes: list[int]) -> int:
    return math.factorial(sum(sizes)) // math.prod(math.factorial(s) for s in sizes)


def _p_values(stats: np.ndarray, observed: float, exact: bool) -> tuple[float, float]:
    tol = 1e-9 * (1.0 + abs(observed))
    ge = int(np.count_nonzero(stats >= observed - tol))
    le = int(np.count_nonzero(stats <= observed + tol))
    if exact:
        return ge / stats.size, le / stats.size
    return (ge + 1) / (stats.size + 1), (le + 1) / (stats.size + 1)


def permutation_test(lower: list[np.ndarray], higher: list[np.ndarray], *, shift: float = 0.0,
                     rng: np.random.Generator, resamples: int = RESAMPLES) -> Comparison:
    """Is mean(higher cell means) - mean(lower cell means) - shift > 0? Runs are exchanged within
    matched cells (the i-th lower with the i-th higher) when both sides have as many cells, and
    across all cells otherwise."""
    lower = [np.asarray(v, float) + shift for v in lower]
    higher = [np.asarray(v, float) for v in higher]
    if len(lower) == len(higher):
        strata = [([lo], [hi]) for lo, hi in zip(lower, higher, strict=True)]
    else:
        strata = [(lower, higher)]
    counts = [_count([len(v) for v in lo + hi]) for lo, hi in strata]
    exact = math.prod(counts) <= resamples
    n_lo, n_hi = len(lower), len(higher)
    rows = math.prod(counts) if exact else resamples
    lo_sum = np.zeros(rows)
    hi_sum = np.zeros(rows)
    grid = np.unravel_index(np.arange(rows), counts) if exact else None
    for s, (lo, hi) in enumerate(strata):
        cells = lo + hi
        pool = np.concatenate(cells)
        sizes = [len(v) for v in cells]
        if exact:
            orders = np.array(list(_splits(pool.size, sizes)), dtype=np.intp)[grid[s]]
        else:
            orders = rng.permuted(np.tile(np.arange(pool.size), (rows, 1)), axis=1)
        perm = pool[orders]
        edges = np.cumsum([0, *sizes])
        means = [perm[:, edges[i]:edges[i + 1]].mean(axis=1) for i in range(len(cells))]
        lo_sum += sum(means[:len(lo)])
        hi_sum += sum(means[len(lo):])
    stats = hi_sum / n_hi - lo_sum / n_lo
    observed = float(np.mean([v.mean() for v in higher]) - np.mean([v.mean() for v in lower]))
    p, p_rev = _p_values(stats, observed, exact)
    return Comparison(observed, p, p_rev, exact)


def sign_flip_test(cells: list[np.ndarray], *, rng: np.random.Generator,
                   resamples: int = RESAMPLES) -> Comparison:
    """Is the mean of the cell means of ``cells`` (each run's distance to a constant) > 0?
    Each run's sign is flipped at random (a symmetric null about 0)."""
    y = np.concatenate([np.asarray(v, float) for v in cells])
    weights = np.concatenate([np.full(len(v), 1.0 / (len(v) * len(cells))) for v in cells])
    exact = 2 ** y.size <= resamples
    if exact:
        signs = np.array(list(itertools.product((1.0, -1.0), repeat=y.size)))
    else:
        signs = rng.choice(np.array([1.0, -1.0]), size=(resamples, y.size))
    stats = signs @ (weights * y)
    observed = float(weights @ y)
    p, p_rev = _p_values(stats, observed, exact)
    return Comparison(observed, p, p_rev, exact)


def _verdict(t: Comparison, alpha: float) -> str:
    if t.d > _EPS and t.p < alpha:
        return "holds"
    if t.d < -_EPS and t.p_reverse < alpha:
        return "fails"
    return "undecided"


def _combine(verdicts: list[str]) -> str:
    """holds if all hold; fails if any fails; untested if none tested; undecided otherwise."""
    if verdicts and all(v == "holds" for v in verdicts):
        return "holds"
    if "fails" in verdicts:
        return "fails"
    if all(v == "untested" for v in verdicts):
        return "untested"
    return "undecided"
