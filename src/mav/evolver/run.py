"""The evolution loop and its run directory (docs/model.md §7-§9).

Per generation: the generation's epochs are drawn once (common random numbers), one kernel call
tests the whole population, the optimiser (mav.evolver.optimizers) makes the next; every ``validate_every`` generations
(and at the last) the generation-best is measured on the validation set and may become the champion.

Run directory (docs/model.md §9), every file written atomically except the history, which is appended one row
per generation and cut back to the checkpoint on resume:
    config.json      the resolved experiment
    history.csv      one row per generation (HISTORY_COLUMNS)
    champion.json    the best validated individual so far (of the current stage)
    bests/gen_NNNNNN.json   the generation-best of every validated generation (for the viewer)
    checkpoint.json  everything the rest of the run depends on: the optimiser's state, generation, the
                     champion as of that generation, history length, a digest of the configuration
    .mav-run.lock    held (host, pid, the process's start time) while a process writes the run

Incremental evolution (``experiment.stages``): stage i < len(stages) flies the experiment with
stage i's scenario override (``Experiment.stage_experiment(i)``), the last stage the experiment's own
scenario. A generation's epochs are drawn from the same streams as without stages (keyed by seed and
generation) but for the stage's scenario, and its validations use the stage's validation set. A
stage moves on after ``generations`` generations of it, or after the validation that makes
``held`` validations in a row of the stage reach ``success_rate``, whichever comes first; the last
stage lasts to ``experiment.generations`` (a run that reaches them earlier ends in its stage). The
optimiser's state carries over unchanged: only the task changes. Besides every
``validate_every``-th generation and the last, a stage's first generation is validated, and the last
generation of a stage that ends by its count. The champion is the best validated individual of the
current stage: ``champion.json`` holds it (its experiment the stage's, so ``mav evaluate`` measures
the stage's task); a new stage starts a new champion at its first generation; ``bests/`` keeps the
generation-bests of every stage, each with its stage's experiment. ``history.csv`` says the
optimiser and the stage index of every generation; the checkpoint stores the stage index, the
validations held, and the first generation of every stage so far (a checkpoint is also written at
every switch).

A resume trusts nothing after the checkpoint: it rewrites ``champion.json`` from the checkpoint's
champion, drops generation-bests and history rows written after it, and continues; so a run killed
at any moment resumes to exactly the history and champion of an uninterrupted run.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mav.evolver.optimizers import Optimizer, make_optimizer
from mav.shared import kernel as K
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import GenerationStarts, summarise, validation_starts
from mav.shared.files import (
    make_dirs,
)
from mav.shared.individual import (
    Individual,
    make_individual,
    save_individual,
)
from mav.shared.rundir import (
    BESTS,
    CHAMPION,
    CHECKPOINT,
    CONFIG,
    HISTORY,
    default_name,
    saved_bests,
)
from mav.shared.rundir.checkpoint import (
    Checkpoint,
    LoadState,
    StageState,
    checkpoint_digest,
    write_checkpoint,
)
from mav.shared.rundir.config import config_digest as config_digest  # re-exported
from mav.shared.rundir.config import load_run_config as load_run_config  # re-exported
from mav.shared.rundir.config import write_config
from mav.shared.rundir.history import CITY_HISTORY_COLUMNS as CITY_HISTORY_COLUMNS  # re-exported
from mav.shared.rundir.history import HISTORY_COLUMNS, HistoryRow, HistoryWriter
from mav.shared.rundir.history import columns as history_columns
from mav.shared.rundir.lock import RunLock, in_use_error
from mav.shared.rundir.lock import (
    lock_owner_alive as lock_owner_alive,  # re-exported (studies.report)
)
from mav.shared.rundir.lock import lock_record as lock_record  # re-exported (studies.report)
from mav.shared.rundir.lock import process_start as process_start  # re-exported (tests)
from mav.shared.rundir.state import check_new, clear, read_only, remove_temporaries, run_state
from mav.shared.simulate import Starts, simulate
from mav.shared.waits import long_wait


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


@dataclass
class RunResult:
    """How a call of ``evolve`` ended.

    ``history`` holds every generation of the run so far (resumed rows included), one dict per
    generation keyed by ``HISTORY_COLUMNS``, numeric (``pandas.DataFrame(result.history)`` works).
    ``start_generation`` is where this call began (0 for a fresh run or a restart).
    """

    run_dir: Path
    status: str  # "finished" or "interrupted"
    generations_done: int
    champion: Individual | None
    wall_s: float
    kernel_s: float
    agent_steps: int
    history: list[HistoryRow] = field(default_factory=list, repr=False)
    start_generation: int = 0

    @property
    def champion_path(self) -> Path:
        return self.run_dir / CHAMPION


@dataclass
class _StageTask:
    exp: Experiment
    epochs_of: GenerationStarts
    val_starts: Starts


class _StageTasks:
    """Each stage's experiment, generation epochs (kept across generations) and validation set."""

    def __init__(self, exp: Experiment) -> None:
        self.exp = exp
        self._tasks: dict[int, _StageTask] = {}

    def check_starts(self) -> None:
        """Draw every stage's first epochs and validation set (the final scenario's too), so that a
        stage whose starts cannot be drawn is an error before anything is written, not when the run
        reaches it; stage 0 is drawn last and stays cached for generation 0."""
        for index in reversed(range(len(self.exp.stages) + 1)):
            try:
                self.get(index).epochs_of.get(0)
            except MavError as e:
                if not self.exp.stages:
                    raise
                where = f"stages.{index}" if index < len(self.exp.stages) else "scenario (the final stage)"
                raise MavError(f"{where}: {e}") from None

    def get(self, index: int) -> _StageTask:
        if index not in self._tasks:
            e = self.exp.stage_experiment(index)
            self._tasks = {index: _StageTask(e, GenerationStarts(e), validation_starts(e))}  # one at a time
        return self._tasks[index]


# ----------------------------------------------------------------------------- the lock

RunDirLock = RunLock
"""The run lock under its old name (``mav.shared.rundir.lock.RunLock``: one class for every writer)."""
_checkpoint_digest = checkpoint_digest
"""The checkpoint's digest under its old name (``mav.shared.rundir.checkpoint.checkpoint_digest``)."""


# ----------------------------------------------------------------------------- run directories


def default_run_dir(exp: Experiment, root: Path = Path("runs")) -> Path:
    """runs/<scenario>[-city]-arch<N>-seed<S>, with -2, -3, ... if taken."""
    base = default_name(exp)
    path = root / base
    i = 2
    while path.exists():
        path = root / f"{base}-{i}"
        i += 1
    return path


# ----------------------------------------------------------------------------- checkpoint


def _state_loader(exp: Experiment) -> LoadState:
    """How a checkpoint's optimiser block becomes the state of ``exp``'s optimiser (``rundir.checkpoint``)."""
    opt = make_optimizer(exp.optimizer)

    def load(block: dict, g: int, path: Path) -> Any:
        if block.get("name") != opt.name:
            raise MavError(f"{path}: a checkpoint of optimiser {block.get('name')!r}, but the run's is {opt.name}")
        try:
            state = opt.load_state(block["state"], exp.genome_length, exp.seed)
        except MavError as e:
            raise MavError(f"{path}: damaged ({str(e).removeprefix('checkpoint: ')})") from None
        if opt.generation(state) != g:
            raise MavError(f"{path}: damaged (the optimiser's state is of generation {opt.generation(state)}, "
                           f"not {g})")
        return state
    return load


def _write_checkpoint(run_dir: Path, exp: Experiment, opt: Optimizer, state: Any, champion_doc: dict | None,
                      history_rows: int, wall_s: float, kernel_s: float, agent_steps: int,
                      stage: StageState) -> None:
    write_checkpoint(run_dir, exp, generation=opt.generation(state),
                     optimizer={"name": opt.name, "state": opt.state_dict(state)}, champion_doc=champion_doc,
                     history_rows=history_rows, wall_s=wall_s, kernel_s=kernel_s, agent_steps=agent_steps,
                     stage=stage)


def _checked(run_dir: Path, exp: Experiment) -> Checkpoint | None:
    """The run to continue in ``run_dir`` (None: nothing checkpointed yet), checked against ``exp``
    (``rundir.state.run_state`` in full: a conflict is a one-line MavError)."""
    return run_state(run_dir, exp, load_state=_state_loader(exp)).checkpoint


_CHECKED: dict[tuple, Checkpoint] = {}
"""The last resume that ``resume_point`` checked, for ``evolve`` to take (a CMA-ES state is rebuilt by
replaying every generation, a minute for architecture 24 at 1,000 generations: once is enough)."""


def _resume_key(run_dir: Path, exp: Experiment) -> tuple:
    """What a checked resume depends on: the experiment and the identity of the run's files (an
    atomic write gives a file a new inode, so any rewrite after the check changes the key)."""
    def ident(name: str) -> tuple | None:
        try:
            st = (run_dir / name).stat()
        except OSError:
            return None
        return st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns
    return (str(run_dir.resolve()), config_digest(exp), exp.generations,
            *(ident(n) for n in (CONFIG, CHECKPOINT, HISTORY)))


def resume_point(run_dir: Path | str, exp: Experiment) -> int:
    """Check a run directory for resuming ``exp``; the generations done (0: nothing checkpointed).

    Raises a one-line MavError for damaged files, another configuration, a ``generations`` below
    what is done, a run that another process holds, or an unwritable directory with work left.
    """
    run_dir = Path(run_dir)
    holder = RunLock(run_dir).holder() if run_dir.is_dir() else None
    if holder is not None:
        raise in_use_error(run_dir, holder)
    key = _resume_key(run_dir, exp)
    ck = _checked(run_dir, exp)
    _CHECKED.clear()
    if ck is not None:
        _CHECKED[key] = ck  # for the ``evolve`` that follows (its own checks of the directory run again)
    done = 0 if ck is None else ck.state.generation
    if done < exp.generations and not os.access(run_dir, os.W_OK):
        reason = "read-only file system" if read_only(run_dir) else "permission denied"
        raise MavError(f"cannot write the run directory {run_dir}: {reason}")
    return done


# ----------------------------------------------------------------------------- the loop


def evolve(exp: Experiment, out: Path | str | None = None, *, resume: bool = False, overwrite: bool = False,
           on_progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> RunResult:
    """Run the evolution of ``exp`` in the run directory ``out`` (default ``runs/<scenario>-arch<N>-seed<S>``).

    - ``resume=True`` continues the run in ``out`` from its checkpoint (exactly the history an
      uninterrupted run gives), extends it if ``exp.generations`` is larger, returns at once if it
      is finished, and starts it if ``out`` holds no run or no checkpoint yet. Re-running a notebook
      cell with ``resume=True`` is therefore safe.
    - ``overwrite=True`` deletes the run in ``out`` (only the files a run writes) and starts again.
    - Otherwise ``out`` must not hold a run yet.
    - ``on_progress(Progress)`` is called after every generation; ``should_stop()`` after every
      generation too: True writes a checkpoint and returns with status "interrupted".

    A process holds the run directory's lock while it runs; user errors are one-line MavErrors.
    """
    if resume and overwrite:
        raise MavError("resume and overwrite exclude each other")
    run_dir = Path(out) if out is not None else default_run_dir(exp)
    # everything that can fail on the experiment itself, before anything is written
    opt = make_optimizer(exp.optimizer)
    state0 = opt.init(exp.genome_length, exp.seed)
    tasks = _StageTasks(exp)
    tasks.check_starts()
    if run_dir.exists() and not run_dir.is_dir():
        raise MavError(f"{run_dir}: a file, not a run directory")
    if not (resume or overwrite):
        check_new(run_dir)  # before anything is written
    make_dirs(run_dir)
    try:
        lock = RunLock(run_dir).acquire()
    except MavError:
        if resume and (run_dir / CONFIG).exists() and not os.access(run_dir, os.W_OK):
            ck = _checked(run_dir, exp)  # a finished run on a read-only disk needs no writing
            if ck is not None and ck.state.generation >= exp.generations:
                return RunResult(run_dir, "finished", ck.state.generation, ck.champion, ck.wall_s,
                                 ck.kernel_s, ck.agent_steps, ck.history, ck.state.generation)
        raise
    try:
        remove_temporaries(run_dir)
        ck = None
        if overwrite:
            clear(run_dir)
        elif resume and (run_dir / CONFIG).exists():
            ck = _CHECKED.pop(_resume_key(run_dir, exp), None) or _checked(run_dir, exp)
            if ck is None:  # a run killed before its first checkpoint: start it again
                clear(run_dir)
            elif ck.state.generation >= exp.generations:
                return RunResult(run_dir, "finished", ck.state.generation, ck.champion, ck.wall_s,
                                 ck.kernel_s, ck.agent_steps, ck.history, ck.state.generation)
        if ck is None:
            check_new(run_dir, create=True)
        return _run(exp, run_dir, ck, opt, state0, tasks, lock, on_progress, should_stop)
    finally:
        lock.release()


def _run(exp: Experiment, run_dir: Path, ck: Checkpoint | None, opt: Optimizer, state0: Any, tasks: _StageTasks,
         lock: RunLock, on_progress: Callable[[Progress], None] | None,
         should_stop: Callable[[], bool] | None) -> RunResult:
    make_dirs(run_dir / BESTS)
    write_config(run_dir, exp)
    columns = history_columns(exp)
    writer = HistoryWriter(run_dir, columns)
    if ck is None:
        state, champion, history, stage = state0, None, [], StageState()
        wall0, kernel_s, agent_steps = 0.0, 0.0, 0
        writer.start()
    else:
        state, champion, history, stage = ck.state, ck.champion, list(ck.history), ck.stage
        wall0, kernel_s, agent_steps = ck.wall_s, ck.kernel_s, ck.agent_steps
        save_individual(champion, run_dir / CHAMPION)  # the champion as of the checkpoint
        try:
            for g, f in saved_bests(run_dir):  # bests written after the checkpoint
                if g >= state.generation:
                    f.unlink()
        except OSError as e:
            raise MavError(f"cannot clear {run_dir / BESTS}: {(e.strerror or str(e)).lower()}") from None
        writer.start(ck.history_text)  # drops rows written after it
    champion_doc = None if champion is None else json.loads(champion.model_dump_json())
    start_generation = state.generation
    t_start = time.perf_counter()
    last_ckpt = t_start
    status = "finished"
    try:
        while state.generation < exp.generations:
            g = state.generation
            t_gen = time.perf_counter()
            task = tasks.get(stage.index)  # the stage's experiment, epochs and validation set
            sc, arch = task.exp.scenario, task.exp.architecture
            starts = task.epochs_of.get(g)
            t_k = time.perf_counter()
            pop = opt.ask(state)
            result, _ = simulate(pop, sc, arch, starts)
            k_s = time.perf_counter() - t_k
            fit, succ, half = result.fitness, result.successes, result.half_successes
            best = result.best
            steps = result.agent_steps
            val_rate = None
            validated = _validated(exp, stage, g)
            if validated:
                t_k = time.perf_counter()
                with long_wait(f"validating generation {g}'s best on {task.val_starts.n_epochs:,} epochs"):
                    vres, _ = simulate(pop[best], sc, arch, task.val_starts)
                k_s += time.perf_counter() - t_k
                steps += vres.agent_steps
                val = summarise(vres, task.exp)
                val_rate = val.success_rate
                ind = make_individual(task.exp, pop[best], generation=g, fitness=float(fit[best]),
                                      successes=int(succ[best]), validation=val.measurement())
                save_individual(ind, run_dir / BESTS / f"gen_{g:06d}.json")
                # the champion is the best validated individual of the current stage (module docstring)
                if champion is None or champion.generation < stage.start or _better(ind, champion):
                    champion = ind
                    champion_doc = json.loads(ind.model_dump_json())
                    save_individual(ind, run_dir / CHAMPION)
            kernel_s += k_s
            agent_steps += steps
            wall = wall0 + time.perf_counter() - t_start
            mean_fit, worst_fit = fit.mean(), fit.min()
            if not np.isfinite(mean_fit):  # only NaN-safe reductions when needed (they cost 10x)
                mean_fit, worst_fit = np.nanmean(fit), np.nanmin(fit)
            in_stage = champion is not None and champion.generation >= stage.start
            champ_rate = champion.validation.success_rate if in_stage else None
            values: list[int | float | str | None] = [
                g, float(fit[best]), float(mean_fit), float(worst_fit), int(succ[best]), float(succ.mean()),
                int(half[best]), float(half.mean()), val_rate, champ_rate, int(steps), float(f"{wall:.3f}"),
                opt.name, stage.index]
            if len(columns) > len(HISTORY_COLUMNS):  # a city: crashed epochs of the best, and the mean
                crashes = (result.ending == K.CRASHED).sum(axis=(1, 2))
                values += [int(crashes[best]), float(crashes.mean())]
            row = dict(zip(columns, values, strict=True))
            writer.append(row)
            history.append(row)
            state = opt.tell(state, fit)
            flown = stage
            stage = _next_stage(exp, stage, g, val_rate)
            stop = should_stop() if should_stop else False
            now = time.perf_counter()
            if (stop or state.generation % exp.checkpoint_every_generations == 0 or stage.index != flown.index
                    or now - last_ckpt >= exp.checkpoint_every_seconds or state.generation == exp.generations):
                _write_checkpoint(run_dir, exp, opt, state, champion_doc, len(history), wall, kernel_s, agent_steps,
                                  stage)
                last_ckpt = now
            lock.beat()
            if on_progress:
                on_progress(Progress(g, exp.generations, float(fit[best]), int(succ[best]), champ_rate,
                                     steps, k_s, now - t_gen, validated, float(mean_fit), float(worst_fit),
                                     val_rate, flown.index, len(exp.stages) + 1, stage_label(exp, flown.index)))
            if stop and state.generation < exp.generations:
                status = "interrupted"
                break
    finally:
        writer.close()
    wall = wall0 + time.perf_counter() - t_start
    return RunResult(run_dir, status, state.generation, champion, wall, kernel_s, agent_steps, history,
                     start_generation)


# ----------------------------------------------------------------------------- stages


def stage_label(exp: Experiment, index: int) -> str:
    """A stage's name for humans: its ``label``, else "stage N"; "" for an experiment without stages."""
    if not exp.stages:
        return ""
    if index < len(exp.stages) and exp.stages[index].label:
        return exp.stages[index].label
    return f"stage {index}" + (" (final)" if index == len(exp.stages) else "")


def _validated(exp: Experiment, stage: StageState, g: int) -> bool:
    """Validation generations (docs/model.md §8): every ``validate_every``, the last, and with stages
    also a stage's first generation and the last of a stage that ends by its generation count."""
    if g % exp.validate_every == 0 or g == exp.generations - 1:
        return True
    if stage.index > 0 and g == stage.start:
        return True
    if stage.index < len(exp.stages):
        n = exp.stages[stage.index].generations
        return n is not None and g == stage.start + n - 1
    return False


def _next_stage(exp: Experiment, stage: StageState, g: int, val_rate: float | None) -> StageState:
    """The stage of generation g + 1, after generation g of ``stage`` (validated: ``val_rate``)."""
    if stage.index >= len(exp.stages):
        return stage  # the experiment's own scenario lasts to the end
    rule = exp.stages[stage.index]
    held = stage.held
    if val_rate is not None and rule.success_rate is not None:
        held = held + 1 if val_rate >= rule.success_rate else 0
    by_count = rule.generations is not None and g + 1 - stage.start >= rule.generations
    by_rate = rule.success_rate is not None and held >= rule.held
    if by_count or by_rate:
        return StageState(stage.index + 1, 0, g + 1, (*stage.starts, g + 1))
    return StageState(stage.index, held, stage.start, stage.starts)


def _better(a: Individual, b: Individual) -> bool:
    """Champion order (docs/model.md §8): higher validation success rate, ties: higher validation fitness."""
    va, vb = a.validation, b.validation
    return (va.success_rate, va.fitness) > (vb.success_rate, vb.fitness)
