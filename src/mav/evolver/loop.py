"""The generation loop (docs/model.md §7-§8).

Per generation, in the order of the model: the stage's epochs for the generation are drawn once
(common random numbers); one kernel call tests the whole population; on a validation generation
(``stages.is_validation_generation``) the generation-best is measured on the validation set and may
become the champion (``better_champion``); the optimiser makes the next population; the stage may
move on; ``should_stop`` is asked. The loop keeps these decisions and writes nothing: it hands a
``GenerationRecord`` to its observers (``mav.evolver.observers``), which only write what it says.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from mav.evolver.optimizers import Optimizer
from mav.evolver.stages import (
    StageState,
    StageTask,
    StageTasks,
    is_validation_generation,
    next_stage,
)
from mav.shared.config import Experiment
from mav.shared.evaluate import summarise
from mav.shared.individual import Individual, make_individual
from mav.shared.simulate import BatchResult
from mav.shared.simulate import simulate as kernel_simulate
from mav.shared.waits import long_wait


@dataclass(frozen=True)
class GenerationRecord:
    """What one generation flew and decided: all that the observers write."""

    generation: int
    flown: StageState
    """The stage this generation flew."""
    stage: StageState
    """The stage of the next generation (``flown`` unless it moved on)."""
    task: StageTask
    result: BatchResult
    """The population's batch: fitness (P,), successes (P,), endings (P, E, M), ..."""
    mean_fitness: float
    worst_fitness: float
    validated: Individual | None
    """The generation-best with its validation (None: not a validation generation)."""
    champion: Individual | None
    new_champion: bool
    """Whether ``validated`` became the champion this generation."""
    champion_success_rate: float | None
    """The champion's validation success rate, if it is of the stage this generation flew."""
    agent_steps: int
    """This generation's agent steps, its validation included."""
    kernel_s: float
    """This generation's seconds in the kernel, its validation included."""
    generation_s: float
    wall_s: float
    """The run's seconds so far (resumed time included)."""
    total_kernel_s: float
    total_agent_steps: int
    optimizer: str
    state: Any
    """The optimiser's state after this generation (of generation ``generation + 1``)."""
    stopping: bool

    @property
    def validation_success_rate(self) -> float | None:
        return None if self.validated is None else self.validated.validation.success_rate


@dataclass(frozen=True)
class LoopStart:
    """Where the loop begins: a fresh run, or a checkpoint."""

    state: Any
    champion: Individual | None = None
    stage: StageState = StageState()
    wall_s: float = 0.0
    kernel_s: float = 0.0
    agent_steps: int = 0


@dataclass(frozen=True)
class LoopEnd:
    status: str  # "finished" or "interrupted"
    state: Any
    champion: Individual | None
    wall_s: float
    kernel_s: float
    agent_steps: int


Observer = Callable[[GenerationRecord], None]


def better_champion(champion: Individual | None, candidate: Individual, stage: StageState) -> bool:
    """Whether the validated ``candidate`` replaces ``champion`` in ``stage`` (docs/model.md §8): a
    new stage starts a new champion; otherwise the higher validation success rate, ties: the higher
    validation fitness."""
    if champion is None or champion.generation < stage.start:
        return True
    va, vb = candidate.validation, champion.validation
    return (va.success_rate, va.fitness) > (vb.success_rate, vb.fitness)


def run_generations(exp: Experiment, opt: Optimizer, tasks: StageTasks, start: LoopStart,
                    observers: Sequence[Observer], *, should_stop: Callable[[], bool] | None = None,
                    simulate: Callable = kernel_simulate) -> LoopEnd:
    """Evolve from ``start`` to ``exp.generations`` or a stop; every generation goes to ``observers``
    in order. ``simulate`` is the batch kernel call (``mav.shared.simulate.simulate``)."""
    state, champion, stage = start.state, start.champion, start.stage
    kernel_s, agent_steps = start.kernel_s, start.agent_steps
    t_start = time.perf_counter()
    status = "finished"
    while state.generation < exp.generations:
        g = state.generation
        t_gen = time.perf_counter()
        task = tasks.get(stage.index)  # the stage's experiment, epochs and validation set
        starts = task.epochs_of.get(g)
        t_k = time.perf_counter()
        pop = opt.ask(state)
        result, _ = simulate(pop, task.exp.scenario, task.exp.architecture, starts)
        k_s = time.perf_counter() - t_k
        fit, best, steps = result.fitness, result.best, result.agent_steps
        validated = None
        if is_validation_generation(exp, stage, g):
            t_k = time.perf_counter()
            with long_wait(f"validating generation {g}'s best on {task.val_starts.n_epochs:,} epochs"):
                vres, _ = simulate(pop[best], task.exp.scenario, task.exp.architecture, task.val_starts)
            k_s += time.perf_counter() - t_k
            steps += vres.agent_steps
            validated = make_individual(task.exp, pop[best], generation=g, fitness=float(fit[best]),
                                        successes=int(result.successes[best]),
                                        validation=summarise(vres, task.exp).measurement())
        new_champion = validated is not None and better_champion(champion, validated, stage)
        if new_champion:
            champion = validated
        kernel_s += k_s
        agent_steps += steps
        wall = start.wall_s + time.perf_counter() - t_start
        mean_fit, worst_fit = fit.mean(), fit.min()
        if not np.isfinite(mean_fit):  # only NaN-safe reductions when needed (they cost 10x)
            mean_fit, worst_fit = np.nanmean(fit), np.nanmin(fit)
        in_stage = champion is not None and champion.generation >= stage.start
        val_rate = None if validated is None else validated.validation.success_rate
        state = opt.tell(state, pop, fit)  # what ask gave: asking again would redo its work
        flown, stage = stage, next_stage(exp, stage, g, val_rate)
        stop = should_stop() if should_stop else False
        record = GenerationRecord(
            g, flown, stage, task, result, float(mean_fit), float(worst_fit), validated, champion, new_champion,
            champion.validation.success_rate if in_stage else None, int(steps), k_s,
            time.perf_counter() - t_gen, wall, kernel_s, agent_steps, opt.name, state, stop)
        for observe in observers:
            observe(record)
        if stop and state.generation < exp.generations:
            status = "interrupted"
            break
    wall = start.wall_s + time.perf_counter() - t_start
    return LoopEnd(status, state, champion, wall, kernel_s, agent_steps)
