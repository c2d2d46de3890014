"""`mav report`'s runs: the finished runs of a study directory, read and checked (mav.studies.report).

A run is used when its files make one run (:func:`load_runs`): its configuration, its champion and
its history, one row per generation. The history is read in one function, :func:`read_history`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.individual import load_individual
from mav.shared.rundir import CHAMPION, CONFIG, HISTORY
from mav.shared.rundir.config import config_digest, load_run_config
from mav.shared.rundir.history import CITY_HISTORY_COLUMNS, read_table
from mav.studies.sweep import MANIFEST, axis_token, load_manifest

_NOT_AXES = ("grid", "group", "scenario", "architecture", "seed")
_HIST_FLOATS = ["best_fitness", "mean_fitness", "best_successes", "mean_successes",
                "best_half_successes", "mean_half_successes", "agent_steps", "wall_time_s"]
THROUGHPUT_COLUMNS = ["scenario", "architecture", "runs", "generations_per_run", "generations_per_s",
                      "late_generations_per_s", "wall_s_per_run", "agent_steps_per_s"]



@dataclass
class RunData:
    """One finished run, as the report needs it."""

    name: str
    group: str
    params: dict[str, Any]
    exp: Experiment
    success: float
    champion_fitness: float
    best_fitness: float
    history: dict[str, np.ndarray]  # column -> (T,) over generations
    rows: list[dict[str, str]] = field(default_factory=list)  # history.csv as written, for the long CSV

    @property
    def arch(self) -> int:
        return int(self.params["architecture"])



def read_history(run_dir: Path) -> tuple[dict[str, np.ndarray], list[dict[str, str]]]:
    """A run's ``history.csv`` (``rundir.history.read_table``): its columns as arrays (generation, the
    fitness and success columns, a city's crashes), and its rows as written (for the long CSV); a
    damaged file is a one-line MavError."""
    rows = read_table(run_dir)
    out = {"generation": np.array([int(r["generation"]) for r in rows])}
    for c in _HIST_FLOATS + [c for c in CITY_HISTORY_COLUMNS if c in rows[0]]:
        out[c] = np.array([float(r[c]) if r[c] != "" else math.nan for r in rows])
    return out, rows


_RUN_SUFFIX = re.compile(r"-arch\d+-seed\d+$")


def _group_of(params: dict[str, Any]) -> str:
    """Scenario plus the grid parameters other than architecture and seed, e.g. evasive-ts0.5."""
    extra = [axis_token(k, v) for k, v in params.items() if k not in _NOT_AXES]
    return "-".join([str(params.get("group") or params.get("scenario", "run")), *extra])


def _runs_in(study_dir: Path) -> list[tuple[str, dict[str, Any], str, str | None]]:
    """(name, params, status, error) of every run: from the manifest, or any run dirs found."""
    if (study_dir / MANIFEST).exists():
        doc = load_manifest(study_dir)
        return [(r["name"], r["params"], r["status"], r.get("error")) for r in doc["runs"]]
    found = []
    for d in sorted(p for p in study_dir.iterdir() if (p / CONFIG).exists()):
        exp = load_run_config(d)
        params = {"scenario": exp.scenario.kind, "architecture": exp.architecture.number, "seed": exp.seed}
        if exp.scenario.kind == "evasive":
            params["target_speed_fraction"] = exp.scenario.target_speed_fraction
        status = "finished" if (d / CHAMPION).exists() else "unfinished"
        found.append((d.name, params, status, None))
    if not found:
        raise MavError(f"{study_dir} is not a study directory (no {MANIFEST} and no run directories)")
    return found


_FITNESS_COLUMNS = ("best_fitness", "mean_fitness")


def _run_problem(exp: Experiment, champ: Any, hist: dict[str, np.ndarray]) -> str | None:
    """Why a finished run's files do not make one run (None: they do): a history that is not one
    row per generation 0 .. generations - 1 (truncated, rows repeated), non-finite fitness in it, or
    a champion that is not of this run (another run's champion.json: its experiment is not the
    run's config.json, of any stage)."""
    gens = hist["generation"]
    if gens.size != exp.generations or not np.array_equal(gens, np.arange(exp.generations)):
        return (f"{HISTORY} has {gens.size} rows, not one per generation 0-{exp.generations - 1} "
                f"(truncated or rows repeated)")
    bad = [c for c in _FITNESS_COLUMNS if c in hist and not np.isfinite(hist[c]).all()]
    if bad:
        return f"{HISTORY} has non-finite {bad[0]} (inf or nan)"
    if champ.validation is None:
        return "champion has no validation figures"
    own = {config_digest(exp.stage_experiment(i)) for i in range(len(exp.stages) + 1)}
    if config_digest(champ.experiment) not in own or not 0 <= champ.generation < exp.generations:
        return f"its {CHAMPION} is not of this run (its experiment is not the run's {CONFIG})"
    return None


def load_runs(study_dir: Path | str) -> tuple[list[RunData], list[tuple[str, str]]]:
    """The finished runs of a study directory, and (name, why) of those left out.

    Nothing outside ``study_dir`` is read: run names are checked with the manifest, and a run
    directory that is a link out of the study is left out.
    """
    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise MavError(f"{study_dir}: no such directory")
    root = study_dir.resolve()
    data, missing = [], []
    for name, params, status, error in _runs_in(study_dir):
        run_dir = study_dir / name
        if status != "finished" or params.get("architecture") is None:
            missing.append((name, f"{status}" + (f": {error}" if error else "")))
            continue
        files = [run_dir, run_dir / CONFIG, run_dir / CHAMPION, run_dir / HISTORY]
        if not all(f.resolve().is_relative_to(root) for f in files):
            missing.append((name, f"left out: its files are outside {study_dir}"))
            continue
        try:
            exp = load_run_config(run_dir)
            champ = load_individual(run_dir / CHAMPION)
            hist, rows = read_history(run_dir)
        except (MavError, OSError, KeyError, ValueError) as e:
            missing.append((name, f"unreadable: {e}"))
            continue
        problem = _run_problem(exp, champ, hist)
        if problem is not None:
            missing.append((name, f"left out: {problem}"))
            continue
        group = _RUN_SUFFIX.sub("", name) if _RUN_SUFFIX.search(name) else _group_of(params)
        data.append(RunData(name, group, params, exp, champ.validation.success_rate,
                            float(champ.fitness if champ.fitness is not None else math.nan),
                            float(np.nanmax(hist["best_fitness"])), hist, rows))
    return data, missing


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    n = a.size
    sd = float(a.std(ddof=1)) if n > 1 else 0.0
    return {"avg": float(a.mean()), "max": float(a.max()), "sd": sd,
            "se_paper": sd / n, "se": sd / math.sqrt(n)}

