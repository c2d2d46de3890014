"""`mav evolve --rrd FILE`: the fitness curves of a run as a Rerun recording, as it evolves."""

from __future__ import annotations

from pathlib import Path

import rerun as rr

from mav.evolver.run import Progress
from mav.shared.config import Experiment


class FitnessLog:
    """Logs best fitness, best successes and the champion's validation rate per generation."""

    def __init__(self, path: Path, exp: Experiment) -> None:
        self.rec = rr.RecordingStream("mav_evolve", recording_id=f"evolve-seed{exp.seed}")
        self.rec.save(str(path))
        self.rec.log("fitness/best", rr.SeriesLines(names="best fitness"), static=True)

    def log(self, p: Progress) -> None:
        self.rec.set_time("generation", sequence=p.generation)
        self.rec.log("fitness/best", rr.Scalars(p.best_fitness))
        self.rec.log("successes/best", rr.Scalars(float(p.best_successes)))
        if p.champion_success_rate is not None:
            self.rec.log("validation/champion_success_rate", rr.Scalars(p.champion_success_rate))

    def close(self) -> None:
        self.rec.flush()
