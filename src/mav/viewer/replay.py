"""Replay: re-simulate a saved individual with the batch kernel in recording mode (docs/model.md §9).

The viewer never re-implements the model: ``Replay.build`` calls ``mav.shared.simulate.simulate``
with ``record=True``, the very kernel evolution used, and cuts its recording into one
``EpochReplay`` per epoch. The viser app, the HTML export and the Rerun export all read these
arrays, so the three outputs show the same flights.

Shapes use the shared alphabet: E epochs, M MAVs in a team, T steps of one epoch (rows 0..T).

Step numbering, the same in every viewer text (docs/model.md §10.4): row t, "step t", is the state
after t steps of the epoch; step 0 is the start and step T, the epoch's length, its end. The network's
inputs and outputs recorded in row t are what it sensed in that state and decided for the next step.
A MAV's flight ends "at step k" (``EpochReplay.ended_at``) when row k is the first in which it no
longer flies: the step in which its end unit fired, or in which it left the box, crashed or ran out
of energy. So a single MAV that hits the target "after 286 steps" hits it "at step 286".
Frames: world Y up; forward f, up u, right r = f x u (docs/model.md §2). The aircraft's body frame, for
drawing, is x = forward, y = up, z = right, so ``world_from_body`` has columns (f, u, r).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from mav.shared import kernel as K
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import evaluation_starts, validation_starts
from mav.shared.individual import Individual, load_individual
from mav.shared.rundir import BESTS, CHAMPION, RunDir
from mav.shared.rundir.history import stages_of
from mav.shared.simulate import BatchResult, Recording, Starts, fitness, simulate

DEFAULT_EPOCHS = 4
"""Epochs replayed when the user asks for no number."""
MAX_EPOCHS = 64
"""More epochs than this are refused: a team recording is about 11 MB per epoch."""
_BATCH = 8
"""Epochs per recording kernel call (bounds the memory of the full-length recording buffers)."""
MAX_RECORDING_BYTES = 2 * 1024**3
"""Memory a recording kernel call may take: its buffers hold every step up to ``energy_steps``."""

OUTCOME_NAMES = ("fail", "half_success", "success")
"""Names of kernel.FAIL, HALF_SUCCESS, SUCCESS."""
OUTCOME_WORDS = {"fail": "failed", "half_success": "half success", "success": "success"}
"""How an epoch's outcome reads in the viewers."""
ENDING_WORDS = {"still_flying": "flying", "success": "hit the target", "fired_away": "fired away from the target",
                "left_box": "left the box", "out_of_energy": "out of energy",
                "crashed": "crashed into a building or the ground"}
"""How a MAV's ending (kernel.ENDING_NAMES) reads in the viewers."""


def steps_text(n: int) -> str:
    """'1 step', '286 steps'."""
    return f"{n} step" if n == 1 else f"{n} steps"


def input_names(exp: Experiment) -> list[str]:
    """Names of the network's sensor inputs (docs/model.md §3, §6.3, §11.3: ray_AZ_EL in degrees)."""
    city = exp.scenario.world.city
    rays = [f"ray_{az:g}_{el:g}" for az, el in city.rays] if city is not None else []
    return ["psi", "theta", "phi", "distance", *exp.scenario.spec.extra_inputs, *rays]


def output_names(exp: Experiment) -> list[str]:
    """Names of the network's outputs: rotations (tanh), then the end unit (docs/model.md §4.1)."""
    arch = exp.architecture
    return ["yaw"] + (["pitch"] if arch.pitch else []) + (["roll"] if arch.roll else []) + ["end"]


# What each sensor of docs/model.md §3 measures; how it reads depends on the encoding (below).
_SENSOR_WORDS = {
    "psi": "horizontal angle from the nose to the target, positive when the target is to the right",
    "theta": "vertical angle from the nose to the target, positive when the target is above the nose",
    "phi": "bank angle of the aircraft, positive when the right wing is down",
    "distance": "distance to the target's centre",
}
_ANGLE_SCALE_WORDS = {"fraction_of_pi": "the angle / 180°", "radians": "the angle in radians",
                      "degrees": "the angle in degrees"}


def _angle_reading(sc, name: str, discrete: bool) -> str:
    """How an angle input reads (docs/model.md §3, §10.8)."""
    if not discrete:
        return _ANGLE_SCALE_WORDS[sc.angle_scale]
    band = f"0 within ±{sc.deadband_deg:g}°"
    if name == "phi" and sc.discrete_roll == "levels5":
        from mav.shared.scenarios.base import LEVELS5_BOUND_DEG

        return f"-1, -0.5, 0, +0.5 or +1 (±1 beyond {LEVELS5_BOUND_DEG:g}° of bank), {band}"
    return f"its sign, -1, 0 or +1, {band}"


def _distance_reading(sc, discrete: bool) -> str:
    """How the distance input reads (docs/model.md §3, §10.8)."""
    r = sc.target_radius_gu
    if discrete:
        return f"1 inside the target (within {r:g} GU), else 0"
    return {"diagonal": f"the distance / the box diagonal ({sc.world.diagonal_gu:.0f} GU)",
            "gu": "the distance in GU", "target_radius": f"the distance / the target radius ({r:g} GU)"}[sc.distance_scale]


def input_meanings(exp: Experiment) -> list[str]:
    """One line per input of ``input_names``, in the same order: what it measures and how it reads,
    with this experiment's encoding and values, citing docs/model.md (§3, the scenario's own inputs
    from its registry row, §11.3 for the city's rays)."""
    sc, discrete = exp.scenario, exp.architecture.input == "discrete"
    out = [f"{_SENSOR_WORDS[n]}; reads {_angle_reading(sc, n, discrete)} (docs/model.md §3)"
           for n in ("psi", "theta", "phi")]
    out.append(f"{_SENSOR_WORDS['distance']}; reads {_distance_reading(sc, discrete)} (docs/model.md §3)")
    fields = {k: getattr(sc, k) for k in type(sc).model_fields}
    out += [text.format(**fields) for text in sc.spec.extra_input_meanings]
    city = sc.world.city
    for az, el in city.rays if city is not None else ():
        where = f"range sensor at azimuth {az:g}° (+: towards the right wing), elevation {el:g}°"
        if discrete:
            reads = f"1 when a building or the ground is within {city.ray_range_gu:g} GU, else 0"
        else:
            reads = (f"distance to the nearest building or the ground / {city.ray_range_gu:g} GU, "
                     "1 = nothing within range")
        out.append(f"{where}; reads {reads} (docs/model.md §11.3)")
    return out


_ROTATION_SIGNS = {"yaw": "positive turns the nose to the right", "pitch": "positive raises the nose",
                   "roll": "positive lowers the right wing"}


def output_meanings(exp: Experiment) -> list[str]:
    """One line per output of ``output_names``: what it does (docs/model.md §2, §4)."""
    sc = exp.scenario
    out = [f"{n} in [-1, 1] (tanh), times {sc.max_rotation_deg:g}° per step; {_ROTATION_SIGNS[n]} "
           "(docs/model.md §2)" for n in output_names(exp)[:-1]]
    out.append("the end unit: 1 ends the MAV's flight in this step, a hit when it is within "
               f"{sc.target_radius_gu:g} GU of the target's centre (docs/model.md §2, §4)")
    return out


def world_from_body(fwd: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) with columns f, u, r = f x u: body (x fwd, y up, z right) to world."""
    f = np.asarray(fwd, dtype=np.float64)
    u = np.asarray(up, dtype=np.float64)
    return np.stack([f, u, np.cross(f, u)], axis=-1)


def quat_wxyz_from_frame(fwd: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), w first, of ``world_from_body(fwd, up)``: the one frame conversion.

    Shepperd's method, vectorised; the sign is chosen with w >= 0.
    """
    R = world_from_body(fwd, up)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    trace = m00 + m11 + m22
    cands = np.stack([trace, m00, m11, m22], axis=-1)
    k = np.argmax(cands, axis=-1)
    q = np.empty(R.shape[:-2] + (4,))
    # case w largest
    s = np.sqrt(np.maximum(1.0 + trace, 1e-300)) * 2.0
    qw = np.stack([0.25 * s, (R[..., 2, 1] - R[..., 1, 2]) / s, (R[..., 0, 2] - R[..., 2, 0]) / s,
                   (R[..., 1, 0] - R[..., 0, 1]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 1e-300)) * 2.0
    qx = np.stack([(R[..., 2, 1] - R[..., 1, 2]) / s, 0.25 * s, (R[..., 0, 1] + R[..., 1, 0]) / s,
                   (R[..., 0, 2] + R[..., 2, 0]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 + m11 - m22, 1e-300)) * 2.0
    qy = np.stack([(R[..., 0, 2] - R[..., 2, 0]) / s, (R[..., 0, 1] + R[..., 1, 0]) / s, 0.25 * s,
                   (R[..., 1, 2] + R[..., 2, 1]) / s], axis=-1)
    s = np.sqrt(np.maximum(1.0 - m00 - m11 + m22, 1e-300)) * 2.0
    qz = np.stack([(R[..., 1, 0] - R[..., 0, 1]) / s, (R[..., 0, 2] + R[..., 2, 0]) / s,
                   (R[..., 1, 2] + R[..., 2, 1]) / s, 0.25 * s], axis=-1)
    for i, cand in enumerate((qw, qx, qy, qz)):
        sel = k == i
        q[sel] = cand[sel]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


@dataclass(frozen=True)
class EpochReplay:
    """One recorded epoch, cut to its length T (rows 0..T).

    pos_world, fwd_world, up_world (M, T+1, 3); energy, dist_gu (M, T+1); flying (M, T+1) bool;
    net (M, T+1, n_in + n_out): inputs, tanh rotation outputs, end unit (0/1), zero once ended;
    target_pos_world (T+1, 3); target_state (T+1,) bool (evasive: detected, team: damaged).
    ending, end_step, d_start_gu, d_end_gu (M,); outcome (kernel.FAIL/HALF_SUCCESS/SUCCESS).
    A MAV that ended before the epoch did keeps its final state in the rows after its end.
    """

    index: int
    length: int
    pos_world: np.ndarray
    fwd_world: np.ndarray
    up_world: np.ndarray
    energy: np.ndarray
    flying: np.ndarray
    dist_gu: np.ndarray
    net: np.ndarray
    target_pos_world: np.ndarray
    target_state: np.ndarray
    ending: np.ndarray
    end_step: np.ndarray
    d_start_gu: np.ndarray
    d_end_gu: np.ndarray
    outcome: int

    @property
    def n_mavs(self) -> int:
        return self.pos_world.shape[0]

    @property
    def n_steps(self) -> int:
        """Rows of the epoch: length + 1."""
        return self.length + 1

    @cached_property
    def ended_at(self) -> np.ndarray:
        """The step at which each MAV's flight ended (M,): the first row in which it no longer flies
        (the step its end unit fired in, or its last move); the epoch's length for a MAV still flying."""
        out = np.full(self.n_mavs, self.length, dtype=np.int64)
        for m in range(self.n_mavs):
            rows = np.flatnonzero(~self.flying[m])
            if rows.size:
                out[m] = int(rows[0])
        return out

    @cached_property
    def quat_wxyz(self) -> np.ndarray:
        """Attitude of every MAV at every row as world_from_body quaternions (M, T+1, 4), w first."""
        return quat_wxyz_from_frame(self.fwd_world, self.up_world)

    @property
    def outcome_name(self) -> str:
        return OUTCOME_NAMES[self.outcome]

    def ending_name(self, m: int) -> str:
        """How MAV m's epoch ended (kernel.ENDING_NAMES)."""
        return K.ENDING_NAMES[int(self.ending[m])]

    @property
    def outcome_words(self) -> str:
        """The outcome in words: 'success', 'half success', 'failed'."""
        return OUTCOME_WORDS[self.outcome_name]

    def ending_words(self, m: int) -> str:
        """How MAV m's epoch ended, in words ('hit the target', 'left the box', ...)."""
        return ENDING_WORDS[self.ending_name(m)]

    def status(self, m: int, t: int) -> str:
        """MAV m at row t in words: 'flying', or how it ended once it has ('hit the target', ...)."""
        return "flying" if t < self.ended_at[m] or (
            self.ending[m] == K.FLYING) else self.ending_words(m)

    def thinks(self, m: int, t: int) -> bool:
        """MAV m's network ran in row t (it was still flying: its inputs and outputs are recorded)."""
        return bool(t < self.ended_at[m])

    def target_moves(self) -> bool:
        """The target's centre changes during the epoch (evasive scenario)."""
        return bool(np.any(np.abs(self.target_pos_world - self.target_pos_world[0]) > 1e-9))


def _cut_epoch(index: int, result: BatchResult, rec: Recording, e: int) -> EpochReplay:
    """Epoch e of a one-genome kernel result (recording row p * E + e = e), ended MAVs' rows filled."""
    T = int(result.length[0, e])
    mav = rec.mav[e, :, : T + 1].copy()  # (M, T+1, N_REC_MAV)
    net = rec.net[e, :, : T + 1].copy()
    tgt = rec.target[e, : T + 1].copy()
    flying = mav[:, :, K.R_FLYING] > 0.5
    M = mav.shape[0]
    for m in range(M):
        # the kernel records a MAV only while it flies, and every MAV once more in the last row;
        # rows in between (after it ended) hold its final state
        rows = np.flatnonzero(flying[m, :T])
        last = int(rows[-1]) if rows.size else -1
        if last + 1 < T:
            mav[m, last + 1 : T] = mav[m, T]
            net[m, last + 1 : T] = 0.0
    steps = result.steps[0, e].astype(np.int64)
    return EpochReplay(
        index=index,
        length=T,
        pos_world=np.ascontiguousarray(mav[:, :, K.R_POS : K.R_POS + 3]),
        fwd_world=np.ascontiguousarray(mav[:, :, K.R_FWD : K.R_FWD + 3]),
        up_world=np.ascontiguousarray(mav[:, :, K.R_UP : K.R_UP + 3]),
        energy=mav[:, :, K.R_ENERGY].copy(),
        flying=mav[:, :, K.R_FLYING] > 0.5,
        dist_gu=mav[:, :, K.R_DIST].copy(),
        net=net,
        target_pos_world=np.ascontiguousarray(tgt[:, :3]),
        target_state=tgt[:, 3] > 0.5,
        ending=result.ending[0, e].copy(),
        end_step=steps,
        d_start_gu=result.d_start[0, e].copy(),
        d_end_gu=result.d_end[0, e].copy(),
        outcome=int(result.outcome[0, e]),
    )


def _concat(results: list[BatchResult], scenario) -> BatchResult:
    """The results of consecutive epoch batches as one result over all their epochs."""
    parts = [np.concatenate([getattr(r, f) for r in results], axis=1)
             for f in ("ending", "d_start", "d_end", "steps", "outcome", "length", "hits")]
    ending, d_start, d_end, steps, outcome, length, hits = parts
    part = BatchResult(ending, d_start, d_end, steps, outcome, length, hits,
                       np.zeros(1), np.zeros(1, np.int32), np.zeros(1, np.int32))
    succ = (outcome == K.SUCCESS).sum(axis=1).astype(np.int32)
    half = (outcome == K.HALF_SUCCESS).sum(axis=1).astype(np.int32)
    return BatchResult(*parts, fitness(part, scenario), succ, half)


@dataclass(frozen=True)
class Replay:
    """An individual re-flown on E epochs: the kernel's result (P = 1) and one EpochReplay per epoch."""

    individual: Individual
    starts: Starts
    result: BatchResult
    epochs: list[EpochReplay]
    label: str = ""
    six_dof: tuple = ()
    """Each epoch flown again in the 6-DoF flight model (``viewer.six_dof.SixDofFlight``, one per
    epoch), when asked (``--six-dof``): the viewers draw its path beside the kinematic one."""

    @property
    def experiment(self) -> Experiment:
        return self.individual.experiment

    @property
    def input_names(self) -> list[str]:
        return input_names(self.experiment)

    @property
    def output_names(self) -> list[str]:
        return output_names(self.experiment)

    @property
    def successes(self) -> int:
        return int((self.result.outcome[0] == K.SUCCESS).sum())

    @property
    def half_successes(self) -> int:
        return int((self.result.outcome[0] == K.HALF_SUCCESS).sum())

    def ending_counts(self) -> dict[str, int]:
        """MAV endings over all epochs, by kernel.ENDING_NAMES."""
        counts = np.bincount(self.result.ending[0].ravel(), minlength=len(K.ENDING_NAMES))
        return {name: int(c) for name, c in zip(K.ENDING_NAMES, counts, strict=True)}

    def description(self) -> str:
        """What was replayed: scenario, architecture, generation."""
        exp = self.experiment
        return f"{exp.scenario.describe()}, {exp.architecture.describe()}, generation {self.individual.generation}"

    def outcome_clauses(self) -> list[str]:
        """How it went: '4/4 epochs successful' and, for a team, '0 half-successes'."""
        out = [f"{self.successes}/{len(self.epochs)} epochs successful"]
        if self.experiment.scenario.kind == "team":
            h = self.half_successes
            out.append(f"{h} half-success" + ("" if h == 1 else "es"))
        return out

    def summary(self) -> str:
        """One line: what was replayed and how it went."""
        return f"{self.description()}: {', '.join(self.outcome_clauses())}"

    def first_success(self) -> int:
        """Index of the first successful epoch (the viewers open on it); 0 when none succeeded."""
        return next((i for i, ep in enumerate(self.epochs) if ep.outcome == K.SUCCESS), 0)

    @classmethod
    def build(cls, individual: Individual, starts: Starts, *, label: str = "") -> Replay:
        """Fly ``individual`` on every epoch of ``starts`` with the recording kernel."""
        exp = individual.experiment
        E = starts.n_epochs
        if E < 1:
            raise MavError("no epochs to replay")
        if E > MAX_EPOCHS:
            raise MavError(f"{E} epochs asked, a replay holds at most {MAX_EPOCHS}")
        genome = individual.genome_array
        batch = epochs_per_call(exp)
        results, epochs = [], []
        for lo in range(0, E, batch):
            sub = starts.subset(slice(lo, min(E, lo + batch)))
            res, rec = simulate(genome, exp.scenario, exp.architecture, sub, record=True)
            results.append(res)
            for e in range(sub.n_epochs):
                epochs.append(_cut_epoch(lo + e, res, rec, e))
            del rec
        return cls(individual=individual, starts=starts, result=_concat(results, individual.experiment.scenario), epochs=epochs,
                   label=label)


def recording_bytes_per_epoch(exp: Experiment) -> int:
    """Bytes the recording kernel's buffers take for one epoch: every MAV's rows up to energy_steps."""
    rows = exp.scenario.energy_steps + 1
    n_net = len(input_names(exp)) + len(output_names(exp))
    return 8 * rows * (exp.scenario.team_size * (K.N_REC_MAV + n_net) + K.N_REC_TARGET)


def _size(n_bytes: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n_bytes < 1024 or unit == "PiB":
            return f"{n_bytes:.0f} {unit}" if unit == "B" else f"{n_bytes:.1f} {unit}"
        n_bytes /= 1024
    return ""  # unreachable


def epochs_per_call(exp: Experiment) -> int:
    """Epochs per recording kernel call within MAX_RECORDING_BYTES; a MavError, before anything is
    allocated, when even one epoch does not fit (a hand-edited ``energy_steps``)."""
    per_epoch = recording_bytes_per_epoch(exp)
    if per_epoch > MAX_RECORDING_BYTES:
        raise MavError(f"energy_steps {exp.scenario.energy_steps}: recording one epoch would need "
                       f"{_size(per_epoch)} of memory, a replay may use at most {_size(MAX_RECORDING_BYTES)}")
    return max(1, min(_BATCH, MAX_RECORDING_BYTES // per_epoch))


def choose_starts(exp: Experiment, *, epochs: int | None = None, seed: int | None = None) -> Starts:
    """The epochs to replay: the first ``epochs`` of the run's validation set, or, with ``seed``,
    ``epochs`` fresh ones (``evaluation_starts``). Default: DEFAULT_EPOCHS."""
    n = DEFAULT_EPOCHS if epochs is None else epochs
    if n < 1:
        raise MavError(f"--epochs must be at least 1 (got {n})")
    if n > MAX_EPOCHS:
        raise MavError(f"--epochs {n}: a replay holds at most {MAX_EPOCHS} epochs")
    if seed is not None:
        if seed < 0:
            raise MavError(f"--seed must be non-negative (got {seed})")
        return evaluation_starts(exp, epochs=n, seed=seed)
    if n > exp.validation_epochs:
        raise MavError(f"--epochs {n}: the run's validation set has only {exp.validation_epochs} epochs "
                       "(give --seed for fresh ones)")
    return validation_starts(exp).subset(slice(0, n))


@dataclass(frozen=True)
class Source:
    """What the user pointed at: one individual file, or a run directory with its generation-bests.

    ``choices`` maps a label ("champion", "generation 25", ...) to an individual file, in display
    order; ``default`` is the label shown first.
    """

    path: Path
    choices: dict[str, Path]
    default: str

    @property
    def is_run(self) -> bool:
        return self.path.is_dir()

    def load(self, label: str | None = None) -> Individual:
        """The individual behind ``label`` (default: ``default``)."""
        label = self.default if label is None else label
        if label not in self.choices:
            raise MavError(f"{self.path}: no individual {label!r}")
        return load_individual(self.choices[label])


def generation_label(generation: int, stage: int | None = None) -> str:
    """"generation 25", or "generation 25 (stage 1)" for a run with stages."""
    return f"generation {generation}" + ("" if stage is None else f" (stage {stage})")


def open_source(path: Path | str) -> Source:
    """An individual file, or a run directory (champion.json and bests/gen_NNNNNN.json)."""
    path = Path(path)
    if not path.exists():
        raise MavError(f"{path}: no such file or directory")
    if path.is_file():
        return Source(path=path, choices={path.stem: path}, default=path.stem)
    run = RunDir(path)
    champion, bests = run.champion_path, run.bests()
    stages = stages_of(path) if bests else {}
    choices = {generation_label(gen, stages.get(gen)): b for gen, b in bests.items()}
    if champion.is_file():
        choices = {"champion": champion, **choices}
        default = "champion"
    elif choices:
        default = list(choices)[-1]
    else:
        raise MavError(f"{path}: not a run directory (no {CHAMPION} and no {BESTS}/gen_*.json)")
    return Source(path=path, choices=choices, default=default)
