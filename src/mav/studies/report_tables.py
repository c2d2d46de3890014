"""`mav report`'s tables: Table II, the long history, the throughput and the wall-time estimate
(mav.studies.report)."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from mav.shared.config import Architecture, Experiment
from mav.studies.markdown import md_text
from mav.studies.report_runs import _NOT_AXES, RunData, _stats

LONG_CSV = "history_long.csv"
LONG_KEYS = ["run", "group", "scenario", "architecture", "seed"]
TABLE_COLUMNS = [
    "group", "scenario", "params", "architecture", "description", "seeds",
    "fitness_avg", "fitness_max", "champion_fitness_avg", "success_avg", "success_max",
    "success_sd", "success_se_paper", "success_se", "validation_epochs",
]
THROUGHPUT_COLUMNS = ["scenario", "architecture", "runs", "generations_per_run", "generations_per_s",
                      "late_generations_per_s", "wall_s_per_run", "agent_steps_per_s"]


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


def rows_csv(columns: list[str], rows: list[dict[str, Any]]) -> str:
    """A table's rows as CSV text, floats written in full (``repr``)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, columns, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def _table_csv(rows: list[dict[str, Any]]) -> str:
    return rows_csv(TABLE_COLUMNS, rows)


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

