"""``checkpoint.json``: everything the rest of a run depends on (docs/model.md §9), and its one reader.

A checkpoint holds the generation, the optimiser's state as opaque JSON (``{"name", "state"}``: the
evolver loads it), the champion as of that generation, the history's length, the digest of
config.json, the run's times and step count, the stage, and the sha256 of its own contents. Every
stream of random numbers is derived from (seed, purpose, generation), so nothing else is stored.

``read_checkpoint`` trusts nothing: the checkpoint, the configuration and the history are checked
together, and any problem is one line naming the file. Older versions are read through
``mav.shared.compat`` (its docstring is the format history).
"""

from __future__ import annotations

import bisect
import hashlib
import json
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from mav.shared import compat
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text
from mav.shared.individual import Individual, load_individual, upgrade_v1
from mav.shared.kernel import best_index
from mav.shared.rundir import CHECKPOINT, CONFIG, HISTORY, RunDir, read_run_file
from mav.shared.rundir.config import config_digest, config_digests, config_doc
from mav.shared.rundir.history import HistoryRow, read_history
from mav.shared.rundir.history import columns as history_columns

CHECKPOINT_FORMAT = "mav-checkpoint"
CHECKPOINT_VERSION = 5
"""5: the checkpoint carries the sha256 of its own contents; 4: stages; 3: the optimiser; 1-2: the GA."""
_UPGRADES = {1: compat.checkpoint_v1, 2: compat.checkpoint_v2, 3: compat.checkpoint_v3, 4: compat.checkpoint_v4}
"""Version n -> n + 1, applied in turn up to CHECKPOINT_VERSION."""

LoadState = Callable[[dict, int, Path], Any]
"""The evolver's loader of an optimiser block ``{"name", "state"}`` of generation g (a one-line MavError
naming the path if it does not fit the run's optimiser)."""


@dataclass(frozen=True)
class StageState:
    """Where incremental evolution stands (``mav.evolver.stages``): the stage index, the validations
    in a row at its success rate, its first generation, and the first generation of every stage so far."""

    index: int = 0
    held: int = 0
    start: int = 0
    starts: tuple[int, ...] = (0,)

    def of(self, generation: int) -> int:
        """The stage that flew ``generation`` (a generation of this run so far)."""
        return bisect.bisect_right(self.starts, generation) - 1


@dataclass
class Checkpoint:
    """A validated checkpoint with the history it fixes."""

    state: Any  # the optimiser's state; every kind has ``generation``
    champion: Individual
    history_text: str  # header and the checkpoint's rows, byte for byte
    history: list[HistoryRow]
    wall_s: float
    kernel_s: float
    agent_steps: int
    stage: StageState = field(default_factory=lambda: StageState())
    generation: int = 0


def write_checkpoint(run_dir: Path | str, exp: Experiment, *, generation: int, optimizer: dict,
                     champion_doc: dict | None, history_rows: int, wall_s: float, kernel_s: float,
                     agent_steps: int, stage: StageState) -> None:
    """Write ``checkpoint.json`` (atomically); ``optimizer`` is the block ``{"name", "state"}``."""
    doc = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "generation": generation,
        "optimizer": optimizer,
        "history_rows": history_rows,
        "config_sha256": config_digest(exp),
        "champion": champion_doc,
        "wall_s": wall_s,
        "kernel_s": kernel_s,
        "agent_steps": agent_steps,
        "stage": {"index": stage.index, "held": stage.held, "start_generation": stage.start,
                  "starts": list(stage.starts)},
        "rng": "every stream is derived from (seed, purpose, generation): nothing else to store",
    }
    doc["sha256"] = checkpoint_digest(doc)
    atomic_write_text(RunDir(run_dir).checkpoint_path, json.dumps(doc))


def checkpoint_digest(doc: dict) -> str:
    """The sha256 of a checkpoint's contents but its own ``sha256`` (canonical JSON: sorted keys;
    Python's floats round-trip through JSON exactly, so a read gives the digest it was written with)."""
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _document(path: Path) -> tuple[dict, int]:
    """The checkpoint's JSON and its version, checked for format and a supported version."""
    text = read_run_file(path, "a checkpoint")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MavError(f"{path}: damaged (not valid JSON: {e.msg})") from None
    except RecursionError:
        raise MavError(f"{path}: damaged (nested too deeply)") from None
    if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
        raise MavError(f"{path}: not a mav checkpoint")
    version = doc.get("version")
    if version not in (*_UPGRADES, CHECKPOINT_VERSION):
        raise MavError(f"{path}: checkpoint version {version!r} is not supported")
    return doc, version


def stored_generation(run_dir: Path | str) -> int:
    """The generation a checkpoint is of, read without checking the rest against the run (the
    sweep's quick look at many runs; ``read_checkpoint`` checks everything)."""
    path = RunDir(run_dir).checkpoint_path
    doc, _ = _document(path)
    return int(_number(doc, "generation", path, integer=True))


def _number(doc: dict, key: str, path: Path, *, integer: bool = False) -> float:
    v = doc.get(key)
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or not math.isfinite(v) or v < 0:
        kind = "a non-negative integer" if integer else "a non-negative number"
        raise MavError(f"{path}: damaged ({key!r} is {json.dumps(v)[:40]}, not {kind})")
    return v


def read_checkpoint(run_dir: Path | str, exp: Experiment, stored: Experiment, *, load_state: LoadState) -> Checkpoint:
    """Validate checkpoint, configuration and history together; any problem is one line.

    ``stored`` is the run's config.json (``load_run_config``), ``exp`` the experiment to continue;
    ``load_state`` loads the optimiser's block (the evolver's: the shared model knows no optimiser).
    """
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT
    original, version = _document(path)
    doc = original
    for v in range(version, CHECKPOINT_VERSION):
        doc = _UPGRADES[v](doc)
    g = int(_number(doc, "generation", path, integer=True))
    if g < 1 or g > stored.generations:
        raise MavError(f"{path}: damaged (generation {g} outside 1-{stored.generations}, the run's generations)")
    rows = int(_number(doc, "history_rows", path, integer=True))
    if rows != g:
        raise MavError(f"{path}: damaged ({rows} history rows for generation {g})")
    wall_s, kernel_s = _number(doc, "wall_s", path), _number(doc, "kernel_s", path)
    agent_steps = int(_number(doc, "agent_steps", path, integer=True))
    if version >= 2 and doc.get("config_sha256") not in config_digests(config_doc(run_dir)):
        raise MavError(f"{run_dir / CONFIG} was changed after the checkpoint was written "
                       f"(only --generations may change when resuming)")
    block = doc.get("optimizer")
    if not isinstance(block, dict) or not isinstance(block.get("state"), dict):
        raise MavError(f"{path}: damaged (no optimizer state)")
    state = load_state(block, g, path)
    stage = _stage(doc, g, path, exp)
    champion = _champion(doc, version, run_dir, path, exp, stage)
    history_text, history = read_history(run_dir, rows, old_header=version < 4, optimizer=block["name"],
                                         cols=history_columns(exp))
    check_against_history(state, champion, history, path, run_dir / HISTORY)
    # last, so that the checks above name what is wrong where they can
    if version >= 5 and original.get("sha256") != checkpoint_digest(original):
        raise MavError(f"{path}: damaged (its contents do not match the sha256 it was written with: edited or "
                       f"corrupted; `mav evolve --overwrite` starts the run again)")
    return Checkpoint(state, champion, history_text, history, float(wall_s), float(kernel_s), agent_steps, stage, g)


def check_against_history(state: Any, champion: Individual, history: list[HistoryRow], path: Path,
                          hist_path: Path) -> None:
    """What a checkpoint says that the history also says must agree: every told fitness (CMA-ES and
    OpenAI-ES keep them) gives its generation's best, mean and worst fitness, and the champion its
    generation's best fitness and validated success rate (the history writes them from the same
    float64s, in repr: equal bit for bit)."""
    for g, row in enumerate(getattr(state, "told", None) or ()):
        f = np.asarray(row, dtype=np.float64)
        told = (f[best_index(f)], f.mean(), f.min())
        if not np.isfinite(told[1]):  # as the loop reduces a generation with NaN fitness
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN generation: NaN
                told = (told[0], np.nanmean(f), np.nanmin(f))
        kept = tuple(history[g][k] for k in ("best_fitness", "mean_fitness", "worst_fitness"))
        if not all(_same(a, b) for a, b in zip(told, kept, strict=True)):
            raise MavError(f"{path}: damaged (the told fitness of generation {g} does not give the best, mean "
                           f"and worst fitness of {hist_path})")
    row = history[champion.generation]
    if not ((champion.fitness is None or _same(champion.fitness, row["best_fitness"]))
            and _same(champion.validation.success_rate, row["validation_success_rate"])):
        raise MavError(f"{path}: damaged (its champion's fitness or validated success rate is not what "
                       f"{hist_path} records for generation {champion.generation})")


def _same(a: Any, b: Any) -> bool:
    """Equal floats, NaN equal to NaN (a history cell of None is no figure)."""
    if a is None or b is None:
        return a is b
    return float(a) == float(b) or (math.isnan(float(a)) and math.isnan(float(b)))


def _stage(doc: dict, g: int, path: Path, exp: Experiment) -> StageState:
    raw = doc.get("stage")
    if not isinstance(raw, dict):
        raise MavError(f"{path}: damaged (no stage)")
    index, held, start, starts = (raw.get(k) for k in ("index", "held", "start_generation", "starts"))
    ints = [index, held, start, *(starts if isinstance(starts, list) else [None])]
    if any(not isinstance(v, int) or isinstance(v, bool) or v < 0 for v in ints):
        raise MavError(f"{path}: damaged (the stage's index, held, start_generation and starts must be "
                       f"non-negative integers)")
    if (index > len(exp.stages) or len(starts) != index + 1 or starts[0] != 0 or starts[-1] != start
            or any(b <= a for a, b in zip(starts, starts[1:], strict=False)) or start > g):
        raise MavError(f"{path}: damaged (stage {index} starting at generation {start}, starts {starts}, "
                       f"does not fit a run of {len(exp.stages) + 1} stages at generation {g})")
    return StageState(index, held, start, tuple(starts))


def _champion(doc: dict, version: int, run_dir: Path, path: Path, exp: Experiment, stage: StageState) -> Individual:
    if version == 1:  # the champion was the generation-best of champion_generation
        cg = doc.get("champion_generation")
        if not isinstance(cg, int) or isinstance(cg, bool) or not 0 <= cg < doc["generation"]:
            raise MavError(f"{path}: damaged (champion_generation {cg!r})")
        champ = load_individual(RunDir(run_dir).best_path(cg))
    else:
        raw = doc.get("champion")
        if not isinstance(raw, dict):
            raise MavError(f"{path}: damaged (no champion)")
        if raw.get("version") == 1:  # a checkpoint written before per-kind scenarios (docs/model.md §9.2)
            raw = upgrade_v1(raw)
        try:
            champ = Individual.model_validate(raw)
        except ValidationError as e:
            first = e.errors()[0]
            raise MavError(f"{path}: damaged champion ({'.'.join(map(str, first['loc']))}: {first['msg']})") from None
    if champ.validation is None or champ.generation >= doc["generation"]:
        raise MavError(f"{path}: damaged (its champion is not a validated individual of an earlier generation)")
    if config_digest(champ.experiment) != config_digest(exp.stage_experiment(stage.of(champ.generation))):
        raise MavError(f"{path}: its champion belongs to another configuration")
    return champ
