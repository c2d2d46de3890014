"""mav: evolutionary robotics for fixed-wing micro aerial vehicles.

The public API::

    from mav import Experiment, Scenario, Architecture, GA, evolve, load_individual, evaluate

    exp = Experiment(architecture=Architecture.from_number(1), generations=100)
    run = evolve(exp, "runs/demo")
    champion = load_individual(run.champion_path)
    print(evaluate(champion, epochs=1000, seed=1).success_rate)
"""

__version__ = "0.1.0"

from mav.shared.config import GA, Architecture, Experiment, Scenario, World  # noqa: E402
from mav.shared.errors import MavError  # noqa: E402
from mav.shared.evaluate import Evaluation  # noqa: E402
from mav.shared.evaluate import evaluate_individual as evaluate  # noqa: E402
from mav.shared.individual import Individual, load_individual, save_individual  # noqa: E402


def evolve(experiment: Experiment, out=None, **kwargs):
    """Run an evolution (see ``mav.evolver.run.evolve``); returns a RunResult."""
    from mav.evolver.run import evolve as _evolve

    return _evolve(experiment, out, **kwargs)


__all__ = [
    "GA", "Architecture", "Evaluation", "Experiment", "Individual", "MavError", "Scenario", "World",
    "__version__", "evaluate", "evolve", "load_individual", "save_individual",
]
