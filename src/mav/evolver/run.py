"""``evolve``: one run of an experiment in its run directory (docs/model.md §7-§9).

The run directory is ``mav.shared.rundir``'s (its names, lock, config, history, checkpoint and
state); the generation loop is ``mav.evolver.loop``, its writers ``mav.evolver.observers``, the
stages ``mav.evolver.stages``. This module puts them together: it takes the run's lock, reads the
run's state (new, restart, resume, finished), and runs the loop from a fresh start or a checkpoint.

A resume trusts nothing after the checkpoint: it rewrites ``champion.json`` from the checkpoint's
champion, drops generation-bests and history rows written after it, and continues; so a run killed
at any moment resumes to exactly the history and champion of an uninterrupted run.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mav.evolver.loop import LoopStart, Observer, run_generations
from mav.evolver.observers import ChampionFiles, Checkpointer, Heartbeat, History, ProgressReport
from mav.evolver.observers import Progress as Progress  # re-exported
from mav.evolver.optimizers import Optimizer, make_optimizer
from mav.evolver.stages import StageTasks
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.files import make_dirs
from mav.shared.individual import Individual, save_individual
from mav.shared.rundir import (
    BESTS,
    CHAMPION,
    CHECKPOINT,
    CONFIG,
    HISTORY,
    default_name,
    saved_bests,
)
from mav.shared.rundir import LOCK as LOCK  # re-exported
from mav.shared.rundir.checkpoint import Checkpoint, LoadState, checkpoint_digest
from mav.shared.rundir.config import config_digest, write_config
from mav.shared.rundir.config import load_run_config as load_run_config  # re-exported
from mav.shared.rundir.history import CITY_HISTORY_COLUMNS as CITY_HISTORY_COLUMNS  # re-exported
from mav.shared.rundir.history import HISTORY_COLUMNS as HISTORY_COLUMNS  # re-exported
from mav.shared.rundir.history import HistoryRow
from mav.shared.rundir.lock import RunLock, in_use_error
from mav.shared.rundir.lock import lock_owner_alive as lock_owner_alive  # re-exported
from mav.shared.rundir.lock import lock_record as lock_record  # re-exported
from mav.shared.rundir.lock import process_start as process_start  # re-exported
from mav.shared.rundir.state import check_new, clear, read_only, remove_temporaries, run_state
from mav.shared.simulate import simulate

# Names that studies.report, mav/__init__ and the tests import from here, where they lived before
# mav.shared.rundir owned the run directory.
RunDirLock = RunLock
"""The run lock under its old name (``mav.shared.rundir.lock.RunLock``: one class for every writer)."""
_checkpoint_digest = checkpoint_digest
"""The checkpoint's digest under its old name (``mav.shared.rundir.checkpoint.checkpoint_digest``)."""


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


def default_run_dir(exp: Experiment, root: Path = Path("runs")) -> Path:
    """runs/<scenario>[-city]-arch<N>-seed<S>, with -2, -3, ... if taken."""
    base = default_name(exp)
    path = root / base
    i = 2
    while path.exists():
        path = root / f"{base}-{i}"
        i += 1
    return path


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
    done = 0 if ck is None else ck.generation
    if done < exp.generations and not os.access(run_dir, os.W_OK):
        reason = "read-only file system" if read_only(run_dir) else "permission denied"
        raise MavError(f"cannot write the run directory {run_dir}: {reason}")
    return done


def evolve(exp: Experiment, out: Path | str | None = None, *, resume: bool = False, overwrite: bool = False,
           on_progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None, observers: Sequence[Observer] = ()) -> RunResult:
    """Run the evolution of ``exp`` in the run directory ``out`` (default ``runs/<scenario>-arch<N>-seed<S>``).

    - ``resume=True`` continues the run in ``out`` from its checkpoint (exactly the history an
      uninterrupted run gives), extends it if ``exp.generations`` is larger, returns at once if it
      is finished, and starts it if ``out`` holds no run or no checkpoint yet. Re-running a notebook
      cell with ``resume=True`` is therefore safe.
    - ``overwrite=True`` deletes the run in ``out`` (only the files a run writes) and starts again.
    - Otherwise ``out`` must not hold a run yet.
    - ``on_progress(Progress)`` is called after every generation; ``should_stop()`` after every
      generation too: True writes a checkpoint and returns with status "interrupted".
    - ``observers`` are called with every generation's record (``mav.evolver.loop.GenerationRecord``)
      after the run's own writers (the Rerun fitness log of ``mav evolve --rrd`` is one).

    A process holds the run directory's lock while it runs; user errors are one-line MavErrors.
    """
    if resume and overwrite:
        raise MavError("resume and overwrite exclude each other")
    run_dir = Path(out) if out is not None else default_run_dir(exp)
    # everything that can fail on the experiment itself, before anything is written
    opt = make_optimizer(exp.optimizer)
    state0 = opt.init(exp.genome_length, exp.seed)
    tasks = StageTasks(exp)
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
            if ck is not None and ck.generation >= exp.generations:
                return _finished(run_dir, ck)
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
            elif ck.generation >= exp.generations:
                return _finished(run_dir, ck)
        if ck is None:
            check_new(run_dir, create=True)
        return _run(exp, run_dir, ck, opt, state0, tasks, lock, on_progress, should_stop, observers)
    finally:
        lock.release()


def _finished(run_dir: Path, ck: Checkpoint) -> RunResult:
    """A finished run as its checkpoint says it ended."""
    return RunResult(run_dir, "finished", ck.generation, ck.champion, ck.wall_s, ck.kernel_s, ck.agent_steps,
                     ck.history, ck.generation)


def _run(exp: Experiment, run_dir: Path, ck: Checkpoint | None, opt: Optimizer, state0: Any, tasks: StageTasks,
         lock: RunLock, on_progress: Callable[[Progress], None] | None, should_stop: Callable[[], bool] | None,
         extra: Sequence[Observer]) -> RunResult:
    make_dirs(run_dir / BESTS)
    write_config(run_dir, exp)
    if ck is None:
        start, rows, text = LoopStart(state0), [], None
    else:
        start = LoopStart(ck.state, ck.champion, ck.stage, ck.wall_s, ck.kernel_s, ck.agent_steps)
        rows, text = list(ck.history), ck.history_text  # drops rows written after the checkpoint
        save_individual(ck.champion, run_dir / CHAMPION)  # the champion as of the checkpoint
        try:
            for g, f in saved_bests(run_dir):  # bests written after the checkpoint
                if g >= ck.generation:
                    f.unlink()
        except OSError as e:
            raise MavError(f"cannot clear {run_dir / BESTS}: {(e.strerror or str(e)).lower()}") from None
    history = History(run_dir, exp, rows, text)
    observers = [history, ChampionFiles(run_dir), Checkpointer(run_dir, exp, opt, start.champion), Heartbeat(lock),
                 *([ProgressReport(exp, on_progress)] if on_progress else []), *extra]
    try:  # ``simulate`` read here, at the call: a test may slow it
        end = run_generations(exp, opt, tasks, start, observers, should_stop=should_stop, simulate=simulate)
    finally:
        history.close()
    return RunResult(run_dir, end.status, end.state.generation, end.champion, end.wall_s, end.kernel_s,
                     end.agent_steps, history.rows, start.state.generation)
