"""What state a run directory is in, and the few things done to one as a whole (docs/model.md §9).

``run_state`` is the one reading of a run directory for a planned experiment, used by ``evolve``,
``mav evolve --resume`` (``resume_point``) and a sweep's task:

- ``new``: no run yet (no config.json);
- ``restart``: a run was started but never checkpointed: nothing to resume, start it again;
- ``resume``: a checkpoint before the last generation;
- ``finished``: a checkpoint at the last generation (or beyond it: then ``generations`` must grow);
- ``conflict``: the directory holds a run of another configuration (only ``generations`` may differ,
  ``rundir.config.same_run``), or files that cannot be read: never cleared, ``problem`` says why.

With ``load_state`` (the evolver's optimiser loader) the checkpoint is read in full and checked
against the configuration and the history (``rundir.checkpoint.read_checkpoint``), and a conflict is
raised as a one-line MavError; without it (a sweep planning many runs) only the checkpoint's
generation is read, and a conflict comes back as a state.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.files import make_dirs
from mav.shared.rundir import (
    BESTS,
    CHAMPION,
    CHECKPOINT,
    CONFIG,
    HISTORY,
    LOCK,
    RUN_FILES,
    saved_bests,
)
from mav.shared.rundir.checkpoint import Checkpoint, LoadState, read_checkpoint, stored_generation
from mav.shared.rundir.config import load_run_config, same_run


class RunState(NamedTuple):
    """A run directory's state for a planned experiment (the module docstring)."""

    kind: str
    """new, restart, resume, finished or conflict."""
    done: int
    """Generations checkpointed (0: none)."""
    problem: str | None = None
    """Why the state is a conflict."""
    checkpoint: Checkpoint | None = None
    """The checked checkpoint (with ``load_state`` only)."""


def run_state(run_dir: Path | str, exp: Experiment, *, load_state: LoadState | None = None) -> RunState:
    """The state of ``run_dir`` for running ``exp`` (the module docstring)."""
    try:
        return _state(Path(run_dir), exp, load_state)
    except MavError as e:
        if load_state is not None:
            raise
        return RunState("conflict", 0, str(e))


def _state(run_dir: Path, exp: Experiment, load_state: LoadState | None) -> RunState:
    if not (run_dir / CONFIG).exists():
        return RunState("new", 0)
    stored = load_run_config(run_dir)
    if not same_run(stored, exp):
        raise MavError(f"{run_dir} holds a run of another configuration (only generations may differ)")
    if not (run_dir / CHECKPOINT).exists():
        return RunState("restart", 0)
    if load_state is None:
        try:
            done = stored_generation(run_dir)
        except MavError as e:  # a damaged checkpoint is not "never checkpointed": never clear such a run
            why = str(e).removeprefix(f"{run_dir / CHECKPOINT}: ")
            if why.startswith("damaged (") and why.endswith(")"):
                why = why[len("damaged ("):-1]
            raise MavError(f"{run_dir / CHECKPOINT}: damaged ({why}); move the run away") from None
        finished = done >= exp.generations and (run_dir / CHAMPION).exists()
        return RunState("finished" if finished else "resume", done)
    ck = read_checkpoint(run_dir, exp, stored, load_state=load_state)
    if exp.generations < ck.generation:
        raise MavError(f"{run_dir} has done {ck.generation} generations: --generations must be "
                       f"at least {ck.generation}")
    return RunState("finished" if ck.generation >= exp.generations else "resume", ck.generation, None, ck)


def check_new(out: Path | str, *, create: bool = False) -> None:
    """Check that ``out`` can become a new run directory (no run in it, writable); ``create`` makes it.

    Without ``create`` nothing is written, so a command can check its ``--out`` before its work.
    """
    out = Path(out)
    if (out / CONFIG).exists():
        raise MavError(f"{out} already holds a run: use --resume {out} or choose another --out")
    if out.exists() and not out.is_dir():
        raise MavError(f"cannot write the run directory {out}: it is a file")
    others = _foreign_files(out)
    if others:
        raise MavError(f"{out} is not empty and holds no run ({', '.join(others[:3])}"
                       f"{', ...' if len(others) > 3 else ''}): a new run needs a new or empty --out")
    if (out / BESTS).exists() and not (out / BESTS).is_dir():
        raise MavError(f"cannot write the run directory {out}: {out / BESTS} is a file")
    base = out
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise MavError(f"cannot write the run directory {out}: {base} is a file")
    if not os.access(base, os.W_OK):
        reason = "read-only file system" if read_only(base) else "permission denied"
        raise MavError(f"cannot write the run directory {out}: {reason}")
    if create:
        make_dirs(out)
        make_dirs(out / BESTS)


def _foreign_files(out: Path) -> list[str]:
    """What in the folder ``out`` a run starting there would replace or mix with: anything but
    ``bests/`` without generation-bests (the run never touches a user's other files in it), the lock
    and temporary files of run files (a run killed before it wrote its configuration)."""
    if not out.is_dir():
        return []
    try:
        names = sorted(p.name for p in out.iterdir())
        bests_free = not saved_bests(out)
    except OSError:
        return []  # the write names the problem
    own = {LOCK} | ({BESTS} if bests_free else set())
    tmp = tuple(f".{n}." for n in RUN_FILES)
    return [n for n in names if n not in own and not (n.startswith(tmp) and n.endswith(".tmp"))]


def read_only(path: Path) -> bool:
    """Whether ``path`` is on a read-only file system."""
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def remove_temporaries(run_dir: Path) -> None:
    """Temporary files of atomic writes that a killed process left (the lock is held: none is live)."""
    try:
        for f in run_dir.glob(".*.tmp"):
            if any(f.name.startswith(f".{n}.") for n in RUN_FILES):
                f.unlink()
        if (run_dir / BESTS).is_dir():
            for f in (run_dir / BESTS).glob(".gen_*.json.*.tmp"):
                f.unlink()
    except OSError:
        pass  # harmless leftovers; a read-only directory fails on its first write anyway


def clear(run_dir: Path) -> None:
    """Remove the files a run writes (never anything else in the directory)."""
    try:
        for name in (CHECKPOINT, CHAMPION, HISTORY, CONFIG):  # RUN_FILES, the checkpoint first and the
            # configuration last: a clear cut short leaves a run to restart, never one to resume
            p = run_dir / name
            if p.is_dir():
                raise MavError(f"{p}: is a directory, not a file of the run")
            p.unlink(missing_ok=True)
        for _, f in saved_bests(run_dir):
            f.unlink()
    except OSError as e:
        raise MavError(f"cannot clear the run directory {run_dir}: {(e.strerror or str(e)).lower()}") from None
