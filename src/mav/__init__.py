"""mav: evolutionary robotics for fixed-wing micro aerial vehicles.

The public API::

    from mav import Experiment, Scenario, Architecture, GA, evolve, load_individual, evaluate

    exp = Experiment(architecture=Architecture.from_number(1), generations=100)
    run = evolve(exp, "runs/demo", resume=True)  # safe to re-run: continues or returns the finished run
    champion = load_individual(run.champion_path)
    print(evaluate(champion, epochs=1000, seed=1).success_rate)

``Task(exp)`` scores a (P, G) batch of genomes on a generation's epochs, for an optimiser of your own.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TYPE_CHECKING

from mav.shared.config import CMAES, GA, Architecture, Experiment, OpenAIES, Scenario, World
from mav.shared.errors import MavError
from mav.shared.evaluate import Evaluation
from mav.shared.evaluate import evaluate_individual as evaluate
from mav.shared.individual import Individual, load_individual, save_individual
from mav.shared.scenarios import SCENARIOS, EvasiveScenario, StaticScenario, TeamScenario
from mav.shared.version import __version__

if TYPE_CHECKING:
    from mav.evolver.run import Progress, RunResult
    from mav.evolver.task import Task


def __getattr__(name: str):
    if name == "Task":  # imported when first used (it imports the evolver)
        from mav.evolver.task import Task

        return Task
    raise AttributeError(f"module 'mav' has no attribute {name!r}")


def evolve(experiment: Experiment, out: str | os.PathLike[str] | None = None, *, resume: bool = False,
           overwrite: bool = False, on_progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> RunResult:
    """Run an evolution in the run directory ``out``; returns a RunResult (see ``mav.evolver.run.evolve``).

    ``resume=True`` continues (or starts, or returns at once if finished) the run in ``out``;
    ``overwrite=True`` starts it again; otherwise ``out`` must not hold a run yet. The memory the
    run needs is checked first (a one-line MavError when the machine does not have it).
    """
    from mav.evolver.run import evolve as _evolve
    from mav.shared.config import check_memory

    check_memory(experiment)
    return _evolve(experiment, out, resume=resume, overwrite=overwrite, on_progress=on_progress,
                   should_stop=should_stop)


__all__ = [
    "CMAES", "GA", "SCENARIOS", "Architecture", "Evaluation", "EvasiveScenario", "Experiment", "Individual", "MavError",
    "OpenAIES", "Scenario", "StaticScenario", "Task", "TeamScenario", "World",
    "__version__", "evaluate", "evolve", "load_individual", "save_individual",
]
