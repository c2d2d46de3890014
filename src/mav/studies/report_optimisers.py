"""`mav report`'s optimiser study: success per task, architecture and optimiser, and success against
episodes evaluated (mav.studies.report), when a study's runs use more than one optimiser."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mav.shared.config import OPTIMIZERS, Experiment
from mav.studies.markdown import md_text
from mav.studies.report_figures import _mark_stages, arch_factors
from mav.studies.report_runs import _NOT_AXES, RunData, _stats
from mav.studies.report_tables import rows_csv
from mav.studies.sweep import axis_token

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
    return rows_csv(OPTIMISER_COLUMNS, rows)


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
    for task in dict.fromkeys(r["task"] for r in rows):
        lines += _task_table(task, [r for r in rows if r["task"] == task], opts)
    return "\n".join(lines) + "\n"


def _task_table(task: str, trows: list[dict[str, Any]], opts: list[str]) -> list[str]:
    """One task's lines of ``optimisers.md``: a row per architecture, a column per optimiser, and
    with several architectures the mean over them."""
    lines = [f"### {md_text(task)}", "", "| arch | " + " | ".join(map(md_text, opts)) + " |",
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
    return [*lines, ""]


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

