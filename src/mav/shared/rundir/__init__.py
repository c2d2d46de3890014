"""The run directory (docs/model.md §9): the contract between the evolver, the studies, the report
and the viewer, and its one owner.

A run directory holds, every file written atomically except the history (appended one row per
generation and cut back to the checkpoint on resume):

    config.json             the resolved experiment (``rundir.config``)
    history.csv             one row per generation (``rundir.history``)
    champion.json           the best validated individual so far (of the current stage)
    bests/gen_NNNNNN.json   the generation-best of every validated generation (for the viewer)
    checkpoint.json         what the rest of the run depends on (``rundir.checkpoint``)
    .mav-run.lock           held while a process writes the run (``rundir.lock``)
    transfer.json           written by ``mav report`` for a study with ``[transfer]``: the champion
                            flown in 6-DoF, a cache keyed by the champion and the settings

This module names them, once; ``state`` says what state a run is in. It imports nothing of the
evolver, so the viewer and the studies read a run through it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mav.shared.config import Experiment

CONFIG = "config.json"
HISTORY = "history.csv"
CHAMPION = "champion.json"
CHECKPOINT = "checkpoint.json"
BESTS = "bests"
LOCK = ".mav-run.lock"
TRANSFER = "transfer.json"
"""``mav report``'s 6-DoF flight of the champion (``mav.studies.report_transfer``); not a run file."""
RUN_FILES = (CONFIG, HISTORY, CHECKPOINT, CHAMPION)
"""The files a run writes beside ``bests/``: any one of them makes a folder a run directory."""

_BEST_NAME = re.compile(r"gen_([0-9]{6,})\.json")


@dataclass(frozen=True)
class RunDir:
    """The paths of one run directory (nothing is read or written here)."""

    path: Path

    def __init__(self, path: Path | str) -> None:
        object.__setattr__(self, "path", Path(path))

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG

    @property
    def history_path(self) -> Path:
        return self.path / HISTORY

    @property
    def champion_path(self) -> Path:
        return self.path / CHAMPION

    @property
    def checkpoint_path(self) -> Path:
        return self.path / CHECKPOINT

    @property
    def lock_path(self) -> Path:
        return self.path / LOCK

    @property
    def bests_path(self) -> Path:
        return self.path / BESTS

    def best_path(self, generation: int) -> Path:
        """``bests/gen_NNNNNN.json``, the generation-best of ``generation``."""
        return self.bests_path / f"gen_{generation:06d}.json"

    def bests(self) -> dict[int, Path]:
        """Generation -> file of the generation-bests mav wrote, in generation order (see ``saved_bests``)."""
        return dict(saved_bests(self.path))


def saved_bests(run_dir: Path | str) -> list[tuple[int, Path]]:
    """(generation, path) of the generation-bests mav wrote in ``run_dir/bests/`` (``gen_NNNNNN.json``):
    a file of another name there (``gen_notes.json``) is the user's, and a run never deletes it."""
    bests = Path(run_dir) / BESTS
    if not bests.is_dir():
        return []
    return sorted((int(m.group(1)), f) for f in bests.iterdir() if (m := _BEST_NAME.fullmatch(f.name)))


def is_run_dir(folder: Path | str) -> bool:
    """Whether ``folder`` holds a run (any of ``RUN_FILES``)."""
    folder = Path(folder)
    return folder.is_dir() and any((folder / name).is_file() for name in RUN_FILES)


def default_name(exp: Experiment) -> str:
    """A run's default folder name: ``<kind>[-city]-arch<N>-seed<S>`` (``custom`` for a layout of its own)."""
    num = exp.architecture.number
    city = "-city" if exp.scenario.world.city is not None else ""
    return f"{exp.scenario.kind}{city}-arch{num if num is not None else 'custom'}-seed{exp.seed}"


def read_run_file(path: Path, what: str) -> str:
    """The text of a file of a run (``what`` names it: "a checkpoint"); damage is a one-line MavError naming it."""
    from mav.shared.errors import MavError
    from mav.shared.files import MAX_RUN_FILE_BYTES, read_regular_text

    try:
        return read_regular_text(path, MAX_RUN_FILE_BYTES)
    except FileNotFoundError:
        raise MavError(f"{path}: missing ({what})") from None
    except IsADirectoryError:
        raise MavError(f"{path}: is a directory, not {what}") from None
    except UnicodeDecodeError:
        raise MavError(f"{path}: damaged (not UTF-8 text)") from None
    except OSError as e:
        raise MavError(f"{path}: cannot read ({(e.strerror or str(e)).lower()})") from None
