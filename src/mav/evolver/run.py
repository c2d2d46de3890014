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

import bisect
import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from mav.evolver.optimizers import Optimizer, make_optimizer
from mav.shared import kernel as K
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import GenerationStarts, summarise, validation_starts
from mav.shared.files import (
    atomic_write_text,
    make_dirs,
)
from mav.shared.individual import (
    Individual,
    load_individual,
    make_individual,
    save_individual,
    upgrade_v1,
)
from mav.shared.rundir import (
    BESTS,
    CHAMPION,
    CHECKPOINT,
    CONFIG,
    HISTORY,
    LOCK,
    default_name,
    read_run_file,
    saved_bests,
)
from mav.shared.rundir.history import CITY_HISTORY_COLUMNS as CITY_HISTORY_COLUMNS  # re-exported
from mav.shared.rundir.history import HISTORY_COLUMNS, HistoryRow, HistoryWriter, read_history
from mav.shared.rundir.history import columns as history_columns
from mav.shared.rundir.lock import RunLock, in_use_error
from mav.shared.rundir.lock import (
    lock_owner_alive as lock_owner_alive,  # re-exported (studies.report)
)
from mav.shared.rundir.lock import lock_record as lock_record  # re-exported (studies.report)
from mav.shared.rundir.lock import process_start as process_start  # re-exported (tests)
from mav.shared.scenarios import (
    error_loc,
    scenario_v1,
    upgrade_scenario_v1,
    without_default_readings,
)
from mav.shared.simulate import Starts, simulate
from mav.shared.waits import long_wait

CHECKPOINT_FORMAT = "mav-checkpoint"
CHECKPOINT_VERSION = 5
"""5: the checkpoint carries the sha256 of its own contents; 4: stages; 3: the optimiser; 1-2: the GA."""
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


@dataclass(frozen=True)
class StageState:
    """Where incremental evolution stands (the module docstring): the stage index, the validations in a
    row at its success rate, its first generation, and the first generation of every stage so far."""

    index: int = 0
    held: int = 0
    start: int = 0
    starts: tuple[int, ...] = (0,)

    def of(self, generation: int) -> int:
        """The stage that flew ``generation`` (a generation of this run so far)."""
        return bisect.bisect_right(self.starts, generation) - 1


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


# ----------------------------------------------------------------------------- run directories


def prepare_run_dir(out: Path | str, *, create: bool = False) -> None:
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
        reason = "read-only file system" if _read_only(base) else "permission denied"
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
    tmp = tuple(f".{n}." for n in (CONFIG, HISTORY, CHAMPION, CHECKPOINT))
    return [n for n in names if n not in own and not (n.startswith(tmp) and n.endswith(".tmp"))]


def _read_only(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def default_run_dir(exp: Experiment, root: Path = Path("runs")) -> Path:
    """runs/<scenario>[-city]-arch<N>-seed<S>, with -2, -3, ... if taken."""
    base = default_name(exp)
    path = root / base
    i = 2
    while path.exists():
        path = root / f"{base}-{i}"
        i += 1
    return path


def load_run_config(run_dir: Path | str) -> Experiment:
    """The resolved experiment of a run directory."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        what = "no such directory" if not run_dir.exists() else "a file, not a run directory"
        raise MavError(f"{run_dir}: {what}")
    path = run_dir / CONFIG
    if not path.exists():
        raise MavError(f"{run_dir} is not a run directory (no {CONFIG})")
    text = read_run_file(path, "the run's configuration")
    try:
        return Experiment.model_validate_json(_upgraded_config_text(text))
    except ValidationError as e:
        first = e.errors()[0]
        where = ".".join(str(p) for p in error_loc(first["loc"])) or "document"
        raise MavError(f"{path}: invalid configuration ({where}: {first['msg']})") from None
    except ValueError as e:
        raise MavError(f"{path}: invalid configuration ({str(e).splitlines()[0]})") from None


def _upgraded_config_text(text: str) -> str:
    """config.json's text, its scenario block upgraded when a run begun before per-kind scenarios wrote it."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError):
        return text  # validation names the problem
    if not (isinstance(doc, dict) and isinstance(doc.get("scenario"), dict)):
        return text
    up = upgrade_scenario_v1(doc["scenario"])
    return text if up == doc["scenario"] else json.dumps({**doc, "scenario": up})


def _config_digests(doc: dict) -> set[str]:
    """The digests a checkpoint may hold for config.json ``doc``: of the file as it is, and with its
    scenario block in the other format (format 1 stated every kind's fields: a run begun before
    per-kind scenarios, whose config.json a resume rewrites)."""
    out = {config_digest(doc)}
    if isinstance(doc.get("scenario"), dict):
        block = upgrade_scenario_v1(doc["scenario"])
        out |= {config_digest({**doc, "scenario": b}) for b in (block, scenario_v1(block))}
    return out


def config_digest(config: Experiment | dict) -> str:
    """SHA-256 of a configuration as its config.json holds it, without ``generations`` (the one
    field a resume may change); keys sorted, so only a change of a value changes the digest."""
    doc = json.loads(config.model_dump_json()) if isinstance(config, Experiment) else dict(config)
    doc.pop("generations", None)
    if isinstance(doc.get("scenario"), dict):  # a config.json from before the readings has none
        doc["scenario"] = without_default_readings(doc["scenario"])
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _remove_temporaries(run_dir: Path) -> None:
    """Temporary files of atomic writes that a killed process left (the lock is held: none is live)."""
    names = (CONFIG, HISTORY, CHAMPION, CHECKPOINT)
    try:
        for f in run_dir.glob(".*.tmp"):
            if any(f.name.startswith(f".{n}.") for n in names):
                f.unlink()
        if (run_dir / BESTS).is_dir():
            for f in (run_dir / BESTS).glob(".gen_*.json.*.tmp"):
                f.unlink()
    except OSError:
        pass  # harmless leftovers; a read-only directory fails on its first write anyway


def _clear_run(run_dir: Path) -> None:
    """Remove the files a run writes (never anything else in the directory)."""
    try:
        for name in (CHECKPOINT, CHAMPION, HISTORY, CONFIG):
            p = run_dir / name
            if p.is_dir():
                raise MavError(f"{p}: is a directory, not a file of the run")
            p.unlink(missing_ok=True)
        for _, f in saved_bests(run_dir):
            f.unlink()
    except OSError as e:
        raise MavError(f"cannot clear the run directory {run_dir}: {(e.strerror or str(e)).lower()}") from None


# ----------------------------------------------------------------------------- checkpoint


@dataclass
class _Resume:
    """A validated checkpoint with the history it fixes."""

    state: Any  # the optimiser's state; every kind has ``generation``
    champion: Individual
    history_text: str  # header and the checkpoint's rows, byte for byte
    history: list[HistoryRow]
    wall_s: float
    kernel_s: float
    agent_steps: int
    stage: StageState = field(default_factory=lambda: StageState())


def _write_checkpoint(run_dir: Path, exp: Experiment, opt: Optimizer, state: Any, champion_doc: dict | None,
                      history_rows: int, wall_s: float, kernel_s: float, agent_steps: int,
                      stage: StageState) -> None:
    doc = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "generation": opt.generation(state),
        "optimizer": {"name": opt.name, "state": opt.state_dict(state)},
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
    doc["sha256"] = _checkpoint_digest(doc)
    atomic_write_text(run_dir / CHECKPOINT, json.dumps(doc))


def _checkpoint_digest(doc: dict) -> str:
    """The sha256 of a checkpoint's contents but its own ``sha256`` (canonical JSON: sorted keys;
    Python's floats round-trip through JSON exactly, so a read gives the digest it was written with)."""
    body = {k: v for k, v in doc.items() if k != "sha256"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, allow_nan=True).encode()).hexdigest()


def _number(doc: dict, key: str, path: Path, *, integer: bool = False) -> float:
    v = doc.get(key)
    ok = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok or not math.isfinite(v) or v < 0:
        kind = "a non-negative integer" if integer else "a non-negative number"
        raise MavError(f"{path}: damaged ({key!r} is {json.dumps(v)[:40]}, not {kind})")
    return v


def _read_checkpoint(run_dir: Path, exp: Experiment, stored: Experiment) -> _Resume:
    """Validate checkpoint, configuration and history together; any problem is one line."""
    path = run_dir / CHECKPOINT
    text = read_run_file(path, "a checkpoint")
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise MavError(f"{path}: damaged (not valid JSON: {e.msg})") from None
    if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
        raise MavError(f"{path}: not a mav checkpoint")
    version = doc.get("version")
    if version not in (1, 2, 3, 4, CHECKPOINT_VERSION):
        raise MavError(f"{path}: checkpoint version {version!r} is not supported")
    g = int(_number(doc, "generation", path, integer=True))
    if g < 1 or g > stored.generations:
        raise MavError(f"{path}: damaged (generation {g} outside 1-{stored.generations}, the run's generations)")
    rows = int(_number(doc, "history_rows", path, integer=True))
    if rows != g:
        raise MavError(f"{path}: damaged ({rows} history rows for generation {g})")
    wall_s, kernel_s = _number(doc, "wall_s", path), _number(doc, "kernel_s", path)
    agent_steps = int(_number(doc, "agent_steps", path, integer=True))
    if version >= 2 and doc.get("config_sha256") not in _config_digests(_config_doc(run_dir)):
        raise MavError(f"{run_dir / CONFIG} was changed after the checkpoint was written "
                       f"(only --generations may change when resuming)")
    state = _optimizer_state(doc, version, g, path, exp)
    stage = _checkpoint_stage(doc, version, g, path, exp)
    champion = _checkpoint_champion(doc, version, run_dir, path, exp, stage)
    name = "ga" if version < 3 else exp.optimizer.name
    history_text, history = read_history(run_dir, rows, old_header=version < 4, optimizer=name,
                                         cols=history_columns(exp))
    _check_against_history(state, champion, history, path, run_dir / HISTORY)
    # last, so that the checks above name what is wrong where they can
    if version >= 5 and doc.get("sha256") != _checkpoint_digest(doc):
        raise MavError(f"{path}: damaged (its contents do not match the sha256 it was written with: edited or "
                       f"corrupted; `mav evolve --overwrite` starts the run again)")
    return _Resume(state, champion, history_text, history, float(wall_s), float(kernel_s), agent_steps, stage)


def _check_against_history(state: Any, champion: Individual, history: list[HistoryRow], path: Path,
                           hist_path: Path) -> None:
    """What a checkpoint says that the history also says must agree: every told fitness (CMA-ES
    keeps them) gives its generation's best, mean and worst fitness, and the champion its
    generation's best fitness and validated success rate (the history writes them from the same
    float64s, in repr: equal bit for bit)."""
    for g, row in enumerate(getattr(state, "told", None) or ()):
        f = np.asarray(row, dtype=np.float64)
        told = (f[K.best_index(f)], f.mean(), f.min())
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


def _checkpoint_stage(doc: dict, version: int, g: int, path: Path, exp: Experiment) -> StageState:
    """The stage of a checkpoint (versions 1-3 had none: stage 0 from generation 0)."""
    if version < 4:
        return StageState()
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


def _optimizer_state(doc: dict, version: int, g: int, path: Path, exp: Experiment) -> Any:
    """The optimiser's state from a checkpoint (versions 1-2 held the GA's population only)."""
    opt = make_optimizer(exp.optimizer)
    if version < 3:
        if opt.name != "ga":
            raise MavError(f"{path}: a GA checkpoint, but the run's optimiser is {opt.name}")
        raw = {"generation": g, "population": _population(doc.get("population"), path, exp).tolist()}
    else:
        block = doc.get("optimizer")
        if not isinstance(block, dict) or not isinstance(block.get("state"), dict):
            raise MavError(f"{path}: damaged (no optimizer state)")
        if block.get("name") != opt.name:
            raise MavError(f"{path}: a checkpoint of optimiser {block.get('name')!r}, but the run's is {opt.name}")
        raw = block["state"]
    try:
        state = opt.load_state(raw, exp.genome_length, exp.seed)
    except MavError as e:
        raise MavError(f"{path}: damaged ({str(e).removeprefix('checkpoint: ')})") from None
    if opt.generation(state) != g:
        raise MavError(f"{path}: damaged (the optimiser's state is of generation {opt.generation(state)}, not {g})")
    return state


def _config_doc(run_dir: Path) -> dict:
    """config.json as JSON (already validated by ``load_run_config``)."""
    return json.loads(read_run_file(run_dir / CONFIG, "the run's configuration"))


def _population(raw: Any, path: Path, exp: Experiment) -> np.ndarray:
    P, G = exp.population, exp.genome_length
    if raw is None:
        raise MavError(f"{path}: damaged (no population)")
    if (not isinstance(raw, list) or len(raw) != P
            or not all(isinstance(r, list) and len(r) == G for r in raw)):
        raise MavError(f"{path}: damaged (the population is not {P} genomes of {G} genes)")
    if not all(type(v) in (int, float) for r in raw for v in r):
        raise MavError(f"{path}: damaged (the population holds values that are not numbers)")
    pop = np.asarray(raw, dtype=np.float64)
    if not np.isfinite(pop).all():
        raise MavError(f"{path}: damaged (the population holds non-finite genes)")
    return pop


def _checkpoint_champion(doc: dict, version: int, run_dir: Path, path: Path, exp: Experiment,
                         stage: StageState) -> Individual:
    if version == 1:  # the champion was the generation-best of champion_generation
        cg = doc.get("champion_generation")
        if not isinstance(cg, int) or isinstance(cg, bool) or not 0 <= cg < doc["generation"]:
            raise MavError(f"{path}: damaged (champion_generation {cg!r})")
        champ = load_individual(run_dir / BESTS / f"gen_{cg:06d}.json")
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


def _load_resume(run_dir: Path, exp: Experiment) -> _Resume | None:
    """The run to continue in ``run_dir`` (None: nothing checkpointed yet), checked against ``exp``."""
    stored = load_run_config(run_dir)
    if config_digest(stored) != config_digest(exp):
        raise MavError(f"{run_dir} holds a run of another configuration (only generations may differ)")
    if not (run_dir / CHECKPOINT).exists():
        return None
    ck = _read_checkpoint(run_dir, exp, stored)
    if exp.generations < ck.state.generation:
        raise MavError(f"{run_dir} has done {ck.state.generation} generations: --generations must be "
                       f"at least {ck.state.generation}")
    return ck


_CHECKED: dict[tuple, _Resume] = {}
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
    ck = _load_resume(run_dir, exp)
    _CHECKED.clear()
    if ck is not None:
        _CHECKED[key] = ck  # for the ``evolve`` that follows (its own checks of the directory run again)
    done = 0 if ck is None else ck.state.generation
    if done < exp.generations and not os.access(run_dir, os.W_OK):
        reason = "read-only file system" if _read_only(run_dir) else "permission denied"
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
        prepare_run_dir(run_dir)  # before anything is written
    make_dirs(run_dir)
    try:
        lock = RunLock(run_dir).acquire()
    except MavError:
        if resume and (run_dir / CONFIG).exists() and not os.access(run_dir, os.W_OK):
            ck = _load_resume(run_dir, exp)  # a finished run on a read-only disk needs no writing
            if ck is not None and ck.state.generation >= exp.generations:
                return RunResult(run_dir, "finished", ck.state.generation, ck.champion, ck.wall_s,
                                 ck.kernel_s, ck.agent_steps, ck.history, ck.state.generation)
        raise
    try:
        _remove_temporaries(run_dir)
        ck = None
        if overwrite:
            _clear_run(run_dir)
        elif resume and (run_dir / CONFIG).exists():
            ck = _CHECKED.pop(_resume_key(run_dir, exp), None) or _load_resume(run_dir, exp)
            if ck is None:  # a run killed before its first checkpoint: start it again
                _clear_run(run_dir)
            elif ck.state.generation >= exp.generations:
                return RunResult(run_dir, "finished", ck.state.generation, ck.champion, ck.wall_s,
                                 ck.kernel_s, ck.agent_steps, ck.history, ck.state.generation)
        if ck is None:
            prepare_run_dir(run_dir, create=True)
        return _run(exp, run_dir, ck, opt, state0, tasks, lock, on_progress, should_stop)
    finally:
        lock.release()


def _run(exp: Experiment, run_dir: Path, ck: _Resume | None, opt: Optimizer, state0: Any, tasks: _StageTasks,
         lock: RunLock, on_progress: Callable[[Progress], None] | None,
         should_stop: Callable[[], bool] | None) -> RunResult:
    make_dirs(run_dir / BESTS)
    atomic_write_text(run_dir / CONFIG, exp.model_dump_json(indent=1) + "\n")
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
