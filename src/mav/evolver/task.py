"""mav as a benchmark task for any optimiser: score a batch of genomes as the evolution loop does.

``Task(experiment)`` is what ``mav evolve`` measures, without the loop: ``evaluate(genomes (P, G),
generation=g)`` tests every genome on generation g's epochs (the same common random numbers, the
same kernel, the same fitness, equations 1 and 2 of docs/model.md §6), and ``validate(genome)``
measures one genome on the run's validation set (§8). An outside optimiser (pycma, evosax,
nevergrad) asks, calls ``evaluate`` and tells; fitness is maximised.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mav.shared import kernel as K
from mav.shared.config import Experiment
from mav.shared.errors import MavError, real_array
from mav.shared.evaluate import Evaluation, GenerationStarts, summarise, validation_starts
from mav.shared.simulate import check_batch_memory, simulate


@dataclass(frozen=True)
class TaskResult:
    """The scores of P genomes on one generation's E epochs.

    fitness (P,) as the evolution loop's history reports it (maximised); successes (P,) and
    half_successes (P,) epochs; endings maps how an episode ended to its count per genome (P,),
    over E epochs x M MAVs; agent_steps is the steps flown by all of them.
    """

    fitness: np.ndarray
    successes: np.ndarray
    half_successes: np.ndarray
    endings: dict[str, np.ndarray]
    agent_steps: int


class Task:
    """One experiment's task (one of its stages, default: its own scenario) as a batch function.

    >>> task = Task(Experiment(generations=10))
    >>> task.evaluate(np.zeros((3, task.n_genes)), generation=0).fitness.shape
    (3,)
    """

    def __init__(self, experiment: Experiment, *, stage: int | None = None) -> None:
        if not isinstance(experiment, Experiment):
            raise MavError(f"Task needs an Experiment, not {type(experiment).__name__}")
        n = len(experiment.stages)
        if stage is not None and (not isinstance(stage, int) or isinstance(stage, bool) or not 0 <= stage <= n):
            raise MavError(f"stage {stage!r}: this experiment has stages 0-{n}")
        self.stage = n if stage is None else stage
        self.experiment = experiment.stage_experiment(self.stage)
        """The experiment of the stage measured (its scenario, no stages of its own)."""
        self._epochs = GenerationStarts(self.experiment)
        self._validation = None

    @property
    def n_genes(self) -> int:
        """G, the genes of one genome."""
        return self.experiment.genome_length

    @property
    def generations(self) -> int:
        """The experiment's generations (the budget ``mav evolve`` would spend)."""
        return self.experiment.generations

    @property
    def population(self) -> int:
        """The population of the experiment's own optimiser (any P may be evaluated)."""
        return self.experiment.population

    def _genomes(self, genomes, *, one: bool = False) -> np.ndarray:
        shape = np.shape(genomes)
        if len(shape) == 2:  # before the copy: a broadcast view of 10**8 rows holds no memory of its own
            exp = self.experiment
            check_batch_memory(shape[0], shape[1], exp.epochs, exp.scenario.team_size)
        x = real_array(genomes, "genomes")  # a string, a boolean or a complex gene is an error
        G = self.n_genes
        if one:
            if x.shape != (G,):
                raise MavError(f"a genome must have shape ({G},), not {x.shape}")
        elif x.ndim != 2 or x.shape[1] != G or x.shape[0] < 1:
            raise MavError(f"genomes must have shape (P, {G}) with P >= 1, not {x.shape}")
        if not np.isfinite(x).all():
            raise MavError("genomes hold NaN or infinite genes")
        return x

    def evaluate(self, genomes, *, generation: int = 0) -> TaskResult:
        """Score genomes (P, G) on the epochs of ``generation`` (exactly what evolution measures)."""
        if not isinstance(generation, (int, np.integer)) or isinstance(generation, bool) or generation < 0:
            raise MavError(f"generation must be a non-negative integer, not {generation!r}")
        x = self._genomes(genomes)
        exp = self.experiment
        result, _ = simulate(x, exp.scenario, exp.architecture, self._epochs.get(int(generation)))
        P = x.shape[0]
        ending = result.ending.reshape(P, -1)
        endings = {name: (ending == code).sum(axis=1) for code, name in enumerate(K.ENDING_NAMES)}
        if exp.scenario.kind != "team":
            endings.pop("still_flying", None)
        if exp.scenario.world.city is None:
            endings.pop("crashed", None)
        return TaskResult(np.array(result.fitness, dtype=np.float64), np.array(result.successes),
                          np.array(result.half_successes), endings, int(result.agent_steps))

    def validate(self, genome) -> Evaluation:
        """Measure one genome (G,) on the run's validation set (as a run validates its bests)."""
        x = self._genomes(genome, one=True)
        if self._validation is None:
            self._validation = validation_starts(self.experiment)
        exp = self.experiment
        result, _ = simulate(x, exp.scenario, exp.architecture, self._validation)
        return summarise(result, exp)
