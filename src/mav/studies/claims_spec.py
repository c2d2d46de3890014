"""The claims file and the runs a claim reads (mav.studies.claims): the claim model, its TOML
parsing, and a run as a claim needs it (``RunRecord``)."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Discriminator, Field, Tag, ValidationError, field_validator, model_validator

from mav.shared.config import Frozen, ScenarioKind
from mav.shared.errors import MavError, loc_part, validation_line
from mav.shared.files import read_user_file
from mav.shared.scenarios import READINGS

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


def _speed_label(s: float) -> str:
    f = Fraction(s).limit_denominator(10)
    return str(f) if abs(float(f) - s) <= SPEED_TOLERANCE else f"{s:g}"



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
