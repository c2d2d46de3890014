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
- ``transfer.md``, ``transfer.csv``, ``transfer_runs.csv`` and ``fig_transfer_<task>.png``: for a
  study with a ``[transfer]`` table, each champion flown in the 6-DoF flight model beside the
  kinematic one (``mav.studies.report_transfer``, docs/model.md §13.7).
- ``report.md``: all of the above, with the notes and the runs that did not finish.

Figures are PNG (``dpi``), PDF or SVG (``fmt``).
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import socket
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mav.evolver.run import lock_owner_alive, lock_record
from mav.shared.config import SCENARIOS, Architecture
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text, current_umask, make_dirs, write_error
from mav.shared.waits import long_wait
from mav.studies.markdown import md_link, md_text
from mav.studies.report_figures import (  # noqa: F401  (stage_starts, arch_factors: re-exported)
    _city_density,
    _fig4,
    _fig5_6,
    _fig5_6_generations,
    _fig8,
    _fig_city,
    _fitness_fig,
    _save,
    arch_factors,
    stage_starts,
)
from mav.studies.report_optimisers import (  # noqa: F401  (re-exported)
    OPTIMISER_COLUMNS,
    _fig_optimisers,
    _optimiser_csv,
    _optimiser_md,
    episodes_curve,
    optimiser_rows,
    optimiser_study,
    optimizer_label,
    task_of,
)
from mav.studies.report_runs import RunData, load_runs
from mav.studies.report_tables import (  # noqa: F401  (re-exported)
    LONG_CSV,
    LONG_KEYS,
    TABLE_COLUMNS,
    THROUGHPUT_COLUMNS,
    _table_csv,
    _table_md,
    estimate_wall_time,
    long_history_csv,
    table_rows,
    throughput_rows,
    worst_case_agent_steps_per_generation,
)
from mav.studies.report_transfer import write_transfer
from mav.studies.study import TransferSettings, study_transfer
from mav.studies.sweep import MANIFEST, STUDY_COPY, load_manifest

FORMATS = ("png", "pdf", "svg")
DPI_RANGE = (50, 1200)
REPORT = "report"


@dataclass
class Report:
    """What ``build_report`` wrote."""

    out_dir: Path
    files: list[str]
    runs_used: int
    runs_missing: list[tuple[str, str]]


# ----------------------------------------------------------------------------- the report


def _markdown(study_dir: Path, rows, figures: list[str], runs: list[RunData], missing,
              claims_md: str = "", optimisers_md: str = "", transfer_md: str = "") -> str:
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
    if transfer_md:
        parts.append("\n" + transfer_md)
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
    transfer = study_transfer(study_dir / STUDY_COPY)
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
        flights = ", the champions flown in 6-DoF" if transfer is not None else ""
        with long_wait(f"writing the report of {len(runs)} runs: tables, the claims checked, figures{flights}"):
            files = _write_all(tmp, study_dir, runs, missing, fmt, dpi, claims_file, transfer)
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
               claims_file: Path | str | None = None, transfer: TransferSettings | None = None) -> list[str]:
    """Write every file of the report into ``tmp``; returns their names, relative to it."""
    figures: list[str] = []

    def save(fig: Any, name: str) -> None:
        _save(fig, tmp / name, fmt, dpi)
        figures.append(name)

    rows = _write_tables(tmp, runs)
    _write_figures(save, rows, runs, fmt)
    make_dirs(tmp / "fitness")
    by_group_arch: dict[tuple[str, int], list[RunData]] = {}
    for r in runs:
        by_group_arch.setdefault((r.group, r.arch), []).append(r)
    for (group, arch), rs in sorted(by_group_arch.items()):
        save(_fitness_fig(group, arch, rs), f"fitness/{group}-arch{arch:02d}.{fmt}")
    extra, optimisers_md = _write_optimisers(tmp, runs, save, fmt)
    transfer_files, transfer_md = write_transfer(tmp, study_dir, runs, transfer, fmt, dpi)
    claims_files, claims_md = _write_claims(tmp, runs, claims_file)
    atomic_write_text(tmp / "report.md", _markdown(study_dir, rows, figures, runs, missing, claims_md,
                                                   optimisers_md, transfer_md))
    return ["table2.csv", "table2.md", "throughput.csv", LONG_CSV, "claims.csv", *extra, *transfer_files,
            *claims_files, *figures, "report.md"]


def _write_tables(tmp: Path, runs: list[RunData]) -> list[dict[str, Any]]:
    """Table II (csv and md), the throughput and the long history; returns Table II's rows."""
    rows = table_rows(runs)
    atomic_write_text(tmp / "table2.csv", _table_csv(rows))
    atomic_write_text(tmp / "table2.md", _table_md(rows))
    buf = io.StringIO()
    w = csv.DictWriter(buf, THROUGHPUT_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(throughput_rows(runs))
    atomic_write_text(tmp / "throughput.csv", buf.getvalue())
    atomic_write_text(tmp / LONG_CSV, long_history_csv(runs))
    return rows


def _write_figures(save: Callable[[Any, str], None], rows: list[dict[str, Any]], runs: list[RunData],
                   fmt: str) -> None:
    """Fig. 4 per group, and each scenario kind's own figures per architecture (mav.shared.scenarios)."""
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
        kind_figures = SCENARIOS[kind].report_figures
        if "success_vs_speed" in kind_figures:
            save(_fig5_6(arch, rs), f"fig5_6_success_vs_speed_arch{arch:02d}.{fmt}")
            save(_fig5_6_generations(arch, rs), f"fig5_6_success_over_generations_arch{arch:02d}.{fmt}")
        if "team" in kind_figures:
            save(_fig8(arch, rs), f"fig8_team_arch{arch:02d}.{fmt}")
        in_city = [r for r in rs if _city_density(r) is not None]
        if len({_city_density(r) for r in in_city}) > 1:
            save(_fig_city(arch, in_city), f"fig_city_success_vs_density_arch{arch:02d}.{fmt}")


def _write_optimisers(tmp: Path, runs: list[RunData], save: Callable[[Any, str], None],
                      fmt: str) -> tuple[list[str], str]:
    """For a study of optimisers: their table (csv and md) and a figure per task; (files, markdown)."""
    if not optimiser_study(runs):
        return [], ""
    orows = optimiser_rows(runs)
    atomic_write_text(tmp / "optimisers.csv", _optimiser_csv(orows))
    optimisers_md = _optimiser_md(orows)
    atomic_write_text(tmp / "optimisers.md", optimisers_md)
    make_dirs(tmp / "optimisers")
    by_task: dict[str, list[RunData]] = {}
    for r in runs:
        by_task.setdefault(task_of(r), []).append(r)
    for task, rs in by_task.items():
        save(_fig_optimisers(task, rs), f"optimisers/{task}.{fmt}")
    return ["optimisers.csv", "optimisers.md"], optimisers_md


def _write_claims(tmp: Path, runs: list[RunData], claims_file: Path | str | None) -> tuple[list[str], str]:
    """claims.csv, and with reading axes the claims per reading side by side (docs/model.md §10.8);
    (the files beside claims.csv, the markdown)."""
    from mav.studies.claims import claims_sections, reading_study, readings_csv, readings_markdown

    results, claims_csv, claims_md = claims_sections(runs, claims_file=claims_file)
    atomic_write_text(tmp / "claims.csv", claims_csv)
    if not reading_study(results):
        return [], claims_md
    atomic_write_text(tmp / "readings.csv", readings_csv(results))
    readings_md = readings_markdown(results)
    atomic_write_text(tmp / "readings.md", readings_md)
    return ["readings.csv", "readings.md"], readings_md.strip() + "\n\n" + claims_md
