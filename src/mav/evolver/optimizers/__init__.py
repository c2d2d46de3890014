"""Optimisers behind one protocol: init / ask / tell / state_dict / load_state (docs/model.md §7.1).

The evolution loop knows only :class:`Optimizer`. Each optimiser is a small object holding its
hyperparameters (a frozen pydantic model, so it is a field of the experiment and of every
champion file) and a separate *state* (what evolves). ``ask`` reads the state, ``tell`` is handed
back the genomes ``ask`` gave with their fitness. ``state_dict`` turns the state into plain JSON
values and ``load_state`` back, bit for bit: a checkpoint stores
``{"optimizer": name, "state": state_dict}`` and nothing is pickled.

One algorithm a file, as evosax does; their names and settings are the registry
``mav.shared.config.OPTIMIZERS``:

- ``ga``: the paper's simple genetic algorithm (:mod:`.ga`).
- ``cma-es``: the reference CMA-ES, pycma's ``CMAEvolutionStrategy`` through ask/tell (:mod:`.cma_es`).
- ``openai-es``: OpenAI-ES (Salimans et al. 2017) as evorobotpy2 runs it (:mod:`.openai_es`).

Fitness is maximised; NaN fitness counts as the worst. Every draw is a pure function of (seed,
purpose, generation), so results do not depend on threads, interruptions or resumes.
"""

from __future__ import annotations

from mav.evolver.optimizers.base import Optimizer, OptimizerBase
from mav.evolver.optimizers.cma_es import CMAESOptimizer
from mav.evolver.optimizers.ga import GAOptimizer
from mav.evolver.optimizers.openai_es import OpenAIESOptimizer
from mav.shared.config import CMAES, GA, OPTIMIZERS, OpenAIES

REGISTRY: dict[str, type[OptimizerBase]] = {impl.name: impl for impl in (GAOptimizer, CMAESOptimizer, OpenAIESOptimizer)}
"""Optimiser name -> its implementation, built from the settings of that name (mav.shared.config.OPTIMIZERS)."""

if set(REGISTRY) != set(OPTIMIZERS):  # pragma: no cover - a new optimiser needs both halves
    raise ImportError(f"optimisers with settings but no implementation, or the reverse: "
                      f"{sorted(set(REGISTRY) ^ set(OPTIMIZERS))}")


def make_optimizer(config: GA | CMAES | OpenAIES) -> Optimizer:
    """The optimiser an experiment's ``optimizer`` field describes."""
    return REGISTRY[config.name](config)


__all__ = ["REGISTRY", "CMAESOptimizer", "GAOptimizer", "OpenAIESOptimizer", "Optimizer", "OptimizerBase",
           "make_optimizer"]
