"""`mav report`'s figures: the paper's Figs. 4, 5-6 and 8, cities and fitness curves (mav.studies.report).

Each figure function returns a matplotlib Figure (Agg canvas, no pyplot state); the report saves it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mav.shared.config import Architecture, Experiment
from mav.shared.files import atomic_output
from mav.studies.report_runs import RunData, _stats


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

