"""Incremental evolution: the stages of a run (docs/model.md §8).

``experiment.stages``: stage i < len(stages) flies the experiment with stage i's scenario override
(``Experiment.stage_experiment(i)``), the last stage the experiment's own scenario. A generation's
epochs are drawn from the same streams as without stages (keyed by seed and generation) but for the
stage's scenario, and its validations use the stage's validation set. A stage moves on after
``generations`` generations of it, or after the validation that makes ``held`` validations in a row
of the stage reach ``success_rate``, whichever comes first; the last stage lasts to
``experiment.generations`` (a run that reaches them earlier ends in its stage). The optimiser's
state carries over unchanged: only the task changes.

Besides every ``validate_every``-th generation and the last, a stage's first generation is
validated, and the last generation of a stage that ends by its count. The champion is the best
validated individual of the current stage; a new stage starts a new champion at its first
generation. ``history.csv`` says the stage index of every generation; the checkpoint stores the
stage (``StageState``), and one is also written at every switch.
"""

from __future__ import annotations

from dataclasses import dataclass

from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import GenerationStarts, validation_starts
from mav.shared.rundir.checkpoint import StageState
from mav.shared.simulate import Starts

__all__ = ["StageState", "StageTask", "StageTasks", "is_validation_generation", "next_stage", "stage_label"]


@dataclass
class StageTask:
    """One stage's experiment, its generation epochs and its validation set."""

    exp: Experiment
    epochs_of: GenerationStarts
    val_starts: Starts


class StageTasks:
    """Each stage's experiment, generation epochs (kept across generations) and validation set."""

    def __init__(self, exp: Experiment) -> None:
        self.exp = exp
        self._tasks: dict[int, StageTask] = {}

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

    def get(self, index: int) -> StageTask:
        if index not in self._tasks:
            e = self.exp.stage_experiment(index)
            self._tasks = {index: StageTask(e, GenerationStarts(e), validation_starts(e))}  # one at a time
        return self._tasks[index]


def stage_label(exp: Experiment, index: int) -> str:
    """A stage's name for humans: its ``label``, else "stage N"; "" for an experiment without stages."""
    if not exp.stages:
        return ""
    if index < len(exp.stages) and exp.stages[index].label:
        return exp.stages[index].label
    return f"stage {index}" + (" (final)" if index == len(exp.stages) else "")


def is_validation_generation(exp: Experiment, stage: StageState, g: int) -> bool:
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


def next_stage(exp: Experiment, stage: StageState, g: int, val_rate: float | None) -> StageState:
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
