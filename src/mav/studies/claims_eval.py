"""The claims evaluated on runs (mav.studies.claims): each claim's parts compared per optimiser,
variant and reading."""

from __future__ import annotations

import math
import zlib
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mav.studies.claims_spec import (
    ALPHA,
    DEFAULT_READING,
    RESAMPLES,
    Claim,
    RunRecord,
    Selector,
    Side,
    _cell_values,
    _speed_label,
    record_of,
)
from mav.studies.claims_stats import (
    Comparison,
    _combine,
    _verdict,
    permutation_test,
    sign_flip_test,
)

# ---------------------------------------------------------------------------------------------
# Evaluation


@dataclass(frozen=True)
class PartResult:
    """One comparison of a claim (the whole claim for ``kind = "mean"``, one pair otherwise)."""

    label: str
    lower_mean: float
    lower_runs: int
    higher_mean: float
    higher_runs: int
    seeds: tuple[int, ...]
    """Runs per cell that selects runs."""
    difference: float
    """higher - lower (success rate, 0-1); nan when untested."""
    p_value: float
    p_reverse: float
    verdict: str


@dataclass(frozen=True)
class ClaimResult:
    """One claim checked on one (optimizer, variant) group of runs."""

    claim: Claim
    optimizer: str
    variant: str
    reading: str
    lower_mean: float
    lower_runs: int
    higher_mean: float
    higher_runs: int
    p_value: float
    """Largest p of the parts (nan when a part is untested)."""
    p_reverse: float
    """Smallest reverse p of the parts."""
    parts: tuple[PartResult, ...]
    verdict: str


def _side_cells(side: Side) -> list[tuple[int, float | None]] | float:
    return side.cells() if isinstance(side, Selector) else float(side)


def _cell_label(cell: tuple[int, float | None]) -> str:
    arch, speed = cell
    return str(arch) if speed is None else f"{arch}@{_speed_label(speed)}"


def _side_label(cells: list[tuple[int, float | None]] | float) -> str:
    """"5, 6, 11, 12", "13-24", "5@1/3, 11@1/3" or "50%" (repeated cells once)."""
    if isinstance(cells, float):
        return f"{100 * cells:g}%"
    runs: list[list[tuple[int, float | None]]] = []
    for c in dict.fromkeys(cells):
        last = runs[-1][-1] if runs else None
        if last is not None and c[1] == last[1] and c[0] == last[0] + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    return ", ".join(f"{_cell_label(r[0])}-{_cell_label(r[-1])}" if len(r) > 2 and r[0][1] is None
                     else ", ".join(_cell_label(c) for c in r) for r in runs)


def _mean(values: list[np.ndarray]) -> float:
    return float(np.mean([v.mean() for v in values]))


def _directional(lo: list[np.ndarray] | float, hi: list[np.ndarray] | float, shift: float,
                 rng: np.random.Generator, resamples: int) -> Comparison:
    if isinstance(lo, float):
        return sign_flip_test([v - lo - shift for v in hi], rng=rng, resamples=resamples)
    if isinstance(hi, float):
        return sign_flip_test([hi - shift - v for v in lo], rng=rng, resamples=resamples)
    return permutation_test(lo, hi, shift=shift, rng=rng, resamples=resamples)


def _part(claim: Claim, index: int, lo_cells, hi_cells, runs: Sequence[RunRecord], *,
          alpha: float, resamples: int, seed: int) -> PartResult:
    label = f"{_side_label(lo_cells)} vs {_side_label(hi_cells)}"
    lo = lo_cells if isinstance(lo_cells, float) else [_cell_values(runs, c) for c in lo_cells]
    hi = hi_cells if isinstance(hi_cells, float) else [_cell_values(runs, c) for c in hi_cells]
    sides = [s for s in (lo, hi) if not isinstance(s, float)]
    seeds = tuple(len(v) for s in sides for v in s)
    if min(seeds) == 0:
        nan = math.nan
        return PartResult(label, nan, 0, nan, 0, seeds, nan, nan, nan, "untested")

    def rng(test: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence(
            [seed, zlib.crc32(claim.id.encode()), index, test]))

    if claim.relation == "below":
        tests = [_directional(lo, hi, claim.margin, rng(0), resamples)]
    else:
        tests = [_directional(lo, hi, -claim.margin, rng(0), resamples),
                 _directional(hi, lo, -claim.margin, rng(1), resamples)]
    verdicts = [_verdict(t, alpha) for t in tests]
    lo_m = lo if isinstance(lo, float) else _mean(lo)
    hi_m = hi if isinstance(hi, float) else _mean(hi)
    n = [0 if isinstance(s, float) else sum(len(v) for v in s) for s in (lo, hi)]
    return PartResult(label, lo_m, n[0], hi_m, n[1], seeds, hi_m - lo_m,
                      max(t.p for t in tests), min(t.p_reverse for t in tests), _combine(verdicts))


def _pairs(claim: Claim) -> list[tuple[Any, Any]]:
    lo, hi = _side_cells(claim.lower), _side_cells(claim.higher)
    if claim.kind == "mean":
        return [(lo, hi)]
    if isinstance(lo, float):
        return [(lo, [c]) for c in hi]
    if isinstance(hi, float):
        return [([c], hi) for c in lo]
    return [([a], [b]) for a, b in zip(lo, hi, strict=True)]


def evaluate_claim(claim: Claim, runs: Sequence[RunRecord], *, optimizer: str = "ga",
                   variant: str = "", reading: str = DEFAULT_READING, alpha: float = ALPHA,
                   resamples: int = RESAMPLES, seed: int = 0) -> ClaimResult:
    """One claim on one group of runs (runs of other scenarios are ignored)."""
    runs = [r for r in runs if r.scenario == claim.scenario]
    parts = tuple(_part(claim, i, lo, hi, runs, alpha=alpha, resamples=resamples, seed=seed)
                  for i, (lo, hi) in enumerate(_pairs(claim)))
    side = {}
    for name, s in (("lower", claim.lower), ("higher", claim.higher)):
        cells = _side_cells(s)
        if isinstance(cells, float):
            side[name] = (cells, 0)
        else:
            vals = [v for v in (_cell_values(runs, c) for c in dict.fromkeys(cells)) if v.size]
            side[name] = (_mean(vals) if vals else math.nan, sum(v.size for v in vals))
    tested = [p for p in parts if p.verdict != "untested"]
    p = max(pt.p_value for pt in parts) if len(tested) == len(parts) else math.nan
    p_rev = min((pt.p_reverse for pt in tested), default=math.nan)
    return ClaimResult(claim, optimizer, variant, reading, *side["lower"], *side["higher"], p, p_rev, parts,
                       _combine([pt.verdict for pt in parts]))


def evaluate_claims(claims: Sequence[Claim], runs: Iterable[Any], *, alpha: float = ALPHA,
                    resamples: int = RESAMPLES, seed: int = 0) -> list[ClaimResult]:
    """Every claim whose scenario the runs fly, per (optimizer, variant) group, in claim order."""
    records = [record_of(r) for r in runs]
    groups: dict[tuple[str, str], list[RunRecord]] = {}
    for r in records:
        groups.setdefault((r.optimizer, r.variant), []).append(r)
    out = []
    for (opt, variant), rs in sorted(groups.items()):
        kinds = {r.scenario for r in rs}
        reading = " / ".join(sorted({r.reading for r in rs}))  # one: the variant holds the reading axes
        out += [evaluate_claim(c, rs, optimizer=opt, variant=variant, reading=reading, alpha=alpha,
                               resamples=resamples, seed=seed)
                for c in claims if c.scenario in kinds]
    return out
