"""`mav report`'s Transfer section: each run's champion flown in the kinematic and the 6-DoF flight
model on the same fresh epochs, with mav transfer's own functions (docs/model.md §13.7).

For a study whose file has a ``[transfer]`` table (``TransferSettings``, read from the study
directory's copy ``study.toml``): every finished run's champion is flown as ``mav transfer RUN
--epochs N --seed S`` flies it (its default units, airframe, mapping and frames), the 6-DoF epochs
in mav transfer's worker processes. Each run's result is cached in ``<run>/transfer.json``
(atomically), keyed by the champion (its genome and experiment) and everything the flight depends
on (the epochs, the seed, the plan, mav's version): a second report flies nothing, a changed
champion or setting is flown again, and so is a cache file that does not read back. A scenario
mav transfer refuses (a city) is a row that says so.

The tables: per task (the grid's name or scenario), setting (the grid's axes and readings, as the
run names and the Readings columns name them; ``default`` without) and architecture, the mean over
seeds of both successes and their ratio, with the seeds' standard deviation and the pooled Wilson
95% interval; and per run, both successes (k/n), the ratio and McNemar's exact p.
"""

from __future__ import annotations

import hashlib
import json
import math
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mav.shared.errors import MavError, one_line
from mav.shared.files import MAX_RUN_FILE_BYTES, atomic_write_text, read_regular_text
from mav.shared.individual import Individual
from mav.shared.rundir import TRANSFER
from mav.shared.rundir.config import config_digest
from mav.shared.stats import wilson_interval
from mav.shared.version import __version__
from mav.shared.waits import long_wait
from mav.studies.claims_spec import DEFAULT_READING, reading_label
from mav.studies.markdown import md_link, md_text
from mav.studies.report_figures import _figure, _save, arch_factors
from mav.studies.report_runs import _NOT_AXES, RunData, _stats
from mav.studies.report_tables import rows_csv
from mav.studies.study import TransferSettings

CACHE_FORMAT = "mav-report-transfer"
COLUMNS = ["task", "setting", "architecture", "seeds", "epochs", "kinematic_mean", "kinematic_sd",
           "kinematic_ci_low", "kinematic_ci_high", "six_dof_mean", "six_dof_sd", "six_dof_ci_low",
           "six_dof_ci_high", "ratio", "ratio_sd", "refused"]
RUN_COLUMNS = ["run", "task", "setting", "architecture", "seed", "epochs", "kinematic_successes",
               "six_dof_successes", "ratio", "mcnemar_p", "refused"]


@dataclass(frozen=True)
class Flown:
    """One champion in both models: successes of ``epochs`` in each, McNemar's exact p; or why
    mav transfer refuses it (``refused``, the other fields 0)."""

    epochs: int = 0
    kinematic: int = 0
    six_dof: int = 0
    mcnemar_p: float = 1.0
    refused: str | None = None

    @property
    def ratio(self) -> float | None:
        """6-DoF successes over kinematic successes (None without a kinematic success)."""
        return self.six_dof / self.kinematic if self.kinematic else None


# ----------------------------------------------------------------------------- flying, and the cache


def fly_run(run_dir: Path, settings: TransferSettings) -> Flown:
    """A run's champion flown as ``mav transfer RUN --epochs N --seed S`` flies it, or its cached
    flight (``<run>/transfer.json``) when that was of this champion with these settings."""
    from mav.shared.evaluate import load_measured
    from mav.transfer import compare as C

    path, ind = load_measured(run_dir, settings.epochs)
    try:
        C.check_flyable(ind, path)
        plan = C.make_plan(ind, path)
    except MavError as e:  # the city (or a speed the airframe cannot fly): a row that says so
        return Flown(refused=one_line(e).removeprefix(f"{path}: "))
    key = cache_key(ind, plan, settings)
    cached = _read_cache(run_dir / TRANSFER, key)
    if cached is not None:
        return cached
    starts, _, seed = C.epoch_set(ind, epochs=settings.epochs, seed=settings.seed)
    C.preflight(plan, starts)
    jobs = min(settings.jobs or C.default_jobs(), starts.n_epochs)
    with long_wait(f"flying {run_dir.name} in 6-DoF ({starts.n_epochs} epochs, {jobs} jobs)"):
        report, _, _ = C.transfer(ind, plan, starts, jobs=jobs)
    result = {"scenario": ind.experiment.scenario.kind, "architecture": ind.experiment.architecture.number,
              "epoch_set": "fresh", "seed": seed, "epochs": starts.n_epochs, **report}
    atomic_write_text(run_dir / TRANSFER, json.dumps({"format": CACHE_FORMAT, "key": key, "result": result},
                                                     indent=1) + "\n")
    return _flown(result)


def cache_key(ind: Individual, plan: Any, settings: TransferSettings) -> dict[str, Any]:
    """What a run's 6-DoF flight depends on, as JSON: the champion (a digest of its genome and
    experiment), the epochs and seed, the plan but its file's path (units, airframe, mapping,
    frames) and mav's version. The workers (``jobs``) are not in it: they change no result."""
    champion = json.dumps({"genome": [float(g) for g in ind.genome], "experiment": config_digest(ind.experiment)})
    key = {"champion_sha256": hashlib.sha256(champion.encode()).hexdigest(), "epochs": settings.epochs,
           "seed": settings.seed, "plan": plan.model_dump(mode="json", exclude={"file"}), "mav": __version__}
    return json.loads(json.dumps(key))  # as it reads back from the file


def _read_cache(path: Path, key: dict[str, Any]) -> Flown | None:
    """The cached flight at ``path`` if it is of ``key``; None when absent, of another key, or not
    a cache file mav wrote (damaged, truncated, hand-edited): then the run is flown again."""
    try:
        doc = json.loads(read_regular_text(path, MAX_RUN_FILE_BYTES))  # never a FIFO's wait
        if doc["format"] != CACHE_FORMAT or doc["key"] != key:
            return None
        return _flown(doc["result"])
    except (MavError, OSError, ValueError, KeyError, TypeError):  # UnicodeDecodeError is a ValueError
        return None


def _flown(result: dict[str, Any]) -> Flown:
    """The figures the tables need, from ``mav transfer --json``'s fields; a ValueError unless they
    are counts within the epochs and a probability."""
    n, k, s = result["epochs"], result["kinematic"]["successes"], result["six_dof"]["successes"]
    p = result["paired"]["mcnemar_p"]
    if not (all(type(v) is int for v in (n, k, s)) and 0 <= k <= n and 0 <= s <= n and n > 0
            and type(p) in (int, float) and 0 <= p <= 1):
        raise ValueError("not a transfer result")
    return Flown(epochs=n, kinematic=k, six_dof=s, mcnemar_p=float(p))


# ----------------------------------------------------------------------------- the tables


def task_of(r: RunData) -> str:
    """The run's grid name, or its scenario (its group without the axes)."""
    return str(r.params.get("group") or r.group)


def setting_of(r: RunData) -> str:
    """The run's setting: its grid axes but architecture and seed, and its readings that are not
    the defaults (docs/model.md §10.8), as ``k=v`` words, then ``perturbed`` when it was evolved
    with perturbations (docs/model.md §14); ``default`` when none."""
    tokens = {k: v for k, v in r.params.items() if k not in _NOT_AXES}
    reading = reading_label(r.params, r.exp.scenario)
    if reading != DEFAULT_READING:
        tokens |= {k: v for k, v in (t.split("=", 1) for t in reading.split(" ")) if k not in tokens}
    words = [f"{k}={v}" for k, v in tokens.items()] + (["perturbed"] if getattr(r.exp.scenario, "perturbed", False)
                                                       else [])
    return " ".join(words) or DEFAULT_READING


def _cell_key(r: RunData) -> tuple[str, str, int]:
    return task_of(r), setting_of(r), r.arch


def _sort_key(cell: tuple[str, str, int]) -> tuple:
    task, setting, arch = cell
    return task, setting != DEFAULT_READING, setting, arch


def transfer_rows(flown: list[tuple[RunData, Flown]]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """(one row per task, setting and architecture over its seeds; one row per run), in task,
    setting (default first) and architecture order. Rates are fractions; the ratio is the mean
    6-DoF success over the mean kinematic success, its spread the seeds' standard deviation of
    their own ratios (of the seeds with a kinematic success)."""
    cells: dict[tuple[str, str, int], list[tuple[RunData, Flown]]] = {}
    for r, f in flown:
        cells.setdefault(_cell_key(r), []).append((r, f))
    rows, per_run = [], []
    for cell in sorted(cells, key=_sort_key):
        task, setting, arch = cell
        pairs = sorted(cells[cell], key=lambda rf: rf[0].name)
        per_run += [_run_row(r, f, task, setting) for r, f in pairs]
        rows.append(_cell_row(task, setting, arch, [f for _, f in pairs]))
    return rows, per_run


def _run_row(r: RunData, f: Flown, task: str, setting: str) -> dict[str, Any]:
    return {"run": r.name, "task": task, "setting": setting, "architecture": r.arch,
            "seed": r.params.get("seed", r.exp.seed), "epochs": f.epochs or None,
            "kinematic_successes": None if f.refused else f.kinematic,
            "six_dof_successes": None if f.refused else f.six_dof, "ratio": f.ratio,
            "mcnemar_p": None if f.refused else f.mcnemar_p, "refused": f.refused or ""}


def _cell_row(task: str, setting: str, arch: int, fs: list[Flown]) -> dict[str, Any]:
    row: dict[str, Any] = {"task": task, "setting": setting, "architecture": arch, "seeds": len(fs)}
    refused = sorted({f.refused for f in fs if f.refused})
    flown = [f for f in fs if not f.refused]
    if not flown:
        return {**row, "refused": refused[0]}
    n = sum(f.epochs for f in flown)
    for name, k in (("kinematic", [f.kinematic for f in flown]), ("six_dof", [f.six_dof for f in flown])):
        st = _stats([ki / f.epochs for ki, f in zip(k, flown, strict=True)])
        lo, hi = wilson_interval(sum(k), n)
        row |= {f"{name}_mean": st["avg"], f"{name}_sd": st["sd"], f"{name}_ci_low": lo, f"{name}_ci_high": hi}
    ratios = [f.ratio for f in flown if f.ratio is not None]
    row |= {"epochs": flown[0].epochs if len({f.epochs for f in flown}) == 1 else None,
            "ratio": row["six_dof_mean"] / row["kinematic_mean"] if row["kinematic_mean"] else None,
            "ratio_sd": _stats(ratios)["sd"] if ratios else None, "refused": "; ".join(refused)}
    return row


def _pct(row: dict[str, Any], name: str) -> str:
    return (f"{100 * row[f'{name}_mean']:.1f} ± {100 * row[f'{name}_sd']:.1f} "
            f"[{100 * row[f'{name}_ci_low']:.1f}-{100 * row[f'{name}_ci_high']:.1f}]")


def _num(v: float | None, fmt: str) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:{fmt}}"


def transfer_markdown(rows: list[dict[str, Any]], per_run: list[dict[str, Any]], settings: TransferSettings,
                      figures: list[str]) -> str:
    """The report's "Transfer" section: the two tables and the figures."""
    parts = ["## Transfer\n",
             f"Each run's champion flown on {settings.epochs} fresh epochs from seed {settings.seed} in the kinematic "
             "model and in the 6-DoF flight model (JSBSim, mav_wing behind the autopilot), as `mav transfer RUN "
             f"--epochs {settings.epochs} --seed {settings.seed}` flies it with its default units, mapping and frames "
             "(docs/model.md §13.7). Per task, setting and architecture, over the seeds: success in %, the mean "
             "over seeds ± the seeds' standard deviation, [the pooled Wilson 95% interval of all the seeds' "
             "epochs]; the ratio is the mean 6-DoF success over the mean kinematic success, ± the seeds' "
             "standard deviation of their own ratios. These epochs are not the validation set of Table II. "
             "`transfer.csv` has the rows in fractions, `transfer_runs.csv` one row per run.\n",
             "| task | setting | arch | seeds | kinematic (%) | 6-DoF (%) | ratio |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        head = f"| {md_text(r['task'])} | {md_text(r['setting'])} | {r['architecture']} | {r['seeds']} |"
        if "kinematic_mean" not in r:
            parts.append(f"{head} refused: {md_text(r['refused'])} | | |")
            continue
        parts.append(f"{head} {_pct(r, 'kinematic')} | {_pct(r, 'six_dof')} | {_num(r['ratio'], '.2f')} "
                     f"± {_num(r['ratio_sd'], '.2f')} |")
    parts.append("")
    parts += [f"![{md_text(f)}]({md_link(f)})\n" for f in figures]
    parts += ["### Transfer per run\n",
              "McNemar's exact p on the epochs that hit in one model only (docs/model.md §13.7).\n",
              "| run | kinematic | 6-DoF | ratio | McNemar p |", "|---|---:|---:|---:|---:|"]
    for r in per_run:
        if r["refused"]:
            parts.append(f"| {md_text(r['run'])} | refused: {md_text(r['refused'])} | | | |")
            continue
        parts.append(f"| {md_text(r['run'])} | {r['kinematic_successes']}/{r['epochs']} | "
                     f"{r['six_dof_successes']}/{r['epochs']} | {_num(r['ratio'], '.2f')} | {r['mcnemar_p']:.3g} |")
    return "\n".join(parts) + "\n"


# ----------------------------------------------------------------------------- the figure


def _fig_transfer(task: str, rows: list[dict[str, Any]], per_run: list[dict[str, Any]],
                  settings: TransferSettings) -> Any:
    """Kinematic beside 6-DoF success per architecture and setting: bars the mean over seeds with
    the pooled Wilson 95% interval, dots each seed."""
    fig, ax = _figure(max(5.5, 1.1 * len(rows) + 2), 4.4)
    for i, (name, label, color) in enumerate((("kinematic", "kinematic model", "#4c78a8"),
                                              ("six_dof", "6-DoF flight model (JSBSim)", "#f58518"))):
        x = [j + (i - 0.5) * 0.38 for j in range(len(rows))]
        mean = [100 * r[f"{name}_mean"] for r in rows]
        err = [[m - 100 * r[f"{name}_ci_low"] for m, r in zip(mean, rows, strict=True)],
               [100 * r[f"{name}_ci_high"] - m for m, r in zip(mean, rows, strict=True)]]
        ax.bar(x, mean, width=0.38, yerr=err, capsize=3, color=color, label=label)
        for xj, r in zip(x, rows, strict=True):
            seeds = [100 * p[f"{name}_successes"] / p["epochs"] for p in per_run
                     if (p["task"], p["setting"], p["architecture"]) == (r["task"], r["setting"], r["architecture"])]
            ax.plot([xj + 0.08] * len(seeds), seeds, "o", mfc="white", mec="black", ms=3.5, zorder=3,
                    label="each seed" if (i, xj) == (1, x[0]) else None)
    ax.set_xticks(range(len(rows)), [f"{r['architecture']} {arch_factors(r['architecture']).replace(chr(10), ' ')}"
                                     f"\n{textwrap.fill(r['setting'], 16)}" for r in rows], fontsize=7)
    ax.set_xlabel("architecture (factors as in Fig. 4) and setting", fontsize=8)
    ax.set_ylabel(f"success on {settings.epochs} fresh epochs (%)")
    ax.set_ylim(0, 105)
    seeds = ", ".join(map(str, sorted({r["seeds"] for r in rows})))
    ax.set_title(f"{task}: kinematic vs 6-DoF success (epochs from seed {settings.seed}; seeds: {seeds})\n"
                 "bars: mean over seeds; whiskers: pooled Wilson 95% interval", fontsize=9, pad=22)
    ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=3, frameon=False)
    return fig


# ----------------------------------------------------------------------------- the section


def write_transfer(tmp: Path, study_dir: Path, runs: list[RunData], settings: TransferSettings | None, fmt: str,
                   dpi: int) -> tuple[list[str], str]:
    """For a study with ``[transfer]``: every run flown (or its cache read), ``transfer.md``,
    ``transfer.csv``, ``transfer_runs.csv`` and a figure per task into ``tmp``; (files, markdown)."""
    if settings is None:
        return [], ""
    flown = [(r, fly_run(study_dir / r.name, settings)) for r in runs]
    rows, per_run = transfer_rows(flown)
    figures = []
    for task in dict.fromkeys(r["task"] for r in rows):
        trows = [r for r in rows if r["task"] == task and "kinematic_mean" in r]
        if trows:
            name = f"fig_transfer_{task}.{fmt}"
            _save(_fig_transfer(task, trows, per_run, settings), tmp / name, fmt, dpi)
            figures.append(name)
    md = transfer_markdown(rows, per_run, settings, figures)
    atomic_write_text(tmp / "transfer.csv", rows_csv(COLUMNS, rows))
    atomic_write_text(tmp / "transfer_runs.csv", rows_csv(RUN_COLUMNS, per_run))
    atomic_write_text(tmp / "transfer.md", md)
    return ["transfer.csv", "transfer_runs.csv", "transfer.md", *figures], md
