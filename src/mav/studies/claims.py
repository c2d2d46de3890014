"""The paper's qualitative findings (section III), checked on a study's runs.

A claim compares the champions' validation success of two sides, each either a selection of
runs (architectures, and for the evasive scenario target speeds) or a constant success rate:

- ``kind = "mean"``: one comparison of the two sides' means (a side's mean is the mean over its
  cells of each cell's mean over seeds; a cell is one architecture at one target speed);
- ``kind = "pairs"``: the i-th cell of one side against the i-th cell of the other (or each cell
  against the constant); every pair must hold;
- ``relation = "below"``: lower + margin < higher (a negative margin reads "not worse than");
  ``relation = "close"``: the two sides differ by less than ``margin``.

Each directional comparison gets a one-sided permutation test over seeds: runs are exchanged
between the cells (within matched cells when both sides have as many cells, the i-th with the
i-th; across all cells otherwise), after adding the margin to the lower side. Against a constant
it is a sign-flip test of each run's distance to the constant. The test is exact when there are at
most ``resamples`` rearrangements, otherwise Monte Carlo with ``resamples`` draws from a generator
seeded by (seed, claim id, part, test), so p-values are reproducible.

Verdict of one comparison, with ``d`` = higher - lower - margin and ``alpha`` (default 0.05):
**holds** when d > 0 and p < alpha; **fails** when d < 0 and the reverse p (the test of the
opposite direction) < alpha; **undecided** otherwise. A "close" comparison is the two directional
tests with margin -margin (both must hold; either failing fails). A claim **holds** when every
part holds, **fails** when any tested part fails, is **untested** when no part has runs, and is
**undecided** otherwise (including parts without runs). Its p-value is the largest of its parts'
(an intersection-union test: no correction for the number of parts is needed).

Runs are grouped by optimiser and variant (the grid's other parameters), so a study with reading
axes (docs/model.md §10.8) has its claims checked per reading; :func:`readings_markdown` and
:func:`readings_csv` then pivot the verdicts into one column per reading.

Entry point: :func:`claims_section` (runs -> ``claims.csv`` text and a Markdown section).
"""

from __future__ import annotations

import csv
import io
import itertools
import math
import tomllib
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Discriminator, Field, Tag, ValidationError, field_validator, model_validator

from mav.shared.config import Frozen, ScenarioKind
from mav.shared.errors import MavError, loc_part, read_user_file, validation_line
from mav.shared.scenarios import READINGS
from mav.studies.markdown import md_text

ALPHA = 0.05
RESAMPLES = 9999
SPEED_TOLERANCE = 5e-4
"""Target speed fractions match within this (so 0.333 selects the runs at 1/3)."""
VERDICTS = ("holds", "fails", "undecided", "untested")
CSV_COLUMNS = [
    "optimizer", "variant", "reading", "scenario", "claim", "statement", "kind", "relation", "margin",
    "lower", "lower_mean", "lower_runs", "higher", "higher_mean", "higher_runs", "seeds_per_cell",
    "difference", "p_value", "p_reverse", "parts", "parts_holding", "parts_failing", "verdict",
    "detail", "quote",
]
_EPS = 1e-12
DEFAULT_READING = "default"


# ---------------------------------------------------------------------------------------------
# The claims file


def _speed(v: Any) -> float:
    if isinstance(v, str):
        try:
            return float(Fraction(v.strip()))
        except (ValueError, ZeroDivisionError):
            raise ValueError(f"{v!r} is not a number or a fraction such as '1/3'") from None
    return v


class Selector(Frozen):
    """The runs of one side: these architectures, at these target speeds (all when omitted)."""

    arch: list[int] = Field(min_length=1)
    """Architecture numbers (1-24, docs/model.md §4.1); repeats allowed for pairs."""
    target_speed_fraction: list[float] | None = Field(None, min_length=1)
    """Evasive target speeds as fractions of the MAV speed (numbers or strings such as "1/3")."""

    @field_validator("arch")
    @classmethod
    def _archs(cls, v: list[int]) -> list[int]:
        bad = [a for a in v if not 1 <= a <= 24]
        if bad:
            raise ValueError(f"architecture {bad[0]} does not exist: choose 1-24")
        return v

    @field_validator("target_speed_fraction", mode="before")
    @classmethod
    def _fractions(cls, v: Any) -> Any:
        return [_speed(x) for x in v] if isinstance(v, list) else v

    @field_validator("target_speed_fraction")
    @classmethod
    def _non_negative(cls, v: list[float] | None) -> list[float] | None:
        if v is not None and any(x < 0 for x in v):
            raise ValueError("target speed fractions are >= 0")
        return v

    def cells(self) -> list[tuple[int, float | None]]:
        """(architecture, target speed or None) of each cell, architecture-major."""
        speeds = self.target_speed_fraction or [None]
        return [(a, s) for a in self.arch for s in speeds]

    def label(self) -> str:
        head = ", ".join(str(a) for a in self.arch)
        if self.target_speed_fraction is None:
            return head
        return f"{head} @ Ts/Ms " + ", ".join(_speed_label(s) for s in self.target_speed_fraction)


def _side_tag(v: Any) -> str | None:
    if isinstance(v, dict | Selector):
        return "selection"
    if isinstance(v, int | float) and not isinstance(v, bool):
        return "rate"
    return None


Side = Annotated[
    Annotated[Selector, Tag("selection")] | Annotated[float, Tag("rate")],
    Discriminator(_side_tag, custom_error_type="side",
                  custom_error_message="a selection such as { arch = [5, 6] } or a success rate in [0, 1]"),
]
"""One side of a claim: a selection of runs, or a constant success rate."""
_TAGS = {"selection", "rate"}


class Claim(Frozen):
    """One qualitative statement of the paper, as a comparison of two sides."""

    id: str = Field(pattern=r"^[A-Za-z0-9_.-]+$", max_length=80)
    """Unique name, e.g. ``static.roll_hurts``; a user claim with a packaged id replaces it."""
    scenario: ScenarioKind
    """The runs it is checked on."""
    statement: str = Field(min_length=1)
    """The comparison in words."""
    quote: str = ""
    """The paper's words it stands for (section III)."""
    kind: Literal["mean", "pairs"] = "mean"
    """One comparison of the side means, or one per matched pair of cells (all must hold)."""
    relation: Literal["below", "close"] = "below"
    """lower + margin < higher, or |lower - higher| < margin."""
    lower: Side
    """The side claimed lower (a selection of runs, or a success rate in [0, 1])."""
    higher: Side
    """The side claimed higher."""
    margin: float = Field(0.0, ge=-1, le=1)
    """In success rate (0-1): how far below (``below``), or the largest difference (``close``)."""

    @field_validator("lower", "higher")
    @classmethod
    def _rate(cls, v: Side) -> Side:
        if isinstance(v, float) and not 0 <= v <= 1:
            raise ValueError("a constant side is a success rate in [0, 1]")
        return v

    @model_validator(mode="after")
    def _check(self) -> Claim:
        lo, hi = self.lower, self.higher
        if not isinstance(lo, Selector) and not isinstance(hi, Selector):
            raise ValueError("at least one side must select runs")
        if self.relation == "close" and self.margin <= 0:
            raise ValueError("a 'close' claim needs a margin > 0")
        if self.kind == "pairs" and isinstance(lo, Selector) and isinstance(hi, Selector):
            if len(lo.cells()) != len(hi.cells()):
                raise ValueError(f"pairs need as many cells on each side ({len(lo.cells())} and {len(hi.cells())})")
        return self


class ClaimsFile(Frozen):
    """A claims file: ``[[claims]]`` tables."""

    claims: list[Claim]
    """The claims, in the order they are reported."""

    @model_validator(mode="after")
    def _unique(self) -> ClaimsFile:
        seen: set[str] = set()
        for c in self.claims:
            if c.id in seen:
                raise ValueError(f"claim id {c.id!r} is given twice")
            seen.add(c.id)
        return self


def _one_line(err: ValidationError, data: Any) -> str:
    """The first problem, its place named by the claim's id (``claim 'x': side``) where it has one."""
    def name_loc(loc: list) -> str:
        where = ".".join(loc_part(p) for p in loc)
        if len(loc) >= 2 and loc[0] == "claims" and isinstance(loc[1], int):
            try:
                where = f"claim {data['claims'][loc[1]].get('id', '?')!r}: " + ".".join(loc_part(p) for p in loc[2:])
            except (KeyError, IndexError, TypeError, AttributeError):
                pass
        return where.rstrip(": ")

    return validation_line(err, tags=_TAGS, name_loc=name_loc)


def parse_claims(text: str, source: str = "<string>") -> list[Claim]:
    """The claims of a TOML document; any problem is a one-line MavError naming ``source``."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MavError(f"{source}: cannot parse ({e})") from None
    try:
        return ClaimsFile.model_validate(data).claims
    except ValidationError as e:
        raise MavError(f"{source}: {_one_line(e, data)}") from None


def default_claims() -> list[Claim]:
    """The packaged claims: the paper's section III (``mav/studies/data/claims.toml``)."""
    text = resources.files("mav.studies").joinpath("data", "claims.toml").read_text(encoding="utf-8")
    return parse_claims(text, "claims.toml (packaged)")


def load_claims(user_file: Path | str | None = None, *, defaults: bool = True) -> list[Claim]:
    """The packaged claims, then the user's file's (a user claim with a packaged id replaces it)."""
    claims = default_claims() if defaults else []
    if user_file is None:
        return claims
    user = parse_claims(read_user_file(user_file), str(user_file))
    by_id = {c.id: c for c in user}
    merged = [by_id.pop(c.id, c) for c in claims]
    return merged + [c for c in user if c.id in by_id]


# ---------------------------------------------------------------------------------------------
# Runs


@dataclass(frozen=True)
class RunRecord:
    """What a claim needs of one finished run."""

    scenario: str
    architecture: int
    seed: int
    success: float
    """The champion's final validation success rate (0-1)."""
    target_speed_fraction: float | None = None
    optimizer: str = "ga"
    variant: str = ""
    """Other grid parameters as one label (e.g. a kinematic reading); claims are checked per
    (optimizer, variant)."""
    reading: str = DEFAULT_READING
    """The run's readings that are not the defaults (docs/model.md §10.8), and its generation
    budget when the study varies it, as one label: ``"roll_coupling=shared_limit"``."""


_NOT_VARIANT = {"grid", "scenario", "architecture", "seed", "target_speed_fraction", "optimizer"}


def reading_label(params: dict[str, Any], scenario: Any) -> str:
    """The reading of a run (``RunRecord.reading``): its non-default reading fields, from its
    scenario (so a reading fixed for the whole study counts too), and ``generations`` when a grid
    axis; ``"default"`` when none."""
    tokens = {k: getattr(scenario, k, choices[0]) for k, choices in READINGS.items()}
    tokens = {k: v for k, v in tokens.items() if v != READINGS[k][0]}
    if "generations" in params:
        tokens["generations"] = params["generations"]
    return " ".join(f"{k}={v}" for k, v in tokens.items()) or DEFAULT_READING


def record_of(run: Any) -> RunRecord:
    """A RunRecord from a RunRecord or from `mav report`'s RunData (params, exp, success, arch)."""
    if isinstance(run, RunRecord):
        return run
    params: dict[str, Any] = dict(getattr(run, "params", {}) or {})
    exp = run.exp
    kind = exp.scenario.kind
    opt = params.get("optimizer") or getattr(exp, "optimizer", None) or "ga"
    opt = getattr(opt, "name", None) or getattr(opt, "kind", None) or opt
    reading = reading_label(params, exp.scenario)
    variant = {k: params[k] for k in sorted(params) if k not in _NOT_VARIANT}
    if reading != DEFAULT_READING:  # a reading not on an axis still makes its own group
        variant |= {k: v for k, v in (t.split("=", 1) for t in reading.split(" ")) if k not in variant}
    return RunRecord(
        scenario=kind, architecture=int(run.arch), seed=int(params.get("seed", exp.seed)),
        success=float(run.success),
        target_speed_fraction=float(exp.scenario.target_speed_fraction) if kind == "evasive" else None,
        optimizer=str(opt), variant=" ".join(f"{k}={v}" for k, v in sorted(variant.items())),
        reading=reading)


def _cell_values(runs: Sequence[RunRecord], cell: tuple[int, float | None]) -> np.ndarray:
    arch, speed = cell
    return np.array([r.success for r in runs if r.architecture == arch and math.isfinite(r.success) and (
        speed is None or (r.target_speed_fraction is not None
                          and abs(r.target_speed_fraction - speed) <= SPEED_TOLERANCE))], dtype=float)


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


# ---------------------------------------------------------------------------------------------
# Output


def _speed_label(s: float) -> str:
    f = Fraction(s).limit_denominator(10)
    return str(f) if abs(float(f) - s) <= SPEED_TOLERANCE else f"{s:g}"


def _pct(x: float) -> str:
    return "-" if math.isnan(x) else f"{100 * x:.1f}%"


def _p(x: float) -> str:
    return "-" if math.isnan(x) else (f"{x:.4f}" if x >= 1e-4 else f"{x:.1e}")


def _side_text(side: Side) -> str:
    return _side_label(_side_cells(side))


def _side_md(side: Side, mean: float) -> str:
    return _side_text(side) if isinstance(side, float) else f"{_side_text(side)}: {_pct(mean)}"


def _detail(r: ClaimResult) -> str:
    if len(r.parts) == 1 and r.claim.kind == "mean":
        return ""
    return "; ".join(f"{p.label}: {_pct(p.lower_mean)} vs {_pct(p.higher_mean)}, p {_p(p.p_value)}, {p.verdict}"
                     for p in r.parts)


def _seeds_text(r: ClaimResult) -> str:
    seeds = [s for p in r.parts for s in p.seeds]
    return f"{min(seeds)}" if min(seeds) == max(seeds) else f"{min(seeds)}-{max(seeds)}"


def claims_csv(results: Sequence[ClaimResult]) -> str:
    """``claims.csv``: one row per claim and (optimizer, variant); success as fractions (0-1)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, CSV_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in results:
        c = r.claim
        w.writerow({
            "optimizer": r.optimizer, "variant": r.variant, "reading": r.reading, "scenario": c.scenario,
            "claim": c.id,
            "statement": c.statement, "kind": c.kind, "relation": c.relation, "margin": repr(c.margin),
            "lower": _side_text(c.lower), "lower_mean": repr(r.lower_mean), "lower_runs": r.lower_runs,
            "higher": _side_text(c.higher), "higher_mean": repr(r.higher_mean),
            "higher_runs": r.higher_runs, "seeds_per_cell": _seeds_text(r),
            "difference": repr(r.higher_mean - r.lower_mean), "p_value": repr(r.p_value),
            "p_reverse": repr(r.p_reverse), "parts": len(r.parts),
            "parts_holding": sum(p.verdict == "holds" for p in r.parts),
            "parts_failing": sum(p.verdict == "fails" for p in r.parts),
            "verdict": r.verdict, "detail": _detail(r), "quote": c.quote,
        })
    return buf.getvalue()


def _open_parts(results: Sequence[ClaimResult]) -> list[str]:
    """A line per pair claim with parts that do not hold: those parts and their figures."""
    lines = []
    for r in results:
        if len(r.parts) < 2 or r.verdict == "holds":
            continue
        bad = [f"{p.label}: {_pct(p.lower_mean)} vs {_pct(p.higher_mean)} ({p.verdict})"
               for p in r.parts if p.verdict != "holds"]
        lines.append(f"- {md_text(r.claim.id)}, the parts that do not hold: " + "; ".join(bad) + ".")
    return [*lines, ""] if lines else []


def _summary(results: Sequence[ClaimResult]) -> str:
    counts = {v: sum(r.verdict == v for r in results) for v in VERDICTS}
    return ", ".join(f"{n} {v}" for v, n in counts.items() if n)


def claims_markdown(results: Sequence[ClaimResult], *, alpha: float = ALPHA, heading: str = "##") -> str:
    """The report's "Claims" section (Markdown)."""
    lines = [f"{heading} Claims", "",
             "The paper's qualitative findings (section III) as comparisons of the champions' mean "
             "validation success over seeds (a side's mean is the mean of its architectures' means). "
             f"p: one-sided permutation test over seeds (sign-flip test against a constant), largest "
             f"over the parts of a claim. **holds**: every part in the claimed direction with p < {alpha:g}; "
             f"**fails**: a part in the opposite direction with p < {alpha:g} for that direction; "
             "**undecided** otherwise; **untested**: the study has no runs for it. "
             "Parts are written lower vs higher. `claims.csv` has every figure, the parts of pair "
             "claims and the paper's words.", ""]
    groups: dict[tuple[str, str], list[ClaimResult]] = {}
    for r in results:
        groups.setdefault((r.optimizer, r.variant), []).append(r)
    for (opt, variant), rs in groups.items():
        if len(groups) > 1:
            lines += [f"{heading}# Optimizer {md_text(opt)}" + (f", {md_text(variant)}" if variant else ""), ""]
        lines.append(f"{_summary(rs)}.")
        lines.append("")
        tested = [r for r in rs if r.verdict != "untested"]
        if tested:
            lines += ["| claim | statement | lower side | higher side | seeds per cell | parts holding | p | verdict |",
                      "|---|---|---|---|---:|---:|---:|---|"]
            for r in tested:
                c = r.claim
                lines.append(
                    f"| {md_text(c.id)} | {md_text(c.statement)} | {_side_md(c.lower, r.lower_mean)} | "
                    f"{_side_md(c.higher, r.higher_mean)} | {_seeds_text(r)} | "
                    f"{sum(p.verdict == 'holds' for p in r.parts)}/{len(r.parts)} | {_p(r.p_value)} | "
                    f"**{r.verdict}** |")
            lines.append("")
            lines += _open_parts(tested)
        untested = [r.claim.id for r in rs if r.verdict == "untested"]
        if untested:
            lines += ["Untested (no runs of the architectures or speeds they compare): "
                      + ", ".join(map(md_text, untested)) + ".", ""]
    if not results:
        lines += ["No claim concerns the scenarios of this study.", ""]
    return "\n".join(lines)


def reading_study(results: Sequence[ClaimResult]) -> bool:
    """Whether the results compare readings: some group has a reading other than the default."""
    return any(r.reading != DEFAULT_READING for r in results)


def _reading_columns(results: Sequence[ClaimResult]) -> dict[str, list[tuple[str, str]]]:
    """optimizer -> its groups as (variant, column label), the default reading first: the label
    is the reading, with the variant when two groups of the optimizer share a reading."""
    out: dict[str, list[tuple[str, str]]] = {}
    for r in results:
        cols = out.setdefault(r.optimizer, [])
        if r.variant not in [v for v, _ in cols]:
            cols.append((r.variant, r.reading))
    for opt, cols in out.items():
        readings = [lab for _, lab in cols]
        out[opt] = [(v, lab if readings.count(lab) == 1 else f"{lab} ({v})")
                    for v, lab in sorted(cols, key=lambda c: (c[1] != DEFAULT_READING, c[1], c[0]))]
    return out


def _pivot(results: Sequence[ClaimResult]):
    """(optimizer, columns, claims in order, (claim id, variant) -> result) of the results."""
    by = {(r.claim.id, r.optimizer, r.variant): r for r in results}
    for opt, cols in _reading_columns(results).items():
        claims = list(dict.fromkeys(r.claim.id for r in results if r.optimizer == opt))
        yield opt, cols, claims, {(c, v): by[(c, opt, v)] for c in claims for v, _ in cols if (c, opt, v) in by}


def readings_csv(results: Sequence[ClaimResult]) -> str:
    """``readings.csv``: one row per optimizer and claim, one verdict column per reading (empty
    where that optimizer has no runs of the reading)."""
    pivots = list(_pivot(results))
    labels = list(dict.fromkeys(lab for _, cols, _, _ in pivots for _, lab in cols))
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["optimizer", "claim", "statement", *labels])
    for opt, cols, claims, cell in pivots:
        by_label = {lab: v for v, lab in cols}
        for c in claims:
            first = next(cell[(c, v)] for v, _ in cols if (c, v) in cell)
            w.writerow([opt, c, first.claim.statement,
                        *(cell[(c, by_label[lab])].verdict if (c, by_label.get(lab)) in cell else ""
                          for lab in labels)])
    return buf.getvalue()


def readings_markdown(results: Sequence[ClaimResult], *, heading: str = "##") -> str:
    """The report's "Readings" section: which reading (docs/model.md §10.8) upholds which claims."""
    lines = [f"{heading} Readings", "",
             "The claims per reading of the paper's open choices (docs/model.md §10.8): one column per "
             "reading, named by the fields it changes from the default; each cell is the claim's verdict "
             "on that reading's runs, with the two sides' mean success (lower / higher). The last row counts "
             "the claims each reading upholds and fails, of those it tests. `readings.csv` has the verdicts, "
             "`claims.csv` every figure.", ""]
    for opt, cols, claims, cell in _pivot(results):
        if len(_reading_columns(results)) > 1:
            lines += [f"{heading}# Optimizer {md_text(opt)}", ""]
        never = [c for c in claims if all(cell[(c, v)].verdict == "untested" for v, _ in cols if (c, v) in cell)]
        lines += ["| claim | " + " | ".join(md_text(lab) for _, lab in cols) + " |",
                  "|---|" + "---|" * len(cols)]
        for c in claims:
            if c in never:
                continue
            row = []
            for v, _ in cols:
                r = cell.get((c, v))
                if r is None or r.verdict == "untested":
                    row.append("untested" if r is not None else "")
                    continue
                verdict = f"**{r.verdict}**" if r.verdict == "holds" else r.verdict
                row.append(f"{verdict} {_figure(r.claim.lower, r.lower_mean)} / {_figure(r.claim.higher, r.higher_mean)}")
            lines.append(f"| {md_text(c)} | " + " | ".join(row) + " |")
        counts = []
        for v, _ in cols:
            rs = [cell[(c, v)] for c in claims if (c, v) in cell and cell[(c, v)].verdict != "untested"]
            counts.append(f"{sum(r.verdict == 'holds' for r in rs)} hold, {sum(r.verdict == 'fails' for r in rs)} "
                          f"fail of {len(rs)}")
        lines += ["| **claims held** | " + " | ".join(counts) + " |", ""]
        if never:
            lines += ["Untested in every reading (no runs of the architectures they compare): "
                      + ", ".join(map(md_text, never)) + ".", ""]
    return "\n".join(lines)


def _figure(side: Side, mean: float) -> str:
    """A side's figure in a readings cell: its mean success, or the constant it is compared with."""
    return f"{100 * float(side):g}%" if isinstance(side, float) else _pct(mean)


def claims_sections(runs: Iterable[Any], *, claims_file: Path | str | None = None,
                    alpha: float = ALPHA, seed: int = 0) -> tuple[list[ClaimResult], str, str]:
    """(results, ``claims.csv`` text, Markdown "Claims" section) for a study's runs: RunRecords
    or `mav report`'s RunData; ``claims_file`` adds to (or replaces by id) the packaged claims."""
    results = evaluate_claims(load_claims(claims_file), runs, alpha=alpha, seed=seed)
    return results, claims_csv(results), claims_markdown(results, alpha=alpha)


def claims_section(runs: Iterable[Any], *, claims_file: Path | str | None = None,
                   alpha: float = ALPHA, seed: int = 0) -> tuple[str, str]:
    """(``claims.csv`` text, Markdown "Claims" section) for a study's runs: RunRecords or
    `mav report`'s RunData; ``claims_file`` adds to (or replaces by id) the packaged claims."""
    return claims_sections(runs, claims_file=claims_file, alpha=alpha, seed=seed)[1:]
