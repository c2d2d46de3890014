"""The writers of a run: observers of the generation loop's ``GenerationRecord`` (docs/model.md §9).

Each only writes what a record says; none decides anything. ``evolve`` calls them in this order,
which matters for one reason: a checkpoint may only name rows and files already on disk, so the
``Checkpointer`` comes after ``History`` and ``ChampionFiles``.

- ``History``: one row of ``history.csv`` per generation (``rundir.history``);
- ``ChampionFiles``: ``bests/gen_NNNNNN.json`` for every validated generation, ``champion.json``;
- ``Checkpointer``: ``checkpoint.json`` by generations, by seconds, at a stage switch, a stop and the end;
- ``Heartbeat``: refreshes the run lock;
- ``ProgressReport``: ``Progress`` for a progress bar or a log (``on_progress``); ``progress_of``
  gives the same to any other observer (the Rerun fitness log, ``mav.evolver.rerun_log``).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mav.evolver.loop import GenerationRecord
from mav.evolver.optimizers import Optimizer
from mav.evolver.stages import stage_label
from mav.shared.config import Experiment
from mav.shared.individual import Individual, save_individual
from mav.shared.kernel import CRASHED
from mav.shared.rundir import RunDir
from mav.shared.rundir.checkpoint import write_checkpoint
from mav.shared.rundir.history import HISTORY_COLUMNS, HistoryRow, HistoryWriter
from mav.shared.rundir.history import columns as history_columns
from mav.shared.rundir.lock import RunLock


@dataclass
class Progress:
    """What the loop reports after each generation (for progress bars and logs)."""

    generation: int
    generations: int
    best_fitness: float
    best_successes: int
    champion_success_rate: float | None
    agent_steps: int
    kernel_s: float
    generation_s: float
    validated: bool
    mean_fitness: float = math.nan
    worst_fitness: float = math.nan
    validation_success_rate: float | None = None
    """The generation-best's validation success rate (None: not validated this generation)."""
    stage: int = 0
    """The stage this generation flew (0 .. stages - 1)."""
    stages: int = 1
    """Stages of the experiment, its own scenario included (1 without stages)."""
    stage_label: str = ""
    """The stage's label ("" without stages)."""


def history_row(r: GenerationRecord, columns: list[str]) -> HistoryRow:
    """The history's row for a generation (``rundir.history`` says the columns)."""
    res, b = r.result, r.result.best
    succ, half = res.successes, res.half_successes
    row: HistoryRow = {
        "generation": r.generation, "best_fitness": float(res.fitness[b]), "mean_fitness": r.mean_fitness,
        "worst_fitness": r.worst_fitness, "best_successes": int(succ[b]), "mean_successes": float(succ.mean()),
        "best_half_successes": int(half[b]), "mean_half_successes": float(half.mean()),
        "validation_success_rate": r.validation_success_rate, "champion_success_rate": r.champion_success_rate,
        "agent_steps": r.agent_steps, "wall_time_s": float(f"{r.wall_s:.3f}"), "optimizer": r.optimizer,
        "stage": r.flown.index,
    }
    if len(columns) > len(HISTORY_COLUMNS):  # a city: crashed epochs of the best, and the mean
        crashes = (res.ending == CRASHED).sum(axis=(1, 2))
        row.update(best_crashes=int(crashes[b]), mean_crashes=float(crashes.mean()))
    return row


class History:
    """Appends each generation's row to ``history.csv``; ``rows`` is the run's history so far."""

    def __init__(self, run_dir: Path, exp: Experiment, rows: list[HistoryRow], text: str | None = None) -> None:
        self.columns = history_columns(exp)
        self.rows = rows
        self.writer = HistoryWriter(run_dir, self.columns).start(text)

    def __call__(self, r: GenerationRecord) -> None:
        row = history_row(r, self.columns)
        self.writer.append(row)
        self.rows.append(row)

    def close(self) -> None:
        self.writer.close()


class ChampionFiles:
    """Writes the validated generation-best to ``bests/`` and a new champion to ``champion.json``."""

    def __init__(self, run_dir: Path) -> None:
        self.run = RunDir(run_dir)

    def __call__(self, r: GenerationRecord) -> None:
        if r.validated is not None:
            save_individual(r.validated, self.run.best_path(r.generation))
        if r.new_champion:
            save_individual(r.champion, self.run.champion_path)


class Checkpointer:
    """Writes ``checkpoint.json`` every ``checkpoint_every_generations`` or ``checkpoint_every_seconds``,
    at a stage switch, at a stop and after the last generation."""

    def __init__(self, run_dir: Path, exp: Experiment, opt: Optimizer, champion: Individual | None) -> None:
        self.run_dir, self.exp, self.opt = run_dir, exp, opt
        self.champion_doc = None if champion is None else json.loads(champion.model_dump_json())
        self.last = time.perf_counter()

    def __call__(self, r: GenerationRecord) -> None:
        if r.new_champion:
            self.champion_doc = json.loads(r.champion.model_dump_json())
        exp, n, now = self.exp, self.opt.generation(r.state), time.perf_counter()
        if (r.stopping or n % exp.checkpoint_every_generations == 0 or r.stage.index != r.flown.index
                or now - self.last >= exp.checkpoint_every_seconds or n == exp.generations):
            write_checkpoint(self.run_dir, exp, generation=n,
                             optimizer={"name": self.opt.name, "state": self.opt.state_dict(r.state)},
                             champion_doc=self.champion_doc, history_rows=r.generation + 1, wall_s=r.wall_s,
                             kernel_s=r.total_kernel_s, agent_steps=r.total_agent_steps, stage=r.stage)
            self.last = now


class Heartbeat:
    """Refreshes the run lock (``RunLock.beat`` keeps its own interval)."""

    def __init__(self, lock: RunLock) -> None:
        self.lock = lock

    def __call__(self, r: GenerationRecord) -> None:
        self.lock.beat()


def progress_of(r: GenerationRecord, exp: Experiment) -> Progress:
    """The record as a ``Progress`` (what a progress bar or a log shows)."""
    res, b = r.result, r.result.best
    return Progress(r.generation, exp.generations, float(res.fitness[b]), int(res.successes[b]),
                    r.champion_success_rate, r.agent_steps, r.kernel_s, r.generation_s, r.validated is not None,
                    r.mean_fitness, r.worst_fitness, r.validation_success_rate, r.flown.index,
                    len(exp.stages) + 1, stage_label(exp, r.flown.index))


class ProgressReport:
    """Calls ``on_progress(Progress)`` after each generation."""

    def __init__(self, exp: Experiment, on_progress: Callable[[Progress], None]) -> None:
        self.exp, self.on_progress = exp, on_progress

    def __call__(self, r: GenerationRecord) -> None:
        self.on_progress(progress_of(r, self.exp))
