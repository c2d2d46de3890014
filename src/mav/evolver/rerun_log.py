"""`mav evolve --rrd FILE`: the fitness curves of a run as a Rerun recording, as it evolves.

Entities, on a ``generation`` sequence timeline:

    fitness/best, fitness/mean, fitness/worst       the generation's fitness (equation 1 or 2)
    successes/best                                  successes of the generation-best (of the epochs)
    validation/champion_success_rate                the champion's validation success rate
    validation/best_success_rate                    the validated generation-best's (validated generations)
    __properties/run                                scenario, architecture, seed, generations, config

An observer of the generation loop (``mav.evolver.observers``). The file is rebuilt in memory from the rows seen so far and written atomically through
``mav.shared.files`` every few seconds and at the end (a curve of a few thousand points takes
milliseconds): Rerun's own file sink blocks forever on a full disk, and a killed run keeps the
curves up to the last write. Every recording has a fresh id.
"""

from __future__ import annotations

import time
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

from mav.evolver.loop import GenerationRecord
from mav.evolver.observers import Progress, progress_of
from mav.shared.config import Experiment
from mav.shared.files import atomic_write_bytes

WRITE_EVERY_S = 5.0
"""Seconds between rewrites of the file while the run goes on."""

CURVES = {
    "fitness/best": ("best fitness", (40, 110, 230)),
    "fitness/mean": ("mean fitness", (30, 160, 70)),
    "fitness/worst": ("worst fitness", (200, 40, 60)),
    "successes/best": ("best successes", (40, 110, 230)),
    "validation/champion_success_rate": ("champion validation success", (230, 120, 20)),
    "validation/best_success_rate": ("generation-best validation success", (150, 60, 200)),
}
"""Entity -> (series name, colour)."""


def _value(p: Progress, name: str) -> float | None:
    v = getattr(p, name, None)
    return None if v is None else float(v)


class FitnessLog:
    """Logs best, mean and worst fitness, best successes and the validation rates per generation."""

    def __init__(self, path: Path | str, exp: Experiment) -> None:
        self.path = Path(path)
        self.exp = exp
        self.recording_id = str(uuid.uuid4())
        self.rows: dict[str, list[tuple[int, float]]] = {k: [] for k in CURVES}
        self._last_write = time.monotonic()
        self.write()  # an unwritable --rrd is a one-line error now, not after the first generation

    def __call__(self, record: GenerationRecord) -> None:
        """As an observer of the generation loop (``evolve(..., observers=[log])``)."""
        self.log(progress_of(record, self.exp))

    def log(self, p: Progress) -> None:
        values = {
            "fitness/best": _value(p, "best_fitness"),
            "fitness/mean": _value(p, "mean_fitness"),
            "fitness/worst": _value(p, "worst_fitness"),
            "successes/best": _value(p, "best_successes"),
            "validation/champion_success_rate": _value(p, "champion_success_rate"),
            "validation/best_success_rate": _value(p, "validation_success_rate"),
        }
        for entity, v in values.items():
            if v is not None:
                self.rows[entity].append((p.generation, v))
        if time.monotonic() - self._last_write >= WRITE_EVERY_S:
            self.write()

    def recording_bytes(self) -> bytes:
        """The recording of every row so far, as .rrd bytes."""
        exp = self.exp
        rec = rr.RecordingStream("mav_evolve", recording_id=self.recording_id)
        mem = rec.memory_recording()
        rec.send_recording_name(f"{exp.scenario.describe()}, {exp.architecture.describe()}, seed {exp.seed}")
        rec.send_property("run", rr.AnyValues(
            scenario=exp.scenario.kind, architecture=exp.architecture.describe(),
            architecture_number=exp.architecture.number or 0, seed=exp.seed,
            generations=exp.generations, config=exp.model_dump_json()))
        for entity, (name, color) in CURVES.items():
            rec.log(entity, rr.SeriesLines(names=[name], colors=[color]), static=True)
            rows = self.rows[entity]
            if rows:
                gens, vals = zip(*rows, strict=True)
                rec.send_columns(entity, indexes=[rr.TimeColumn("generation", sequence=np.array(gens))],
                                 columns=rr.Scalars.columns(scalars=np.array(vals, dtype=np.float64)))
        rec.flush()
        data = mem.drain_as_bytes()
        rec.disconnect()
        return data

    def write(self) -> None:
        """Rewrite the file with every row so far (atomically; a failure is one MavError line)."""
        atomic_write_bytes(self.path, self.recording_bytes())
        self._last_write = time.monotonic()

    def close(self) -> None:
        self.write()
