"""Studies: grids of runs on Dask (the paper's simulations A, B and C, section III).

A study file (TOML) names a base experiment and one or more grids; every combination of a grid's
architectures, seeds and listed parameter values is one run with its own run directory
``OUT/<run name>/`` (``mav.evolver.run``). ``run_study`` takes a Dask client, whatever cluster is
behind it (a LocalCluster, an existing scheduler, SGE or SLURM jobs), and is resumable:

- finished runs (checkpoint at the last generation, champion written) are skipped;
- interrupted runs resume from their checkpoints (``evolve(..., resume=True)``);
- a run that fails (a bad value in the grid, an error while running) is recorded with its error in
  the manifest and does not stop the others; the next sweep tries it again.

Tasks run ``run_task`` in-process on a worker with numba at 1 thread and return plain dicts; the
study manifest ``OUT/study.json`` is JSON, written atomically after every change. Nothing is pickled
to disk.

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
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shlex
import socket
import time
import tomllib
import traceback
import uuid
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mav.evolver.experiment_options import build_experiment, resolve_cities, resolve_city
from mav.evolver.run import evolve
from mav.shared.config import CMAES, GA, SCENARIO_FIELDS, Experiment, OpenAIES
from mav.shared.errors import MavError
from mav.shared.files import (
    MAX_RUN_FILE_BYTES,
    atomic_write_text,
    make_dirs,
    read_user_file,
    write_error,
)
from mav.shared.individual import load_individual
from mav.shared.rundir import CHAMPION, LOCK
from mav.shared.rundir import state as rundir_state
from mav.shared.rundir.history import rows_written
from mav.shared.rundir.lock import RunLock
from mav.shared.scenarios.city import City
from mav.shared.waits import long_wait

MANIFEST = "study.json"
STUDY_COPY = "study.toml"
MANIFEST_FORMAT = "mav-study-manifest"
TLS_DIR = ".dask-tls"  # the batch cluster's temporary TLS certificates, shared with the jobs
# Bounds that stop a typo before anything is allocated: planning costs ~0.04 ms a run, and a study
# of more runs than this is beyond any cluster mav targets (the paper's biggest grid has 1,080).
MAX_RUNS = 20_000
MAX_SEED = 2**32 - 1

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
_STUDY_KEYS = {"name", "description", "experiment", "grid"}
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


# ----------------------------------------------------------------------------- the study file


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
    if not isinstance(name, str) or not _NAME_RE.match(name):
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
    return Study(name, description, base, grids, text, folder)


def load_study(path: Path | str) -> Study:
    """Read a study file (TOML)."""
    return parse_study(read_user_file(path), str(path), Path(path).parent)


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
    for key in g:
        if key not in _GRID_OWN_KEYS and key not in _GRID_TOP_KEYS:
            raise MavError(f"{where}: unknown field {key!r} (a grid has architectures, seeds, scenario, city, "
                           f"ga, name and the experiment fields {', '.join(sorted(_GRID_TOP_KEYS))})")
    archs = g.get("architectures")
    if not isinstance(archs, list) or not archs or not all(isinstance(a, int) and not isinstance(a, bool) for a in archs):
        raise MavError(f"{where}: 'architectures' must be a non-empty list of architecture numbers")
    if len(set(archs)) != len(archs):
        raise MavError(f"{where}: 'architectures' lists {_first_repeat(archs)} twice")
    seeds = g.get("seeds", 1)
    ok = (_is_int(seeds) and 1 <= seeds <= MAX_RUNS) or (
        isinstance(seeds, list) and seeds and all(_is_int(s) and 0 <= s <= MAX_SEED for s in seeds)
        and len(set(seeds)) == len(seeds))
    if not ok:
        raise MavError(f"{where}: 'seeds' must be a count (1 to {MAX_RUNS:,}) or a list of distinct "
                       f"seeds from 0 to {MAX_SEED}")
    for key, fields in (("scenario", SCENARIO_FIELDS), ("ga", GA.model_fields),
                        ("optimizer", _OPTIMIZER_KEYS), ("city", City.model_fields)):
        sub = g.get(key, {})
        if not isinstance(sub, dict):
            raise MavError(f"{where}: '{key}' must be a table")
        for k, v in sub.items():
            if k not in fields:
                raise MavError(f"{where}: unknown {key} field {k!r}")
            if isinstance(v, list) and not v:
                raise MavError(f"{where}: {key}.{k} is an empty list")
            if isinstance(v, list) and _first_repeat(v) is not None:
                raise MavError(f"{where}: {key}.{k} lists {_first_repeat(v)!r} twice")
    for k in _GRID_TOP_KEYS & set(g):
        if isinstance(g[k], list) and not g[k]:
            raise MavError(f"{where}: {k} is an empty list")
        if isinstance(g[k], list) and _first_repeat(g[k]) is not None:
            raise MavError(f"{where}: {k} lists {_first_repeat(g[k])!r} twice")
    name = g.get("name")
    if name is not None and (not isinstance(name, str) or not _NAME_RE.match(name)):
        raise MavError(f"{where}: 'name' must be a string of letters, digits, '.', '_' or '-'")


def _is_int(v: Any) -> bool:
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


# ----------------------------------------------------------------------------- run directories


def run_state(run_dir: Path, exp: Experiment) -> tuple[str, int, str | None]:
    """What is on disk for a planned run: (state, generations done, problem), read by
    ``mav.shared.rundir.state.run_state`` (its docstring says the states); the checkpoint is not
    checked in full here: the run's ``evolve`` does that."""
    state = rundir_state.run_state(run_dir, exp)
    return state.kind, state.done, state.problem


class _StopPoll:
    """``should_stop`` for evolve on a worker: polls the study's Dask Event at most once a second.

    If the scheduler cannot be reached (the sweep was killed), the run stops and checkpoints.
    """

    def __init__(self, event_name: str | None, lock: RunLock) -> None:
        self.event_name, self.lock = event_name, lock
        self.last = time.monotonic()
        self.event = None

    def __call__(self) -> bool:
        now = time.monotonic()
        self.lock.beat()  # at most every BEAT_S
        if now - self.last < 1.0:
            return False
        return self.poll_now()

    def poll_now(self) -> bool:
        """Ask the scheduler now."""
        self.last = time.monotonic()
        if self.event_name is None:
            return False
        try:
            if self.event is None:
                from distributed import Event

                self.event = Event(self.event_name)
            return bool(self.event.is_set())
        except Exception:
            return True


def _champion_summary(run_dir: Path) -> dict[str, Any]:
    try:
        champ = load_individual(run_dir / CHAMPION)
    except MavError:
        return {}
    v = champ.validation
    out: dict[str, Any] = {"champion_generation": champ.generation, "champion_fitness": champ.fitness}
    if v is not None:
        out.update(champion_success_rate=v.success_rate, champion_ci95=list(v.ci95),
                   champion_validation_fitness=v.fitness)
    return out


def run_task(spec: dict[str, Any]) -> dict[str, Any]:
    """One run, in-process on a Dask worker (numba at 1 thread); returns a plain dict.

    spec: {"name", "run_dir", "experiment" (a resolved Experiment as JSON-mode dict),
    "stop_event" (the Dask Event name, or None)}. Never raises: errors come back as
    ``status="failed"`` with ``error``.
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"name": spec.get("name"), "status": "failed", "error": None,
                           "host": socket.gethostname(), "pid": os.getpid()}
    try:
        import numba

        numba.set_num_threads(1)
        exp = Experiment.model_validate(spec["experiment"])
        run_dir = make_dirs(spec["run_dir"])
        with RunLock(run_dir, wait_s=30.0) as lock:
            state, done, problem = run_state(run_dir, exp)
            out.update(start_state=state, start_generation=done)
            if state == "conflict":
                raise MavError(problem)
            stop = _StopPoll(spec.get("stop_event"), lock)
            if state != "finished" and stop.poll_now():
                out.update(status="interrupted" if state == "resume" else "pending",
                           generations_done=done, evolve_s=0.0)
            elif state != "finished":
                if state == "restart":
                    rundir_state.clear(run_dir)
                t_ev = time.perf_counter()
                res = evolve(exp, run_dir, resume=state == "resume", should_stop=stop)
                out.update(status=res.status, generations_done=res.generations_done, run_wall_s=res.wall_s,
                           kernel_s=res.kernel_s, agent_steps=res.agent_steps,
                           evolve_s=time.perf_counter() - t_ev)
            else:
                out.update(status="finished", generations_done=done, evolve_s=0.0)
        out.update(_champion_summary(run_dir))
    except MavError as e:
        out["error"] = str(e)
    except Exception as e:  # isolate the run: report, do not crash the worker or the study
        out["error"] = f"{type(e).__name__}: {e}"
        out["traceback"] = traceback.format_exc(limit=8)
    out["task_s"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- the sweep


@dataclass
class RunRecord:
    """A run's line in the manifest."""

    name: str
    params: dict[str, Any]
    generations: int | None
    status: str = "pending"  # pending, running, finished, interrupted, failed
    generations_done: int = 0
    error: str | None = None
    attempts: int = 0
    info: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """The manifest line. "running" is shown live but never written: the file must stay true
        if the sweep dies, so a running run is written as it would be found after a crash."""
        status = self.status
        if status == "running":
            status = "interrupted" if self.generations_done > 0 else "pending"
        return {"name": self.name, "status": status, "params": self.params,
                "generations": self.generations, "generations_done": self.generations_done,
                "error": self.error, "attempts": self.attempts, **self.info}


@dataclass
class SweepStatus:
    """A snapshot for the live display."""

    records: list[RunRecord]
    running: dict[str, int]  # name -> generations done so far
    started: float
    generations_this_session: int
    generations_left: int

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)

    @property
    def seconds_left(self) -> float | None:
        """Remaining generations at this session's overall rate (None before any progress)."""
        el = time.time() - self.started
        if self.generations_this_session <= 0 or el <= 0:
            return None
        return self.generations_left / (self.generations_this_session / el)


@dataclass
class StudyResult:
    """How a sweep ended."""

    out_dir: Path
    records: list[RunRecord]
    interrupted: bool
    wall_s: float
    session: dict[str, Any]

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)


_STATUSES = ("pending", "running", "finished", "interrupted", "failed")


def _read_manifest(out: Path) -> dict[str, Any] | None:
    """The checked manifest of ``out``, or None if there is none; damage is one MavError line."""
    path = out / MANIFEST
    if not path.exists() and not path.is_symlink():
        return None
    try:
        doc = json.loads(read_user_file(path, max_bytes=MAX_RUN_FILE_BYTES))
    except MavError as e:
        raise MavError(f"{path}: damaged ({str(e).removeprefix(f'{path}: ')})") from None
    except (ValueError, RecursionError) as e:
        raise MavError(f"{path}: damaged (not valid JSON: {e})") from None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT:
        raise MavError(f"{path}: not a mav study manifest")
    problem = _manifest_problem(doc)
    if problem:
        raise MavError(f"{path}: damaged ({problem}); move it away and rerun mav sweep: it is rebuilt "
                       f"from the run directories")
    return doc


def _manifest_problem(doc: dict[str, Any]) -> str | None:
    """What is wrong with a manifest's fields (hand edits), or None."""
    if not isinstance(doc.get("study"), str) or not _NAME_RE.match(doc["study"]):
        return "'study' is not a study name"
    runs = doc.get("runs")
    if not isinstance(runs, list):
        return "'runs' is not a list"
    seen: set[str] = set()
    for i, r in enumerate(runs):
        where = f"runs[{i}]"
        if not isinstance(r, dict):
            return f"{where} is not a table"
        name = r.get("name")
        if not isinstance(name, str) or not _NAME_RE.match(name):  # no '/', no '..': stays in DIR
            return f"{where}: name {name!r} is not a run name (letters, digits, '.', '_', '-')"
        if name in seen:
            return f"{where}: the run {name!r} is listed twice"
        seen.add(name)
        if r.get("status") not in _STATUSES:
            return f"{where} ({name}): status {r.get('status')!r} is not one of {', '.join(_STATUSES)}"
        params = r.get("params")
        if not isinstance(params, dict):
            return f"{where} ({name}): 'params' is not a table"
        arch = params.get("architecture")
        if arch is not None and not (_is_int(arch) and 1 <= arch <= 24):
            return f"{where} ({name}): architecture {arch!r} is not a number from 1 to 24"
        seed = params.get("seed")
        if seed is not None and not (_is_int(seed) and seed >= 0):
            return f"{where} ({name}): seed {seed!r} is not a non-negative integer"
        for key in ("group", "scenario"):
            v = params.get(key)
            if v is not None and not (isinstance(v, str) and _NAME_RE.match(v)):
                return f"{where} ({name}): {key} {v!r} is not a name (letters, digits, '.', '_', '-')"
        for key in ("attempts", "generations_done"):
            if key in r and not (_is_int(r[key]) and r[key] >= 0):
                return f"{where} ({name}): {key} {r[key]!r} is not a non-negative integer"
        if r.get("error") is not None and not isinstance(r["error"], str):
            return f"{where} ({name}): 'error' is not a string"
    if not isinstance(doc.get("sessions", []), list):
        return "'sessions' is not a list"
    return None


def load_manifest(out_dir: Path | str) -> dict[str, Any]:
    """The manifest of a study directory."""
    doc = _read_manifest(Path(out_dir))
    if doc is None:
        raise MavError(f"{out_dir} is not a study directory (no {MANIFEST})")
    return doc


def _lock_since(run_dir: Path) -> float:
    try:
        return (run_dir / LOCK).stat().st_mtime
    except OSError:
        return -math.inf


class _Manifest:
    def __init__(self, study: Study, out: Path, old: dict[str, Any] | None) -> None:
        self.study, self.out = study, out
        self.created = (old or {}).get("created", time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        self.sessions: list[dict[str, Any]] = list((old or {}).get("sessions", []))
        self.old_runs = {r["name"]: r for r in (old or {}).get("runs", [])}

    def write(self, records: list[RunRecord], session: dict[str, Any] | None = None) -> None:
        runs = [r.to_dict() for r in records]
        counts = {s: sum(r["status"] == s for r in runs)
                  for s in ("pending", "running", "finished", "interrupted", "failed")}
        doc = {"format": MANIFEST_FORMAT, "version": 1, "study": self.study.name,
               "description": self.study.description, "created": self.created,
               "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "counts": counts,
               "sessions": self.sessions + ([session] if session else []),
               "runs": runs}
        atomic_write_text(self.out / MANIFEST, json.dumps(doc, indent=1) + "\n")

    def unchanged(self, records: list[RunRecord]) -> bool:
        """True when the runs on disk already say what ``records`` say (nothing to write)."""
        return [r.to_dict() for r in records] == list(self.old_runs.values())


def run_study(study: Study, out_dir: Path | str, client: Any, *,
              on_update: Callable[[SweepStatus], None] | None = None,
              should_stop: Callable[[], bool] | None = None, poll_s: float = 0.5,
              cluster_info: str = "", warm_up: bool = True,
              connect: Callable[[int], tuple[Any, str]] | None = None) -> StudyResult:
    """Run every unfinished run of ``study`` under ``out_dir`` on the Dask ``client``.

    ``client`` may be None when nothing is left to run, or when ``connect`` is given: it is called
    with the number of runs left (returning the client and a description) only if runs are left,
    once the study directory is written. ``should_stop`` is polled every ``poll_s``:
    once true, runs not started are cancelled and running ones checkpoint and return. With
    ``warm_up``, one worker loads (or compiles) the kernel before the runs are submitted.
    """
    sweep = _Sweep(study, Path(out_dir).absolute(), client, cluster_info, warm_up)
    if sweep.todo and client is None and connect is not None:
        # the study directory is written (so a read-only or full disk is known) before a cluster starts
        sweep.client, sweep.session["cluster"] = connect(len(sweep.todo))
    sweep.submit()
    try:
        while sweep.pending:
            if should_stop is not None and not sweep.interrupted and should_stop():
                sweep.stop()
            sweep.collect(poll_s)
            if on_update is not None:
                on_update(sweep.snapshot())
    finally:
        sweep.close()
    if on_update is not None:
        on_update(SweepStatus(sweep.records, {}, sweep.t0, sweep.finished_gens, 0))
    return StudyResult(sweep.out, sweep.records, sweep.interrupted, time.time() - sweep.t0, sweep.session)


class _Sweep:
    """The state of one ``run_study`` call: records, futures, the manifest, the stop event."""

    def __init__(self, study: Study, out: Path, client: Any, cluster_info: str, warm_up: bool = True) -> None:
        self.study, self.out, self.client, self.warm_up = study, out, client, warm_up
        plan = study.plan(out)
        old = _read_manifest(out) if out.is_dir() else None
        if old is not None and old.get("study") != study.name:
            raise MavError(f"{out} holds the study {old.get('study')!r}, not {study.name!r}: choose another --out")
        self.manifest = _Manifest(study, out, old)
        self.t0 = time.time()
        self.records: list[RunRecord] = []
        self.todo: list[RunPlan] = []
        for p in plan:
            self.records.append(self._record(p))
        self.by_name = {r.name: r for r in self.records}
        self.session: dict[str, Any] = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.t0)),
                                        "cluster": cluster_info, "submitted": len(self.todo)}
        # nothing to run and nothing new to say: write nothing (a finished study on a read-only or
        # full disk still reports, and its files keep their times)
        self.quiet = not self.todo and old is not None and self.manifest.unchanged(self.records) and (
            not study.source_text or _same_text(out / STUDY_COPY, study.source_text))
        if not self.quiet:
            make_dirs(out)
            if study.source_text and not _same_text(out / STUDY_COPY, study.source_text):
                atomic_write_text(out / STUDY_COPY, study.source_text)
            self.manifest.write(self.records, self.session)
        self.futures: dict[Any, RunPlan] = {}
        self.pending: set[Any] = set()
        self.submitted_at: dict[str, float] = {}
        self.start_done = {p.name: self.by_name[p.name].generations_done for p in self.todo}
        self.gens_left_start = sum(max(0, p.experiment.generations - self.start_done[p.name]) for p in self.todo)
        self.finished_gens = 0
        self.dispatch: list[float] = []  # submit-to-result minus task time (includes queueing)
        self.setup: list[float] = []  # task time outside evolve (state check, lock, champion)
        self.interrupted = False
        self.stop_event = None
        self.last_manifest = 0.0

    def _record(self, p: RunPlan) -> RunRecord:
        """The run's line, from what is on disk; runs left to do go to ``self.todo``."""
        old = self.manifest.old_runs.get(p.name, {})
        rec = RunRecord(p.name, p.params, p.experiment.generations if p.experiment else None,
                        attempts=int(old.get("attempts", 0)))
        if p.experiment is None:
            rec.status, rec.error = "failed", p.error
            return rec
        state, rec.generations_done, problem = run_state(p.run_dir, p.experiment)
        if state == "finished":
            rec.status = "finished"
            rec.info = {k: v for k, v in old.items() if k not in RunRecord.__dataclass_fields__ and k != "status"}
            rec.info.update(_champion_summary(p.run_dir))
        elif state == "conflict":
            rec.status, rec.error = "failed", problem
        else:
            rec.status = "interrupted" if state == "resume" else "pending"
            self.todo.append(p)
        return rec

    def submit(self) -> None:
        if not self.todo:
            return
        if self.client is None:
            raise MavError("run_study needs a Dask client when runs are left to do")
        from distributed import Event

        event_name = f"mav-stop-{self.study.name}-{uuid.uuid4().hex[:10]}"
        self.stop_event = Event(event_name, client=self.client)
        if self.warm_up:
            # one worker compiles (or loads) the kernel first; the others then load numba's cache
            # instead of all compiling it cold at once (they share NUMBA_CACHE_DIR or the source tree)
            try:
                with long_wait("loading the kernel on one worker (it compiles there if it is not cached yet; "
                               "the other workers then load it)"):
                    self.session["warm_up_s"] = self.client.submit(warm_task, pure=False).result()["seconds"]
            except Exception as e:
                self.session["warm_up_error"] = f"{type(e).__name__}: {e}"
        for i, p in enumerate(self.todo):
            spec = {"name": p.name, "run_dir": str(p.run_dir), "experiment": p.experiment.model_dump(mode="json"),
                    "stop_event": event_name}
            f = self.client.submit(run_task, spec, key=f"mav-run-{p.name}-{uuid.uuid4().hex[:8]}", pure=False,
                                   priority=len(self.todo) - i)
            self.futures[f] = p
            self.submitted_at[f.key] = time.time()
        self.pending = set(self.futures)

    def _processing(self) -> set[str]:
        try:
            return {k for ks in self.client.processing().values() for k in ks}
        except Exception:
            return set()

    def stop(self) -> None:
        """Cancel what has not reached a worker; the rest sees the event, checkpoints and returns."""
        self.interrupted = True
        self.stop_event.set()
        keys = self._processing()
        not_sent = [f for f in self.pending if f.key not in keys]
        self.client.cancel(not_sent)
        self.pending.difference_update(not_sent)

    def collect(self, timeout: float) -> None:
        """Wait up to ``timeout`` for runs to end and record them."""
        from distributed import wait

        try:
            done, _ = wait(list(self.pending), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for f in done:
            self.pending.discard(f)
            self._record_result(f)
        if done or time.time() - self.last_manifest > 5.0:
            self.manifest.write(self.records, {**self.session, "wall_s": time.time() - self.t0})
            self.last_manifest = time.time()

    def _record_result(self, f: Any) -> None:
        p = self.futures[f]
        rec = self.by_name[p.name]
        rec.attempts += 1
        try:
            res = f.result()
        except Exception as e:  # run_task itself never raises: this is a lost worker or a cancel
            res = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
        rec.status = res.get("status", "failed")
        rec.error = res.get("error")
        rec.generations_done = int(res.get("generations_done", rec.generations_done))
        self.finished_gens += max(0, rec.generations_done - self.start_done[p.name])
        self.start_done[p.name] = rec.generations_done
        rec.info = {k: v for k, v in res.items() if k not in ("name", "status", "error", "generations_done")}
        if "task_s" in res:
            self.dispatch.append(time.time() - self.submitted_at[f.key] - float(res["task_s"]))
            if "evolve_s" in res:
                self.setup.append(float(res["task_s"]) - float(res["evolve_s"]))

    def snapshot(self) -> SweepStatus:
        keys = self._processing()
        running = {}
        for f in self.pending:
            p = self.futures[f]
            # processing = sent to a worker (maybe queued there); a fresh lock says it has started
            if f.key in keys and _lock_since(p.run_dir) >= self.t0 - 1.0:
                running[p.name] = rows_written(p.run_dir)
                self.by_name[p.name].status = "running"
        progress = self.finished_gens + sum(max(0, g - self.start_done[n]) for n, g in running.items())
        return SweepStatus(self.records, running, self.t0, progress, max(0, self.gens_left_start - progress))

    def close(self) -> None:
        """Final manifest; if tasks are left (an exception, a second interrupt), ask them to stop."""
        if self.pending and self.stop_event is not None:
            try:
                self.stop_event.set()
            except Exception:
                pass
        for r in self.records:
            if r.status == "running":
                r.status = "interrupted"
        ran = [self.by_name[p.name] for p in self.futures.values()]
        self.session.update(wall_s=time.time() - self.t0, generations=self.finished_gens,
                            finished=sum(r.status == "finished" for r in ran),
                            failed=sum(r.status == "failed" for r in ran), interrupted=self.interrupted)
        if self.dispatch:
            self.session["min_dispatch_s"] = min(self.dispatch)
        if self.setup:
            self.session["mean_task_setup_s"] = sum(self.setup) / len(self.setup)
        if not self.quiet:
            self.manifest.write(self.records, self.session)


def _same_text(path: Path, text: str) -> bool:
    try:
        return path.read_text(encoding="utf-8") == text
    except (OSError, UnicodeDecodeError):
        return False


# ----------------------------------------------------------------------------- clusters


def warm_numba_cache() -> float:
    """Compile (or load from numba's cache) the kernel in this process; returns the seconds taken.

    Run on one worker before the others start (``run_study``): after a change of the kernel, or
    with a fresh NUMBA_CACHE_DIR, the others then load the cache instead of all compiling cold.
    """
    import tempfile

    t = time.perf_counter()
    exp = build_experiment({"generations": 1, "validation_epochs": 1, "epochs": 1})
    with tempfile.TemporaryDirectory(prefix="mav-warm-") as tmp:
        evolve(exp, Path(tmp) / "run")
    return time.perf_counter() - t


def warm_task() -> dict[str, Any]:
    """``warm_numba_cache`` as a Dask task (a plain dict back)."""
    import numba

    numba.set_num_threads(1)
    return {"seconds": warm_numba_cache(), "pid": os.getpid()}



def local_cluster(workers: int | None = None) -> Any:
    """One single-threaded worker process per core, bound to 127.0.0.1.

    Dask's HTTP server (dashboard, health checks) always starts; it is asked for any free port on
    127.0.0.1, so a second sweep on the machine gets no "Port 8787 is already in use" warning.
    """
    from distributed import LocalCluster

    if workers is not None and workers < 1:
        raise MavError("--workers must be at least 1")
    n = workers or os.cpu_count() or 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # port notices; the address is logged below
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0")


def jobqueue_cluster(kind: str, *, tls_dir: Path | str, queue: str | None = None, cores: int = 1,
                     memory: str = "2GB", walltime: str | None = None, project: str | None = None,
                     pe: str | None = None, resource_spec: str | None = None,
                     prologue: list[str] | None = None, numba_cache_dir: str | None = None,
                     interface: str | None = None, listen_host: str | None = None) -> Any:
    """An SGECluster or SLURMCluster whose jobs run ``cores`` single-threaded workers each.

    The scheduler listens on the network (the nodes must reach it), so it speaks TLS with mutual
    authentication: ``Security.temporary()`` makes a fresh certificate authority and key for this
    sweep, written to ``tls_dir`` (a folder on the shared file system, readable by the user only)
    for the jobs. Without the key nobody can connect a client or a worker. Nothing is submitted
    until ``.scale(jobs=N)``; ``.job_script()`` shows what would be. ``listen_host`` binds the
    scheduler to one address (``--print-job-script`` uses 127.0.0.1: it only prints).
    """
    from dask_jobqueue import SGECluster, SLURMCluster
    from distributed.security import Security

    if cores < 1:
        raise MavError("--cores must be at least 1")
    lines = list(prologue or [])
    if numba_cache_dir:
        lines.append(f"export NUMBA_CACHE_DIR={shlex.quote(str(numba_cache_dir))}")
    lines.append("export NUMBA_NUM_THREADS=1")
    tls_dir = make_dirs(Path(tls_dir).absolute())
    try:
        os.chmod(tls_dir, 0o700)  # holds the private key
    except OSError as e:
        raise write_error(tls_dir, e) from None
    common: dict[str, Any] = dict(cores=cores, processes=cores, memory=memory, job_name="mav-sweep",
                                  job_script_prologue=lines, security=Security.temporary(),
                                  protocol="tls://", shared_temp_directory=str(tls_dir),
                                  # the scheduler must be reachable from the nodes; its HTTP server
                                  # (dashboard, health) stays on localhost, on a free port
                                  scheduler_options={"dashboard_address": "127.0.0.1:0",
                                                     **({"host": listen_host} if listen_host else {})},
                                  interface=interface)
    if queue:
        common["queue"] = queue
    if walltime:
        common["walltime"] = walltime
    if project:
        common["account" if kind == "slurm" else "project"] = project
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            if kind == "sge":
                extra = [f"-pe {pe} {cores}"] if pe else []
                return SGECluster(resource_spec=resource_spec or f"h_vmem={memory}",
                                  job_extra_directives=extra, **common)
            if kind == "slurm":
                return SLURMCluster(**common)
    except ValueError as e:
        raise MavError(f"--cluster {kind}: {e}") from None
    except OSError as e:
        raise write_error(tls_dir, e) from None
    raise MavError(f"unknown --cluster {kind!r}: choose sge or slurm")
