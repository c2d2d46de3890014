"""A study file and its plan: every run of its grids, named and resolved (docs/model.md §9).

A study file (TOML) names a base experiment and one or more grids; every combination of a grid's
architectures, seeds and listed parameter values is one run with its own run directory
``OUT/<run name>/`` (``mav.studies.sweep`` runs them).

Study file format::

    name = "evasive-quick"            # letters, digits, . _ -
    description = "..."               # optional
    [experiment]                      # base fields of every run (any Experiment field)
    generations = 100
    validation_epochs = 100
    scenario = { kind = "evasive" }
    [[grid]]                          # one or more grids
    architectures = [5, 11]           # Table I numbers (docs/model.md §4.1)
    seeds = 3                         # 3 means seeds 0, 1, 2; or a list [0, 4, 7]
    scenario = { target_speed_fraction = [0.2, 0.25, 0.5] }   # a list is an axis of the grid
    # ga = { ... }, generations = ..., epochs = ..., name = "prefix": also allowed; lists are axes
    [transfer]                        # optional: `mav report` flies each champion in 6-DoF too
    epochs = 200                      # fresh epochs from seed (docs/model.md §13.7)
    seed = 1
"""

from __future__ import annotations

import itertools
import json
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import Field, ValidationError

from mav.evolver.experiment_options import build_experiment, resolve_cities, resolve_city
from mav.shared.config import (
    CMAES,
    GA,
    MAX_VALIDATION_EPOCHS,
    SCENARIO_FIELDS,
    Experiment,
    Frozen,
    OpenAIES,
)
from mav.shared.errors import MavError, validation_line
from mav.shared.files import (
    read_user_file,
)
from mav.shared.scenarios.city import City

# Bounds that stop a typo before anything is allocated: planning costs ~0.04 ms a run, and a study
# of more runs than this is beyond any cluster mav targets (the paper's biggest grid has 1,080).
MAX_RUNS = 20_000
MAX_SEED = 2**32 - 1

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_STUDY_KEYS = {"name", "description", "experiment", "grid", "transfer"}
_OPTIMIZER_KEYS = {k for c in (GA, CMAES, OpenAIES) for k in c.model_fields}
_GRID_OWN_KEYS = {"name", "architectures", "seeds", "scenario", "ga", "optimizer", "city"}
# Experiment fields a grid may set directly (scalars or lists = axes); the rest are grid keys.
_GRID_TOP_KEYS = set(Experiment.model_fields) - {"scenario", "architecture", "ga", "optimizer", "seed"}
_SECTIONS = ("scenario", "ga", "optimizer", "city")
"""Grid tables whose list-valued fields are axes (``city``: fields of scenario.world.city, docs/model.md §11)."""
# Short names of axes in run names; other fields use their own name.
_AXIS_SHORT = {"name": "", "target_speed_fraction": "ts", "generations": "gens", "epochs": "ep",
               "population": "pop", "mutation_probability": "pm", "mutation_range": "mr", "density": "dens",
               # the readings (docs/model.md §10.8): static-yaw_world-arch05-seed000
               "roll_coupling": "coupling_", "rotation_order": "order_", "yaw_axis": "yaw_",
               "discrete_roll": "droll_", "angle_scale": "angles_", "distance_scale": "dist_"}


MAX_TRANSFER_JOBS = 256
"""As ``mav transfer --jobs``."""


class TransferSettings(Frozen):
    """A study's ``[transfer]`` table: how ``mav report`` flies each run's champion in the 6-DoF
    flight model beside the kinematic one, as ``mav transfer RUN --epochs N --seed S`` (docs/model.md §13.7)."""

    epochs: int = Field(200, ge=1, le=MAX_VALIDATION_EPOCHS, strict=True)
    """Fresh epochs flown in both models (``mav transfer --epochs``)."""
    seed: int = Field(1, ge=0, le=MAX_SEED, strict=True)
    """Seed of those epochs (``mav transfer --seed``)."""
    jobs: int | None = Field(None, ge=1, le=MAX_TRANSFER_JOBS, strict=True)
    """6-DoF worker processes (default: the cores); the results do not depend on it."""


def parse_transfer(table: Any, where: str) -> TransferSettings | None:
    """A ``[transfer]`` table (None: the study has none); a problem is one MavError line naming ``where``."""
    if table is None:
        return None
    fields = ", ".join(TransferSettings.model_fields)
    if not isinstance(table, dict):
        raise MavError(f"{where}: [transfer] must be a table ({fields})")
    unknown = sorted(set(table) - set(TransferSettings.model_fields))
    if unknown:
        raise MavError(f"{where}: [transfer] unknown field {unknown[0]!r} (it has {fields})")
    try:
        return TransferSettings(**table)
    except ValidationError as e:
        raise MavError(f"{where}: [transfer] {validation_line(e)}") from None


@dataclass(frozen=True)
class RunPlan:
    """One run of a study: its name, directory, resolved experiment (or the error that stops it)."""

    name: str
    run_dir: Path
    params: dict[str, Any]
    experiment: Experiment | None
    error: str | None = None


@dataclass(frozen=True)
class Study:
    """A parsed study file: its name, base experiment and grids (plain dicts, already checked)."""

    name: str
    description: str
    base: dict[str, Any]
    grids: list[dict[str, Any]]
    source_text: str = ""
    folder: Path | None = None
    """The study file's folder: its layout files are named relative to it (None: the working directory)."""
    transfer: TransferSettings | None = None
    """The ``[transfer]`` table: ``mav report`` flies the champions in 6-DoF too (None: it does not)."""

    def plan(self, out_dir: Path | str) -> list[RunPlan]:
        """Every run of the study, in grid order (axes, then architecture, then seed)."""
        out = Path(out_dir).absolute()
        runs: list[RunPlan] = []
        seen: dict[str, int] = {}
        for gi, grid in enumerate(self.grids):
            for run in _expand_grid(self.base, grid, gi, out, self.folder):
                if run.name in seen and seen[run.name] == gi:
                    raise MavError(f"study {self.name}: two runs of grid {gi + 1} would be named {run.name!r} "
                                   f"(two values of an axis that differ only in punctuation)")
                if run.name in seen:
                    raise MavError(f"study {self.name}: two runs would be named {run.name!r} "
                                   f"(grids {seen[run.name] + 1} and {gi + 1}); give the grids a name")
                seen[run.name] = gi
                runs.append(run)
        return runs


def parse_study(text: str, source: str = "<study>", folder: Path | None = None) -> Study:
    """Parse and check a study document; a problem is a MavError of one line naming ``source``.

    Layout files are named relative to ``folder``, the study file's (None: the working directory).
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise MavError(f"{source}: cannot parse TOML ({e})") from None
    unknown = sorted(set(data) - _STUDY_KEYS)
    if unknown:
        raise MavError(f"{source}: unknown field {unknown[0]!r} (a study has {', '.join(sorted(_STUDY_KEYS))})")
    name = data.get("name")
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise MavError(f"{source}: 'name' must be a string of letters, digits, '.', '_' or '-'")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise MavError(f"{source}: 'description' must be a string")
    base = data.get("experiment", {})
    if not isinstance(base, dict):
        raise MavError(f"{source}: [experiment] must be a table of experiment fields")
    try:
        base = resolve_cities(base, folder)
        build_experiment(base)
    except MavError as e:
        raise MavError(f"{source}: [experiment] {e}") from None
    grids = data.get("grid")
    if isinstance(grids, dict):
        grids = [grids]
    if not isinstance(grids, list) or not grids or not all(isinstance(g, dict) for g in grids):
        raise MavError(f"{source}: a study needs at least one [[grid]] table")
    total = 0
    for i, g in enumerate(grids):
        _check_grid(g, f"{source}: grid {i + 1}")
        _check_ga(base, g, f"{source}: grid {i + 1}")
        total += grid_size(g)
        if total > MAX_RUNS:
            raise MavError(f"{source}: the study has more than {MAX_RUNS:,} runs (grid {i + 1} brings it to "
                           f"{total:,}): split it into several studies")
    return Study(name, description, base, grids, text, folder, parse_transfer(data.get("transfer"), source))


def load_study(path: Path | str) -> Study:
    """Read a study file (TOML)."""
    return parse_study(read_user_file(path), str(path), Path(path).parent)


def study_transfer(path: Path | str) -> TransferSettings | None:
    """The ``[transfer]`` table of a study file (a study directory's copy ``study.toml``): None when
    the file or the table is absent. Only that table is read: the copy's layout files are not."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        data = tomllib.loads(read_user_file(path))
    except tomllib.TOMLDecodeError as e:
        raise MavError(f"{path}: cannot parse TOML ({e})") from None
    return parse_transfer(data.get("transfer"), str(path))


def _check_ga(base: dict[str, Any], g: dict[str, Any], where: str) -> None:
    """A grid's ``ga`` table sets the GA's settings: an error when the run's optimiser is another,
    as a ``ga`` block beside ``optimizer`` is in a config file (it used to replace the optimiser)."""
    if not g.get("ga"):
        return
    opt = g.get("optimizer", {}).get("name") if isinstance(g.get("optimizer"), dict) else None
    if opt is None:
        opt = base.get("optimizer")
        opt = opt.get("name", "cma-es") if isinstance(opt, dict) else opt
    names = opt if isinstance(opt, list) else [opt]
    other = [n for n in names if n is not None and n != "ga"]
    if other:
        raise MavError(f"{where}: ga = {{...}} sets the GA's settings, but the optimiser is {other[0]}: give "
                       f"them in optimizer = {{name = \"ga\", ...}}, or the other optimiser's in optimizer")


def _check_grid(g: dict[str, Any], where: str) -> None:
    """A grid table's keys, architectures, seeds, section tables, axes and name; each problem one line."""
    for key in g:
        if key not in _GRID_OWN_KEYS and key not in _GRID_TOP_KEYS:
            raise MavError(f"{where}: unknown field {key!r} (a grid has architectures, seeds, scenario, city, "
                           f"ga, name and the experiment fields {', '.join(sorted(_GRID_TOP_KEYS))})")
    _check_runs(g, where)
    for key, fields in (("scenario", SCENARIO_FIELDS), ("ga", GA.model_fields),
                        ("optimizer", _OPTIMIZER_KEYS), ("city", City.model_fields)):
        sub = g.get(key, {})
        if not isinstance(sub, dict):
            raise MavError(f"{where}: '{key}' must be a table")
        for k, v in sub.items():
            if k not in fields:
                raise MavError(f"{where}: unknown {key} field {k!r}")
            _check_axis(v, f"{key}.{k}", where)
    for k in _GRID_TOP_KEYS & set(g):
        _check_axis(g[k], k, where)
    name = g.get("name")
    if name is not None and (not isinstance(name, str) or not NAME_RE.match(name)):
        raise MavError(f"{where}: 'name' must be a string of letters, digits, '.', '_' or '-'")


def _check_runs(g: dict[str, Any], where: str) -> None:
    """A grid's ``architectures`` (distinct numbers) and ``seeds`` (a count or distinct seeds)."""
    archs = g.get("architectures")
    if not isinstance(archs, list) or not archs or not all(is_int(a) for a in archs):
        raise MavError(f"{where}: 'architectures' must be a non-empty list of architecture numbers")
    if len(set(archs)) != len(archs):
        raise MavError(f"{where}: 'architectures' lists {_first_repeat(archs)} twice")
    seeds = g.get("seeds", 1)
    ok = (is_int(seeds) and 1 <= seeds <= MAX_RUNS) or (
        isinstance(seeds, list) and seeds and all(is_int(s) and 0 <= s <= MAX_SEED for s in seeds)
        and len(set(seeds)) == len(seeds))
    if not ok:
        raise MavError(f"{where}: 'seeds' must be a count (1 to {MAX_RUNS:,}) or a list of distinct "
                       f"seeds from 0 to {MAX_SEED}")


def _check_axis(v: Any, name: str, where: str) -> None:
    """A list value is an axis of the grid: not empty, no value twice."""
    if isinstance(v, list) and not v:
        raise MavError(f"{where}: {name} is an empty list")
    if isinstance(v, list) and _first_repeat(v) is not None:
        raise MavError(f"{where}: {name} lists {_first_repeat(v)!r} twice")


def is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _first_repeat(values: list[Any]) -> Any:
    """The first value listed twice (compared as JSON would: 1 and 1.0 are the same), or None."""
    seen: set[str] = set()
    for v in values:
        key = json.dumps(v, sort_keys=True, default=str)
        key = json.dumps(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else key
        if key in seen:
            return v
        seen.add(key)
    return None


def grid_size(g: dict[str, Any]) -> int:
    """How many runs a (checked) grid has, computed without expanding it."""
    seeds = g.get("seeds", 1)
    n = len(g["architectures"]) * (seeds if isinstance(seeds, int) else len(seeds))
    for section in _SECTIONS:
        for v in g.get(section, {}).values():
            n *= len(v) if isinstance(v, list) else 1
    for k in _GRID_TOP_KEYS & set(g):
        n *= len(g[k]) if isinstance(g[k], list) else 1
    return n


def axis_token(key: str, value: Any, digits: int = 4) -> str:
    """How a grid parameter appears in run and group names: target_speed_fraction 0.5 -> ts0.5."""
    s = f"{value:.{digits}g}" if isinstance(value, float) else str(value)
    return _AXIS_SHORT.get(key, key) + re.sub(r"[^A-Za-z0-9.]+", "_", s)


def _axis_tokens(key: str, values: list[Any]) -> list[str]:
    """Tokens of one axis: 4 significant digits, more if 4 would merge distinct values (0.33333, 0.333333)."""
    for digits in range(4, 18):
        tokens = [axis_token(key, v, digits) for v in values]
        if len(set(tokens)) == len(tokens):
            return tokens
    return [axis_token(key, v, 17) for v in values]


def _expand_grid(base: dict[str, Any], g: dict[str, Any], gi: int, out: Path,
                 folder: Path | None = None) -> list[RunPlan]:
    """The runs of one grid: the cartesian product of its list-valued fields, archs and seeds.

    A ``kind`` axis names each run by the kind it flies (``evasive-arch05-seed000``, its group and
    ``params["scenario"]`` the kind), unless the grid has a ``name``, which keeps the kind's token.
    """
    seeds = list(range(g.get("seeds", 1))) if isinstance(g.get("seeds", 1), int) else list(g["seeds"])
    axes: list[tuple[str, str, list[Any]]] = []  # (section, field, values)
    fixed: dict[str, dict[str, Any]] = {"scenario": {}, "ga": {}, "optimizer": {}, "city": {}, "top": {}}
    for section in _SECTIONS:
        for k, v in g.get(section, {}).items():
            (axes.append((section, k, v)) if isinstance(v, list) else fixed[section].__setitem__(k, v))
    for k in sorted(_GRID_TOP_KEYS & set(g)):
        v = g[k]
        (axes.append(("top", k, v)) if isinstance(v, list) else fixed["top"].__setitem__(k, v))
    base_kind = {**base.get("scenario", {}), **fixed["scenario"]}.get("kind", "static")
    token_of = [dict(zip(map(repr, vals), _axis_tokens(k, vals), strict=True)) for _, k, vals in axes]
    runs = []
    for combo in itertools.product(*(vals for _, _, vals in axes)):
        over = {section: dict(v) for section, v in fixed.items()}
        kind = dict(zip([(s, k) for s, k, _ in axes], combo, strict=True)).get(("scenario", "kind"), base_kind)
        prefix = g.get("name") or (kind if isinstance(kind, str) else f"grid{gi + 1}")
        params: dict[str, Any] = {"grid": gi + 1, "group": prefix, "scenario": kind}
        tokens = []
        for (section, k, _), v, tok in zip(axes, combo, token_of, strict=True):
            over[section][k] = v
            params["optimizer" if (section, k) == ("optimizer", "name") else k] = v
            if (section, k) != ("scenario", "kind") or g.get("name"):  # the prefix says the kind
                tokens.append(tok[repr(v)])
        for arch in g["architectures"]:
            for seed in seeds:
                name = "-".join([prefix, *tokens, f"arch{arch:02d}", f"seed{seed:03d}"])
                p = {**params, "architecture": arch, "seed": seed}
                try:  # layout files named relative to the study file
                    scenario = resolve_cities({"scenario": over["scenario"]}, folder)["scenario"]
                    exp = build_experiment(base, arch=arch, scenario=scenario, ga=over["ga"],
                                           optimizer=over["optimizer"], city=resolve_city(over["city"], folder, "city"),
                                           seed=seed, **over["top"])
                    runs.append(RunPlan(name, out / name, p, exp))
                except MavError as e:
                    runs.append(RunPlan(name, out / name, p, None, f"invalid configuration: {e}"))
    return runs


