"""Measuring an individual on a set of epochs (docs/model.md §8), with the same kernel evolution uses.

Epoch sets are pure functions of seeds: ``GenerationStarts`` (the epochs of each generation of a
run), ``validation_starts`` (the run's fixed validation set) and ``evaluation_starts`` (a fresh set
for ``mav evaluate --seed S``).

``fitness`` of a measurement is the expected equation-1/2 fitness at the run's ``epochs`` per
generation: mean <alpha> + 100 * epochs * success rate (+ 50 * epochs * half-success rate), so it is
on the same scale as the fitness column of the history, whatever the number of epochs measured.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mav.shared import kernel as K
from mav.shared import seeding
from mav.shared.config import Experiment, check_memory, check_work
from mav.shared.errors import MavError
from mav.shared.individual import Individual, Measurement
from mav.shared.simulate import BatchResult, Starts, alpha, sample_starts, simulate
from mav.shared.stats import wilson_interval
from mav.shared.waits import long_wait


class GenerationStarts:
    """The epochs of each generation of a run, drawn a block of generations at a time.

    The epochs of generation g are a pure function of (seed, g): the block g // B is drawn from its
    own stream (B = ``seeding.block_size``), and g takes its slice of it.
    """

    def __init__(self, exp: Experiment) -> None:
        self.exp = exp
        self.block = seeding.block_size(exp.epochs * exp.scenario.team_size, budget=4096)
        self._index = -1
        self._starts: Starts | None = None

    def get(self, generation: int) -> Starts:
        """The epochs every individual of ``generation`` is tested on (common random numbers, docs/model.md §5)."""
        b, k = divmod(generation, self.block)
        if b != self._index:
            exp = self.exp
            rng = seeding.stream(exp.seed, seeding.EPOCHS, b)
            self._starts = sample_starts(exp.scenario, exp.architecture, exp.epochs * self.block, rng)
            self._index = b
        E = self.exp.epochs
        return self._starts.subset(slice(k * E, (k + 1) * E))


def validation_starts(exp: Experiment) -> Starts:
    """The run's validation set: separate from evolution's streams, the same for all (docs/model.md §8)."""
    rng = seeding.stream(exp.seed, seeding.VALIDATION)
    return sample_starts(exp.scenario, exp.architecture, exp.validation_epochs, rng)


def evaluation_starts(exp: Experiment, *, epochs: int, seed: int) -> Starts:
    """A fresh set of ``epochs`` epochs from ``seed``, independent of any run's streams."""
    rng = seeding.stream(seed, seeding.EVALUATION)
    return sample_starts(exp.scenario, exp.architecture, epochs, rng)


@dataclass(frozen=True)
class Evaluation:
    """One individual on E epochs: rates with Wilson intervals, fitness, how epochs ended."""

    scenario: str
    epochs: int
    successes: int
    half_successes: int
    mean_fitness: float
    endings: dict[str, int]
    agent_steps: int
    seed: int | None = None
    per_epoch_outcome: list[int] = field(default_factory=list, repr=False)

    @property
    def success_rate(self) -> float:
        return self.successes / self.epochs

    @property
    def ci95(self) -> tuple[float, float]:
        return wilson_interval(self.successes, self.epochs)

    @property
    def half_success_rate(self) -> float:
        return self.half_successes / self.epochs

    @property
    def failures(self) -> int:
        return self.epochs - self.successes - self.half_successes

    def to_dict(self) -> dict:
        """A JSON-ready summary (``mav evaluate --json``)."""
        d = {
            "scenario": self.scenario,
            "epochs": self.epochs,
            "seed": self.seed,
            "successes": self.successes,
            "success_rate": self.success_rate,
            "ci95": list(self.ci95),
            "mean_fitness": self.mean_fitness,
            "endings": self.endings,
            "agent_steps": self.agent_steps,
        }
        if self.scenario == "team":
            d["half_successes"] = self.half_successes
            d["half_success_rate"] = self.half_success_rate
            d["half_ci95"] = list(wilson_interval(self.half_successes, self.epochs))
            d["failure_rate"] = self.failures / self.epochs
            d["failure_ci95"] = list(wilson_interval(self.failures, self.epochs))
        return d

    def measurement(self) -> Measurement:
        """The figures to store in an individual file."""
        return Measurement(epochs=self.epochs, seed=self.seed, successes=self.successes,
                           half_successes=self.half_successes, success_rate=self.success_rate,
                           ci95=self.ci95, fitness=self.mean_fitness)


def ending_counts(ending: np.ndarray, scenario) -> dict[str, int]:
    """How many MAV epochs ended each way (kernel.ENDING_NAMES), from ending codes of any shape;
    ``still_flying`` for teams only, ``crashed`` in a city only (docs/model.md §11)."""
    counts = np.bincount(np.ravel(ending), minlength=len(K.ENDING_NAMES))
    endings = {name: int(c) for name, c in zip(K.ENDING_NAMES, counts, strict=True)}
    if scenario.kind != "team":
        endings.pop("still_flying")
    if scenario.world.city is None:
        endings.pop("crashed")
    return endings


def summarise(result: BatchResult, exp: Experiment, row: int = 0, seed: int | None = None) -> Evaluation:
    """The Evaluation of individual ``row`` of a kernel result."""
    outcome = result.outcome[row]
    E = outcome.size
    succ = int((outcome == K.SUCCESS).sum())
    half = int((outcome == K.HALF_SUCCESS).sum())
    sc = exp.scenario
    fit = float(alpha(result)[row].mean()) + exp.epochs * (sc.success_bonus * succ + sc.half_success_bonus * half) / E
    endings = ending_counts(result.ending[row], sc)
    return Evaluation(scenario=sc.kind, epochs=E, successes=succ, half_successes=half, mean_fitness=fit,
                      endings=endings, agent_steps=int(result.steps[row].sum()), seed=seed,
                      per_epoch_outcome=[int(v) for v in outcome])


def evaluate(genome: np.ndarray, exp: Experiment, starts: Starts, seed: int | None = None) -> Evaluation:
    """Measure one genome (G,) of ``exp`` on ``starts``."""
    result, _ = simulate(genome, exp.scenario, exp.architecture, starts)
    return summarise(result, exp, 0, seed)


def evaluate_individual(ind: Individual, *, epochs: int | None = None, seed: int | None = None) -> Evaluation:
    """Measure a saved individual: on its run's validation set when ``epochs`` and ``seed`` are
    None, else on ``epochs`` fresh epochs from ``seed`` (default 0)."""
    exp = ind.experiment
    if epochs is None and seed is None:
        with long_wait(f"evaluating on the run's validation set ({exp.validation_epochs:,} epochs)"):
            return evaluate(ind.genome_array, exp, validation_starts(exp))
    n = epochs if epochs is not None else exp.validation_epochs
    s = seed if seed is not None else 0
    with long_wait(f"evaluating on {n:,} fresh epochs (seed {s})"):
        return evaluate(ind.genome_array, exp, evaluation_starts(exp, epochs=n, seed=s), seed=s)


def load_measured(file, epochs: int | None):
    """(path, individual) of ``file``, an individual file or a run directory's champion, for a
    command that measures it on its validation set or on ``epochs`` fresh epochs (``mav
    evaluate``, ``mav transfer``): ``epochs`` checked against the work and memory bounds; one-line
    MavErrors."""
    from mav.shared.individual import load_individual
    from mav.shared.rundir import CHAMPION

    path = file / CHAMPION if file.is_dir() else file
    if file.is_dir() and not path.is_file():
        raise MavError(f"{file}: neither an individual file nor a run directory (no {CHAMPION} in it)")
    ind = load_individual(path)
    if epochs is not None:
        try:
            check_work(ind.experiment.scenario, epochs, "--epochs")
        except ValueError as e:
            raise MavError(str(e)) from None
        check_memory(ind.experiment, evaluation_epochs=epochs)
    return path, ind
