"""`mav report`: the paper's tables and figures rebuilt from a study directory (section III).

Writes ``DIR/report/`` atomically (built in a temporary folder beside it, then renamed in place):

- ``table2.md`` and ``table2.csv``: Table II, one row per group (scenario and grid parameters such
  as the target speed) and architecture, over the finished seeds: average and max fitness, average
  and max champion validation success, its standard deviation and both standard errors.
  Fitness is the best generation fitness of each run's history (max of ``best_fitness``, measured
  on that generation's ``epochs`` epochs); the champion's own generation fitness is a column too.
- ``fig4_success_<group>.png``: validation success per architecture, mean over seeds with the
  paper's standard-error bars (std / number of seeds, paper Fig. 4), and the max over seeds; with
  ``_memoryless`` the architectures without memory only, as the paper's figure. Under each
  architecture number, its factors (rotations, hidden layer, memory, input).
- ``fig5_6_success_vs_speed_archNN.png``: evasive scenario, champion success against target speed,
  per architecture (paper Figs. 5 and 6); ``fig5_6_success_over_generations_archNN.png``: the best
  individual's successes per generation, one line per speed (the other reading of those figures).
- ``fig8_team_archNN.png``: team scenario, best and mean success and half-success per generation,
  from the history (counts divided by the epochs per generation), averaged over seeds (paper Fig. 8).
  Success curves are moving averages of each seed's history, the line the mean over seeds and the
  band the range (min to max) over seeds.
- ``fig_city_success_vs_density_archNN.png``: static target in generated cities of two or more
  densities (docs/model.md §11): champion success against density, and the generation-best's
  crashed epochs.
- ``fitness/<group>-archNN.png``: fitness curves, one line per run.
- ``history_long.csv``: every run's history in one long table (one row per run and generation,
  with the run's name, group, scenario, architecture, seed and grid parameters, then every history
  column), for pandas or polars.
- ``claims.csv``: the paper's claims checked on the runs (``mav.studies.claims``), per optimiser
  and reading; with reading axes (docs/model.md §10.8) also ``readings.md`` and ``readings.csv``,
  one column per reading: which reading upholds which claims.
- ``report.md``: all of the above, with the notes and the runs that did not finish.

Figures are PNG (``dpi``), PDF or SVG (``fmt``).
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import shutil
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mav.evolver.run import (
    CHAMPION,
    CITY_HISTORY_COLUMNS,
    CONFIG,
    HISTORY,
    config_digest,
    load_run_config,
    lock_owner_alive,
    lock_record,
)
from mav.shared.config import OPTIMIZERS, SCENARIOS, Architecture, Experiment
from mav.shared.errors import MavError
from mav.shared.files import atomic_output, atomic_write_text, current_umask, make_dirs, write_error
from mav.shared.individual import load_individual
from mav.shared.waits import long_wait
from mav.studies.markdown import md_link, md_text
from mav.studies.sweep import MANIFEST, axis_token, load_manifest

FORMATS = ("png", "pdf", "svg")
DPI_RANGE = (50, 1200)
LONG_CSV = "history_long.csv"
LONG_KEYS = ["run", "group", "scenario", "architecture", "seed"]

REPORT = "report"
TABLE_COLUMNS = [
    "group", "scenario", "params", "architecture", "description", "seeds",
    "fitness_avg", "fitness_max", "champion_fitness_avg", "success_avg", "success_max",
    "success_sd", "success_se_paper", "success_se", "validation_epochs",
]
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


@dataclass
class Report:
    """What ``build_report`` wrote."""

    out_dir: Path
    files: list[str]
    runs_used: int
    runs_missing: list[tuple[str, str]]


def _read_history(path: Path) -> tuple[dict[str, np.ndarray], list[dict[str, str]]]:
    try:
        with path.open(newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except csv.Error as e:  # a field over csv's limit (128 KiB), a NUL byte
        raise MavError(f"{path}: damaged ({e})") from None
    except UnicodeDecodeError:
        raise MavError(f"{path}: damaged (not UTF-8 text)") from None
    if not rows:
        raise MavError(f"{path}: empty history")
    if any(None in r or None in r.values() for r in rows):
        raise MavError(f"{path}: ragged rows")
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
            hist, rows = _read_history(run_dir / HISTORY)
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


def table_rows(runs: list[RunData]) -> list[dict[str, Any]]:
    """Table II rows: one per (group, architecture), in group then architecture order."""
    by: dict[tuple[str, int], list[RunData]] = {}
    for r in runs:
        by.setdefault((r.group, r.arch), []).append(r)
    rows = []
    for (group, arch), rs in sorted(by.items(), key=lambda kv: (_group_sort(kv[0][0], kv[1]), kv[0][1])):
        fit = _stats([r.best_fitness for r in rs])
        succ = _stats([r.success for r in rs])
        extra = {k: v for k, v in rs[0].params.items() if k not in _NOT_AXES}
        rows.append({
            "group": group, "scenario": rs[0].exp.scenario.kind,
            "params": " ".join(f"{k}={v}" for k, v in extra.items()),
            "architecture": arch, "description": Architecture.from_number(arch).describe().split(": ", 1)[-1],
            "seeds": len(rs), "fitness_avg": fit["avg"], "fitness_max": fit["max"],
            "champion_fitness_avg": float(np.nanmean([r.champion_fitness for r in rs])),
            "success_avg": succ["avg"], "success_max": succ["max"], "success_sd": succ["sd"],
            "success_se_paper": succ["se_paper"], "success_se": succ["se"],
            "validation_epochs": rs[0].exp.validation_epochs,
        })
    return rows


def _group_sort(group: str, rs: list[RunData]) -> tuple:
    p = rs[0].params
    return (p.get("scenario", ""), str(p.get("group", "")), tuple(str(v) if not isinstance(v, (int, float)) else f"{float(v):020.6f}"
                                         for k, v in p.items() if k not in _NOT_AXES))


def _table_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, TABLE_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _table_md(rows: list[dict[str, Any]]) -> str:
    head = ("| group | arch | description | seeds | avg fitness (points) | max fitness (points) | "
            "avg success (%) | max success (%) | SE, std/n (% points) |")
    lines = [head, "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {md_text(r['group'])} | {r['architecture']} | {r['description']} | {r['seeds']} | "
                     f"{r['fitness_avg']:.1f} | {r['fitness_max']:.1f} | {100 * r['success_avg']:.1f} | "
                     f"{100 * r['success_max']:.1f} | {100 * r['success_se_paper']:.2f} |")
    lines.append("")
    lines.append("Fitness in fitness points (distance gained in grid units plus the success bonuses, "
                 "docs/model.md section 6); success in % of the validation epochs; SE in percentage points. "
                 "`table2.csv` has success as fractions (0-1).")
    return "\n".join(lines) + "\n"


def long_history_csv(runs: list[RunData]) -> str:
    """Every run's history as one long table: the run's keys, then every history column."""
    axes = sorted({k for r in runs for k in r.params if k not in _NOT_AXES})
    hist_cols: list[str] = []
    for r in runs:
        for c in (r.rows[0] if r.rows else {}):
            if c not in hist_cols:
                hist_cols.append(c)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*LONG_KEYS, *_long_extra(axes), *hist_cols])
    for r in sorted(runs, key=lambda r: r.name):
        keys = [r.name, r.group, r.exp.scenario.kind, r.arch, r.params.get("seed", r.exp.seed)]
        extra = [_long_value(r, k) for k in _long_extra(axes)]
        for row in r.rows:
            w.writerow([*keys, *extra, *(row.get(c, "") for c in hist_cols)])
    return buf.getvalue()


def _long_extra(axes: list[str]) -> list[str]:
    """Grid axes, plus the evasive target speed (so every run's speed is a column)."""
    return ["target_speed_fraction", *(a for a in axes if a != "target_speed_fraction")]


def _long_value(r: RunData, key: str) -> Any:
    if key in r.params:
        return r.params[key]
    if key == "target_speed_fraction":
        return r.exp.scenario.target_speed_fraction if r.exp.scenario.kind == "evasive" else ""
    return ""


def _late_rate(r: RunData) -> float:
    """Generations per second over the second half of the run (its cumulative wall time)."""
    w = r.history["wall_time_s"]
    n = w.size
    if n >= 4 and w[-1] > w[n // 2 - 1]:
        return (n - n // 2) / (w[-1] - w[n // 2 - 1])
    return n / w[-1] if w[-1] > 0 else math.nan


def throughput_rows(runs: list[RunData]) -> list[dict[str, Any]]:
    """Measured speed per (scenario, architecture): what full-study estimates extrapolate from."""
    by: dict[tuple[str, int], list[RunData]] = {}
    for r in runs:
        by.setdefault((r.exp.scenario.kind, r.arch), []).append(r)
    rows = []
    for (kind, arch), rs in sorted(by.items()):
        gens = sum(r.history["generation"].size for r in rs)
        wall = sum(float(r.history["wall_time_s"][-1]) for r in rs)
        steps = sum(float(np.nansum(r.history["agent_steps"])) for r in rs)
        rows.append({"scenario": kind, "architecture": arch, "runs": len(rs),
                     "generations_per_run": gens / len(rs), "generations_per_s": gens / wall if wall else math.nan,
                     "late_generations_per_s": float(np.nanmean([_late_rate(r) for r in rs])),
                     "wall_s_per_run": wall / len(rs), "agent_steps_per_s": steps / wall if wall else math.nan})
    return rows


def worst_case_agent_steps_per_generation(exp: Experiment) -> float:
    """Agent-steps of a generation in which every MAV flies until its energy is gone (docs/model.md §2, §8)."""
    sc = exp.scenario
    per_epoch = sc.team_size * sc.energy_steps
    return exp.population * exp.epochs * per_epoch + exp.validation_epochs * per_epoch / exp.validate_every


def estimate_wall_time(study: Any, rates: dict[tuple[str, int], float], *, workers: int,
                       step_rates: dict[tuple[str, int], float] | None = None) -> dict[str, Any]:
    """Wall time of ``study`` on ``workers`` single-threaded workers, from measured generations/s.

    Each run costs generations / rate(scenario, architecture) worker-seconds; the study takes the
    total divided by the workers, or its longest run if that is longer (runs are not split).
    With ``step_rates`` (measured agent-steps/s), also an upper bound: every MAV of every epoch
    flying its whole energy, at that speed.
    """
    total, longest, upper, missing, gens = 0.0, 0.0, 0.0, set(), 0
    plan = [p for p in study.plan(Path(".")) if p.experiment is not None]
    for p in plan:
        key = (p.experiment.scenario.kind, p.experiment.architecture.number)
        rate = rates.get(key)
        if rate is None or not math.isfinite(rate) or rate <= 0:
            missing.add(key)
            continue
        t = p.experiment.generations / rate
        total += t
        longest = max(longest, t)
        gens += p.experiment.generations
        sr = (step_rates or {}).get(key)
        if sr and math.isfinite(sr) and sr > 0:
            upper += p.experiment.generations * worst_case_agent_steps_per_generation(p.experiment) / sr
    out = {"runs": len(plan), "generations": gens, "worker_hours": total / 3600,
           "wall_hours": max(total / workers, longest) / 3600, "workers": workers,
           "longest_run_hours": longest / 3600, "missing_rates": sorted(missing)}
    if step_rates is not None:
        out["upper_worker_hours"] = upper / 3600
        out["upper_wall_hours"] = upper / workers / 3600
    return out


# ----------------------------------------------------------------------------- figures


def _figure(w: float = 7.0, h: float = 4.0):
    from matplotlib.figure import Figure  # Agg canvas, no pyplot state

    fig = Figure(figsize=(w, h), layout="constrained")  # makes room for legends outside the axes
    return fig, fig.add_subplot(1, 1, 1)


def _save(fig: Any, path: Path, fmt: str, dpi: int) -> None:
    """Write a figure atomically (a full disk is one line, no temporary file left)."""
    with atomic_output(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi, metadata={"Software": "mav report"} if fmt == "png" else None)


def arch_factors(number: int) -> str:
    """An architecture's factors in two short lines: rotations; hidden layer, memory and input."""
    a = Architecture.from_number(number)
    rot = "Y" + ("P" if a.pitch else "") + ("R" if a.roll else "")
    return f"{rot}\n{'H' if a.hidden else '-'}{'M' if a.memory else '-'}{'c' if a.input == 'continuous' else 'd'}"


def _fig4(group: str, rows: list[dict[str, Any]]) -> None:
    fig, ax = _figure(max(5.5, 0.45 * len(rows) + 2), 4.2)
    x = np.arange(len(rows))
    avg = np.array([100 * r["success_avg"] for r in rows])
    se = np.array([100 * r["success_se_paper"] for r in rows])
    mx = np.array([100 * r["success_max"] for r in rows])
    ax.bar(x, avg, yerr=se, capsize=3, color="#4c78a8", label="mean over seeds ± SE (std / seeds)")
    ax.plot(x, mx, "o", color="#e45756", label="max over seeds")
    ax.set_xticks(x, [f"{r['architecture']}\n{arch_factors(r['architecture'])}" for r in rows], fontsize=8)
    ax.set_xlabel("architecture (rotations Y yaw, P pitch, R roll;\n"
                  "H hidden layer, M memory, d/c discrete/continuous input)", fontsize=8)
    ax.set_ylabel("champion validation success (%)")
    ax.set_ylim(0, 105)
    n = sorted({r["seeds"] for r in rows})
    ax.set_title(f"{group}: success per architecture (seeds: {', '.join(map(str, n))})", fontsize=10, pad=22)
    ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    return fig


def _success_against(xs: list[float], successes: list[list[float]], se: str, se_label: str) -> tuple:
    """A figure of champion success (%) against ``xs``: the mean over seeds with ``se`` error bars
    (a key of ``_stats``), and the max over seeds."""
    st = [_stats(v) for v in successes]
    fig, ax = _figure(6.0, 4.0)
    ax.errorbar(xs, [100 * s["avg"] for s in st], yerr=[100 * s[se] for s in st], marker="o",
                capsize=3, label=f"mean over seeds ± {se_label}")
    ax.plot(xs, [100 * s["max"] for s in st], "s--", label="max over seeds")
    return fig, ax


def _fig5_6(arch: int, runs: list[RunData]) -> None:
    by: dict[float, list[float]] = {}
    for r in runs:
        by.setdefault(float(r.exp.scenario.target_speed_fraction), []).append(r.success)
    speeds = sorted(by)
    fig, ax = _success_against(speeds, [by[s] for s in speeds], "se_paper", "SE (std / seeds)")
    ax.set_xticks(speeds, [_speed_label(s) for s in speeds])
    ax.set_xlabel("target speed Ts / Ms")
    ax.set_ylabel("champion validation success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"evasive target, architecture {arch} ({len(runs)} runs)", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _city_density(r: RunData) -> float | None:
    city = r.exp.scenario.world.city
    return None if city is None or city.buildings is not None else float(city.density)


def _fig_city(arch: int, runs: list[RunData]) -> Any:
    """Champion success against the generated city's density (docs/model.md §11), and how often the
    generation-best crashed over the last tenth of each run (history ``best_crashes`` / epochs)."""
    by: dict[float, list[RunData]] = {}
    for r in runs:
        by.setdefault(_city_density(r), []).append(r)
    dens = sorted(by)
    crash = []
    for d in dens:
        late = [np.nanmean(r.history["best_crashes"][-max(1, len(r.history["best_crashes"]) // 10):]) / r.exp.epochs
                for r in by[d] if "best_crashes" in r.history]
        crash.append(100 * float(np.mean(late)) if late else math.nan)
    fig, ax = _success_against(dens, [[r.success for r in by[d]] for d in dens], "se", "SE")
    ax.set_ylabel("champion validation success; crashed epochs (%)")
    ax.plot(dens, crash, "x:", color="tab:red", label="generation-best epochs crashed, last tenth of the run")
    ax.set_xlabel("city density (chance that a lot holds a building)")
    ax.set_ylim(0, 105)
    ax.set_title(f"static target in a generated city, architecture {arch} ({len(runs)} runs)", fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _fig5_6_generations(arch: int, runs: list[RunData]) -> None:
    """Best individual's successes per generation (of the epochs per generation), one line per speed."""
    by: dict[float, list[RunData]] = {}
    for r in runs:
        by.setdefault(float(r.exp.scenario.target_speed_fraction), []).append(r)
    epochs = runs[0].exp.epochs
    curves = [(by[speed], "best_successes", "-", f"Ts = {_speed_label(speed)} Ms ({len(by[speed])} seeds)")
              for speed in sorted(by)]
    return _success_curves(curves, epochs, f"best individual: % of the {epochs} epochs",
                    f"evasive target, architecture {arch}")


def _success_curves(curves, epochs: int, ylabel: str, title: str) -> None:
    """Success curves of history columns, as % of the epochs: each seed's moving average (over 5
    generations, or 1/50 of a long run), the line the mean over seeds, the band the range over seeds.

    curves: (runs, history column, line style, label) per line.
    """
    T = min(r.history["generation"].size for runs, *_ in curves for r in runs)
    w = max(1, min(T // 4, max(5, T // 50)))  # 5 generations, or 1/50 of a long run
    fig, ax = _figure(7.0, 4.0)
    for i, (runs, col, style, label) in enumerate(curves):
        per_seed = np.stack([_smooth(r.history[col][:T], w) for r in runs]) * 100 / epochs
        x = np.arange(per_seed.shape[1]) + (w - 1) / 2
        color = f"C{i}"
        ax.plot(x, per_seed.mean(axis=0), style, color=color, lw=1.4, label=label)
        if len(runs) > 1:
            ax.fill_between(x, per_seed.min(axis=0), per_seed.max(axis=0), color=color, alpha=0.15, lw=0)
    _mark_stages(ax, [r for runs, *_ in curves for r in runs])
    ax.set_xlabel("generation")
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, 105)
    smooth = f"moving average of {w} generations; " if w > 1 else ""
    ax.set_title(f"{title}\n({smooth}line: mean over seeds, band: min to max over seeds)", fontsize=9)
    ax.legend(fontsize=8)
    return fig


def _speed_label(s: float) -> str:
    for d in range(1, 11):
        if abs(s * d - round(s * d)) < 1e-3 and round(s * d) >= 1:
            n = round(s * d)
            return "1" if n == d else f"{n}/{d}"
    return f"{s:.3g}"


def _smooth(y: np.ndarray, w: int) -> np.ndarray:
    if w <= 1 or y.size < w:
        return y
    k = np.ones(w) / w
    return np.convolve(np.nan_to_num(y), k, mode="valid")


def _mean_curves(runs: list[RunData], col: str) -> np.ndarray:
    T = min(r.history[col].size for r in runs)
    return np.nanmean(np.stack([r.history[col][:T] for r in runs]), axis=0)


def stage_starts(r: RunData) -> list[int]:
    """The generations at which a staged run entered its next stage (docs/model.md §7.4); empty
    for a run without stages (its history has no ``stage`` column, or one stage throughout)."""
    return [int(row["generation"]) for prev, row in zip(r.rows, r.rows[1:], strict=False)
            if row.get("stage", "") != prev.get("stage", "")]


def _mark_stages(ax: Any, runs: list[RunData], x_of: Callable[[RunData, int], float] = lambda _r, g: g) -> None:
    """Dotted vertical lines where the runs' stages switch (one legend entry). Runs whose rule is
    a success rate switch at different generations: each run's switches are drawn, fainter."""
    switches = {(x_of(r, g)) for r in runs for g in stage_starts(r)}
    shared = len({tuple(stage_starts(r)) for r in runs}) == 1
    for k, x in enumerate(sorted(switches)):
        ax.axvline(x, color="0.35", ls=":", lw=1.0, alpha=0.9 if shared else 0.45,
                   label=("stage switch" if shared else "stage switch (per run)") if k == 0 else None)


def _fig8(arch: int, runs: list[RunData]) -> None:
    epochs = runs[0].exp.epochs
    curves = [(runs, col, style, label) for col, label, style in (
        ("best_successes", "success, best team", "-"),
        ("mean_successes", "success, average team", "--"),
        ("best_half_successes", "half-success, best team", "-"),
        ("mean_half_successes", "half-success, average team", "--"))]
    return _success_curves(curves, epochs, f"% of the {epochs} epochs per generation",
                    f"team scenario, architecture {arch}, {len(runs)} seeds")


def _fitness_label(exp: Experiment) -> str:
    """What the fitness adds up (docs/model.md section 6): equation 1, or equation 2 for teams."""
    sc = exp.scenario
    if "half_success_bonus" in type(sc).model_fields:  # equation 2
        return (f"fitness: distance gained (GU) + {sc.half_success_bonus:g} x half-successes "
                f"+ {sc.success_bonus:g} x successes")
    return f"fitness: distance gained (GU) + {sc.success_bonus:g} x successes"


def _fitness_fig(group: str, arch: int, runs: list[RunData]) -> None:
    fig, ax = _figure(7.0, 4.0)
    for r in sorted(runs, key=lambda r: r.params["seed"]):
        ax.plot(r.history["generation"], r.history["best_fitness"], lw=0.8, alpha=0.8,
                label=f"seed {r.params['seed']} best")
    T = min(r.history["generation"].size for r in runs)
    ax.plot(np.arange(T), _mean_curves(runs, "mean_fitness"), "k--", lw=1.2, label="population mean (avg of seeds)")
    _mark_stages(ax, runs)
    ax.set_xlabel("generation")
    ax.set_ylabel(_fitness_label(runs[0].exp), fontsize=9)
    ax.set_title(f"{group}, architecture {arch}: fitness per run", fontsize=10)
    if len(runs) <= 12:
        ax.legend(fontsize=7, ncol=2)
    return fig


# ----------------------------------------------------------------------------- optimisers


OPTIMISER_COLUMNS = ["task", "architecture", "optimizer", "hyperparameters", "seeds", "population",
                     "epochs", "generations", "episodes", "success_avg", "success_sd", "success_min",
                     "success_max", "seeds_reaching_80", "episodes_to_80_avg"]
_OPTIMIZER_FIELDS = {"optimizer", *(f for c in OPTIMIZERS.values() for f in c.model_fields)}
_OPTIMIZER_LABELS = {name: c.label for name, c in OPTIMIZERS.items()}


def optimizer_label(r: RunData) -> str:
    """The run's optimiser, with any optimiser hyperparameter its grid varies: ``CMA-ES``, ``GA pop50``."""
    name = r.exp.optimizer.name
    extra = [axis_token(k, v) for k, v in r.params.items() if k in _OPTIMIZER_FIELDS and k != "optimizer"]
    return " ".join([_OPTIMIZER_LABELS.get(name, name), *extra])


def _optimizer_order(label: str) -> tuple[int, str]:
    """GA, CMA-ES, OpenAI-ES, then any other, each with its variants in name order."""
    order = list(_OPTIMIZER_LABELS.values())
    head = label.split(" ", 1)[0]
    return (order.index(head) if head in order else len(order), label)


def task_of(r: RunData) -> str:
    """The run's task: its grid prefix and the grid parameters that are not the optimiser's."""
    extra = [axis_token(k, v) for k, v in r.params.items() if k not in _NOT_AXES and k not in _OPTIMIZER_FIELDS]
    return "-".join([str(r.params.get("group") or r.exp.scenario.kind), *extra])


def _hyperparameters(exp: Experiment) -> str:
    d = exp.optimizer.model_dump()
    d.pop("name", None)
    return " ".join(f"{k}={v}" for k, v in d.items())


def episodes_curve(r: RunData) -> tuple[np.ndarray, np.ndarray]:
    """(episodes evaluated by the end of each generation, champion validation success so far).

    Episodes are the evolution's: population x epochs per generation (the validation epochs are
    not counted). The champion's success is carried forward between validations (0 before the first).
    """
    g = r.history["generation"].astype(float)
    x = (g + 1) * r.exp.population * r.exp.epochs
    y = np.array([float(row.get("champion_success_rate") or "nan") for row in r.rows]) if r.rows else \
        np.full(g.size, np.nan)
    y = np.maximum.accumulate(np.nan_to_num(y, nan=0.0))  # the champion's rate never decreases
    return x, y


def optimiser_study(runs: list[RunData]) -> bool:
    """Whether the study compares optimisers (more than one optimiser among its runs)."""
    return len({optimizer_label(r) for r in runs}) > 1


def optimiser_rows(runs: list[RunData]) -> list[dict[str, Any]]:
    """One row per task, architecture and optimiser: the champions' validation success over seeds,
    the episodes each run evaluated, and how many seeds reached 80% (and at how many episodes)."""
    by: dict[tuple[str, int, str], list[RunData]] = {}
    for r in runs:
        by.setdefault((task_of(r), r.arch, optimizer_label(r)), []).append(r)
    rows = []
    def order(kv: tuple[tuple[str, int, str], list[RunData]]) -> tuple:
        (task, arch, opt), rs = kv
        p = {k: v for k, v in rs[0].params.items() if k not in _OPTIMIZER_FIELDS}
        return (p.get("scenario", ""), str(p.get("group", "")),
                tuple(f"{float(v):020.6f}" if isinstance(v, (int, float)) else str(v)
                      for k, v in p.items() if k not in _NOT_AXES), task, arch, _optimizer_order(opt))

    for (task, arch, opt), rs in sorted(by.items(), key=order):
        succ = _stats([r.success for r in rs])
        reach = []
        for r in rs:
            x, y = episodes_curve(r)
            hit = np.flatnonzero(y >= 0.8)
            if hit.size:
                reach.append(float(x[hit[0]]))
        eps = sorted({int(episodes_curve(r)[0][-1]) for r in rs})
        gens = sorted({int(r.history["generation"].size) for r in rs})
        rows.append({
            "task": task, "architecture": arch, "optimizer": opt, "hyperparameters": _hyperparameters(rs[0].exp),
            "seeds": len(rs), "population": rs[0].exp.population, "epochs": rs[0].exp.epochs,
            "generations": "/".join(map(str, gens)), "episodes": "/".join(map(str, eps)),
            "success_avg": succ["avg"], "success_sd": succ["sd"], "success_min": float(min(r.success for r in rs)),
            "success_max": succ["max"], "seeds_reaching_80": len(reach),
            "episodes_to_80_avg": float(np.mean(reach)) if reach else math.nan,
        })
    return rows


def _optimiser_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, OPTIMISER_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _optimiser_md(rows: list[dict[str, Any]]) -> str:
    """Per task, one row per architecture and one column per optimiser: mean ± std (seeds) success."""
    opts = sorted({r["optimizer"] for r in rows}, key=_optimizer_order)
    lines = ["Champion validation success, mean ± sample std over seeds (number of seeds), per task, "
             "architecture and optimiser; in brackets the episodes evaluated per run (population x "
             "epochs x generations, validation not counted). `optimisers.csv` has min, max and the "
             "episodes to reach 80%.", ""]
    for opt in opts:
        one = next(r for r in rows if r["optimizer"] == opt)
        lines.append(f"- **{md_text(opt)}**: {md_text(one['hyperparameters'])}")
    lines.append("")
    tasks = list(dict.fromkeys(r["task"] for r in rows))
    for task in tasks:
        trows = [r for r in rows if r["task"] == task]
        lines += [f"### {md_text(task)}", "", "| arch | " + " | ".join(map(md_text, opts)) + " |",
                  "|---:|" + "---:|" * len(opts)]
        for arch in sorted({r["architecture"] for r in trows}):
            cells = []
            for opt in opts:
                r = next((r for r in trows if r["architecture"] == arch and r["optimizer"] == opt), None)
                cells.append("" if r is None else f"{100 * r['success_avg']:.1f} ± {100 * r['success_sd']:.1f} "
                             f"({r['seeds']}) [{r['episodes']}]")
            lines.append(f"| {arch} | " + " | ".join(cells) + " |")
        means = []
        for opt in opts:
            rs = [r["success_avg"] for r in trows if r["optimizer"] == opt]
            means.append(f"**{100 * float(np.mean(rs)):.1f}**" if rs else "")
        if len({r["architecture"] for r in trows}) > 1:
            lines.append("| mean | " + " | ".join(means) + " |")
        lines.append("")
    return "\n".join(lines) + "\n"


def _fig_optimisers(task: str, runs: list[RunData]) -> Any:
    """Success against episodes evaluated, one panel per architecture, one line per optimiser:
    the mean over seeds of the champion's validation success, the band min to max over seeds."""
    from matplotlib.figure import Figure

    archs = sorted({r.arch for r in runs})
    opts = sorted({optimizer_label(r) for r in runs}, key=_optimizer_order)
    ncol = min(6, len(archs))
    nrow = math.ceil(len(archs) / ncol)
    fig = Figure(figsize=(2.6 * ncol + 1.5, 2.2 * nrow + 1.0), layout="constrained")
    axes = fig.subplots(nrow, ncol, squeeze=False, sharex=True, sharey=True)
    for k, arch in enumerate(archs):
        ax = axes[k // ncol][k % ncol]
        for i, opt in enumerate(opts):
            rs = [r for r in runs if r.arch == arch and optimizer_label(r) == opt]
            if not rs:
                continue
            curves = [episodes_curve(r) for r in rs]
            T = min(c[0].size for c in curves)
            x = curves[0][0][:T]
            ys = np.stack([c[1][:T] for c in curves]) * 100
            ax.plot(x, ys.mean(axis=0), color=f"C{i}", lw=1.3, label=f"{opt} ({len(rs)} seeds)" if k == 0 else None)
            if len(rs) > 1:
                ax.fill_between(x, ys.min(axis=0), ys.max(axis=0), color=f"C{i}", alpha=0.15, lw=0)
            _mark_stages(ax, rs, lambda r, g: g * r.exp.population * r.exp.epochs)
        ax.set_title(f"arch {arch} ({arch_factors(arch).replace(chr(10), ' ')})", fontsize=8)
        ax.set_ylim(0, 105)
        ax.tick_params(labelsize=7)
    for k in range(len(archs), nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    fig.supxlabel("episodes evaluated (population x epochs x generations; validation not counted)", fontsize=8)
    fig.supylabel("champion validation success (%)", fontsize=8)
    fig.suptitle(f"{task}: success against episodes evaluated\n(line: mean over seeds, band: min to max "
                 "over seeds)", fontsize=9)
    fig.legend(fontsize=8, loc="outside right upper", frameon=False)
    return fig


# ----------------------------------------------------------------------------- the report


def _markdown(study_dir: Path, rows, figures: list[str], runs: list[RunData], missing,
              claims_md: str = "", optimisers_md: str = "") -> str:
    title = study_dir.name
    if (study_dir / MANIFEST).exists():
        title = load_manifest(study_dir).get("study", title)
    val = sorted({r.exp.validation_epochs for r in runs})
    parts = [f"# Study {md_text(title)}: report\n",
             f"{len(runs)} finished runs used" + (f", {len(missing)} left out (listed below)" if missing else "") + ".\n",
             "## Table II\n",
             "Per group and architecture, over the finished seeds. **Fitness** is each run's best generation "
             "fitness in its history (max of `best_fitness`, equation 1 or 2 on that generation's epochs), "
             "then averaged or maxed over seeds. **Success** is the champion's success rate on the run's fixed "
             f"validation set ({', '.join(map(str, val))} epochs; docs/model.md §8). **SE (std/n)** is the paper's standard "
             "error: the sample standard deviation over seeds divided by the number of seeds (Fig. 4); "
             "`table2.csv` also has the usual std/sqrt(n) as `success_se`.\n",
             _table_md(rows), "\n## Figures\n"]
    parts += [f"![{md_text(f)}]({md_link(f)})\n" for f in figures]
    if optimisers_md:
        parts.append("\n## Optimisers\n")
        parts.append(optimisers_md)
    if claims_md:
        parts.append("\n" + claims_md.strip() + "\n")
    parts.append("\n## Throughput\n")
    parts.append("Measured on this study's runs (wall time per run from its history, one single-threaded "
                 "worker per run; `late` = the second half of each run). `mav report DIR --estimate STUDY.toml "
                 "--workers N` extrapolates another study's wall time from these rates.\n")
    parts.append("| scenario | arch | runs | gens/run | gens/s | late gens/s | s/run | Magent-steps/s |")
    parts.append("|---|---|---|---|---|---|---|---|")
    for t in throughput_rows(runs):
        parts.append(f"| {md_text(t['scenario'])} | {t['architecture']} | {t['runs']} | {t['generations_per_run']:.0f} | "
                     f"{t['generations_per_s']:.1f} | {t['late_generations_per_s']:.1f} | {t['wall_s_per_run']:.1f} | "
                     f"{t['agent_steps_per_s'] / 1e6:.2f} |")
    parts.append("")
    if missing:
        parts.append("\n## Runs left out\n")
        parts += [f"- {md_text(n)}: {md_text(why)}" for n, why in missing]
        parts.append("")
    return "\n".join(parts)


LISTING = ".mav-report.json"
"""In ``report/``: the files that report wrote, so that the next report replaces only those."""
_OWNER = ".owner.json"
"""In a report's temporary folder while it is written: the writing process (``lock_record``)."""
_OWN_NAMES = re.compile(r"(report\.md|table2\.(md|csv)|throughput\.csv|history_long\.csv|claims\.csv"
                        r"|readings\.(md|csv)|optimisers\.(md|csv)|fig[^/]*\.(png|pdf|svg)"
                        r"|(fitness|optimisers)/[^/]+\.(png|pdf|svg))")
"""Names a report of a mav without ``LISTING`` wrote (0.2 and earlier)."""


def _not_written_by_mav(report: Path) -> list[str]:
    """The files in an existing ``report/`` that no mav report wrote (its listing, else its names)."""
    try:
        listed = set(json.loads((report / LISTING).read_text(encoding="utf-8"))["files"])
        own = lambda rel: rel in listed  # noqa: E731
    except (OSError, ValueError, KeyError, TypeError):
        own = _OWN_NAMES.fullmatch
    others = []
    for p in sorted(report.rglob("*")):
        rel = p.relative_to(report).as_posix()
        if p.is_dir() and not p.is_symlink():  # its files are listed on their own; an empty one is the user's
            if rel not in ("fitness", "optimisers") and not any(p.iterdir()):
                others.append(rel + "/")
        elif rel != LISTING and not own(rel):
            others.append(rel)
    return others


def _remove_stale_temporaries(study_dir: Path) -> None:
    """Remove the temporary folders of reports killed while writing (``.report-XXXXXXXX.tmp``, and
    the ``.old`` report a kill between the two renames left): those whose process is gone. A folder
    without an owner file (an earlier mav wrote it) counts as stale after an hour."""
    for d in study_dir.glob(f".{REPORT}-*"):
        if not (_TEMP_NAME.fullmatch(d.name) and d.is_dir() and not d.is_symlink()):
            continue
        try:
            doc = json.loads((d / _OWNER).read_text(encoding="utf-8"))
            alive = (doc.get("host") != socket.gethostname() or doc.get("pid") == os.getpid()
                     or lock_owner_alive(doc, int(doc["pid"])) is not None)
        except (OSError, ValueError, KeyError, TypeError):
            alive = time.time() - _mtime(d) < 3600
        if not alive:
            shutil.rmtree(d, ignore_errors=True)


_TEMP_NAME = re.compile(rf"\.{REPORT}-[0-9a-f]{{8}}\.(tmp|old)")


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0


def build_report(study_dir: Path | str, *, fmt: str = "png", dpi: int = 200,
                 claims_file: Path | str | None = None) -> Report:
    """Write ``study_dir/report/`` (tables, figures, long CSV, report.md) from the finished runs.

    Built in a temporary folder beside ``report/`` and renamed into place; a failure to write
    (full or read-only disk) is one MavError line and leaves the old report as it was.
    """
    study_dir = Path(study_dir)
    if fmt not in FORMATS:
        raise MavError(f"unknown figure format {fmt!r}: choose {', '.join(FORMATS)}")
    if not DPI_RANGE[0] <= dpi <= DPI_RANGE[1]:
        raise MavError(f"--dpi {dpi}: choose {DPI_RANGE[0]} to {DPI_RANGE[1]}")
    runs, missing = load_runs(study_dir)
    if not runs:
        why = f" ({missing[0][0]}: {missing[0][1]})" if missing else ""
        raise MavError(f"{study_dir}: no finished runs to report on{why}")
    final = study_dir / REPORT
    if final.is_symlink() or (final.exists() and not (final.is_dir() and (final / "report.md").is_file())):
        raise MavError(f"{final} exists and is not a report folder written by mav report: move it away")
    if final.exists():
        others = _not_written_by_mav(final)
        if others:
            raise MavError(f"{final} holds files mav report did not write ({', '.join(others[:3])}"
                           f"{', ...' if len(others) > 3 else ''}): a report replaces only its own files; "
                           f"move them out of {final}")
    _remove_stale_temporaries(study_dir)
    tmp = study_dir / f".{REPORT}-{uuid.uuid4().hex[:8]}.tmp"
    try:
        tmp.mkdir()
    except OSError as e:
        raise write_error(final, e) from None
    try:
        os.chmod(tmp, 0o777 & ~current_umask())
        atomic_write_text(tmp / _OWNER, json.dumps(lock_record()))  # so a later report can tell it is stale
        with long_wait(f"writing the report of {len(runs)} runs: tables, the claims checked, figures"):
            files = _write_all(tmp, study_dir, runs, missing, fmt, dpi, claims_file)
        (tmp / _OWNER).unlink()
        atomic_write_text(tmp / LISTING, json.dumps({"format": "mav-report", "files": sorted(files)}, indent=1) + "\n")
        old = None
        if final.exists():
            old = study_dir / f".{REPORT}-{uuid.uuid4().hex[:8]}.old"
            os.replace(final, old)
        try:
            os.replace(tmp, final)
        except OSError:
            if old is not None:
                os.replace(old, final)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise write_error(final, e) from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return Report(final, files, len(runs), missing)


def _write_all(tmp: Path, study_dir: Path, runs: list[RunData], missing, fmt: str, dpi: int,
               claims_file: Path | str | None = None) -> list[str]:
    rows = table_rows(runs)
    atomic_write_text(tmp / "table2.csv", _table_csv(rows))
    atomic_write_text(tmp / "table2.md", _table_md(rows))
    buf = io.StringIO()
    w = csv.DictWriter(buf, THROUGHPUT_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(throughput_rows(runs))
    atomic_write_text(tmp / "throughput.csv", buf.getvalue())
    atomic_write_text(tmp / LONG_CSV, long_history_csv(runs))
    figures: list[str] = []

    def save(fig: Any, name: str) -> None:
        _save(fig, tmp / name, fmt, dpi)
        figures.append(name)

    groups: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    for group, grows in groups.items():
        save(_fig4(group, grows), f"fig4_success_{group}.{fmt}")
        plain = [r for r in grows if not Architecture.from_number(r["architecture"]).memory]
        if plain and len(plain) < len(grows):  # the paper's Fig. 4 shows the memoryless ones
            save(_fig4(f"{group}, without memory", plain), f"fig4_success_{group}_memoryless.{fmt}")
    by_arch: dict[tuple[str, int], list[RunData]] = {}
    for r in runs:
        by_arch.setdefault((r.exp.scenario.kind, r.arch), []).append(r)
    for (kind, arch), rs in sorted(by_arch.items()):
        kind_figures = SCENARIOS[kind].report_figures  # the kind's own figures (mav.shared.scenarios)
        if "success_vs_speed" in kind_figures:
            save(_fig5_6(arch, rs), f"fig5_6_success_vs_speed_arch{arch:02d}.{fmt}")
            save(_fig5_6_generations(arch, rs), f"fig5_6_success_over_generations_arch{arch:02d}.{fmt}")
        if "team" in kind_figures:
            save(_fig8(arch, rs), f"fig8_team_arch{arch:02d}.{fmt}")
        in_city = [r for r in rs if _city_density(r) is not None]
        if len({_city_density(r) for r in in_city}) > 1:
            save(_fig_city(arch, in_city), f"fig_city_success_vs_density_arch{arch:02d}.{fmt}")
    make_dirs(tmp / "fitness")
    by_group_arch: dict[tuple[str, int], list[RunData]] = {}
    for r in runs:
        by_group_arch.setdefault((r.group, r.arch), []).append(r)
    for (group, arch), rs in sorted(by_group_arch.items()):
        save(_fitness_fig(group, arch, rs), f"fitness/{group}-arch{arch:02d}.{fmt}")
    extra: list[str] = []
    optimisers_md = ""
    if optimiser_study(runs):
        orows = optimiser_rows(runs)
        atomic_write_text(tmp / "optimisers.csv", _optimiser_csv(orows))
        optimisers_md = _optimiser_md(orows)
        atomic_write_text(tmp / "optimisers.md", optimisers_md)
        extra = ["optimisers.csv", "optimisers.md"]
        make_dirs(tmp / "optimisers")
        by_task: dict[str, list[RunData]] = {}
        for r in runs:
            by_task.setdefault(task_of(r), []).append(r)
        for task, rs in by_task.items():
            save(_fig_optimisers(task, rs), f"optimisers/{task}.{fmt}")
    from mav.studies.claims import claims_sections, reading_study, readings_csv, readings_markdown

    results, claims_csv, claims_md = claims_sections(runs, claims_file=claims_file)
    atomic_write_text(tmp / "claims.csv", claims_csv)
    if reading_study(results):  # the claims per reading, side by side (docs/model.md §10.8)
        atomic_write_text(tmp / "readings.csv", readings_csv(results))
        readings_md = readings_markdown(results)
        atomic_write_text(tmp / "readings.md", readings_md)
        claims_md = readings_md.strip() + "\n\n" + claims_md
        extra += ["readings.csv", "readings.md"]
    atomic_write_text(tmp / "report.md", _markdown(study_dir, rows, figures, runs, missing, claims_md,
                                                             optimisers_md))
    return ["table2.csv", "table2.md", "throughput.csv", LONG_CSV, "claims.csv", *extra, *figures, "report.md"]
