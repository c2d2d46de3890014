"""A mav champion as an env policy: its network (docs/model.md §4) run by the kernel's own network code.

``ChampionPolicy(individual)(obs)`` maps observations (B, n_in) to actions (B, n_rot + 1): tanh of
the rotation units and the end unit's activation clipped to [-1, 1], through
``mav.shared.kernel.stepper.run_networks`` (``step.network``, the code the drivers inline). Call
``reset()`` (or ``reset(rows)``) when episodes start: the network's memory starts at 0 (docs/model.md §4.3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mav.envs.core import check_batch
from mav.shared.individual import Individual, load_individual
from mav.shared.kernel import kernel_params
from mav.shared.kernel.step import scratch_width
from mav.shared.kernel.stepper import run_networks


class ChampionPolicy:
    """The network of a saved individual, for B MAVs at a time (B episodes, or the agents of a team)."""

    def __init__(self, individual: Individual | str | Path, batch: int = 1) -> None:
        check_batch(batch, "batch")
        ind = individual if isinstance(individual, Individual) else load_individual(individual)
        self.individual = ind
        exp = ind.experiment
        self.params = kernel_params(exp.scenario, exp.architecture)
        self.genome = np.ascontiguousarray(ind.genome_array, dtype=np.float64)
        self.batch = int(batch)
        self._w = np.zeros((batch, scratch_width(self.params)))
        self._out = np.zeros((batch, self.params.n_rot + 1))

    def reset(self, rows: np.ndarray | slice | None = None) -> None:
        """Zero the memory of ``rows`` (all when None): those MAVs start an episode."""
        self._w[slice(None) if rows is None else rows] = 0.0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions for obs (B, n_in), or (n_in,) when B = 1."""
        x = np.ascontiguousarray(obs, dtype=np.float64)
        single = x.ndim == 1
        x = x.reshape(1, -1) if single else x
        if x.shape != (self.batch, self.params.n_in):
            raise ValueError(f"observations of shape {x.shape}, the policy takes ({self.batch}, {self.params.n_in})")
        run_networks(self.genome, self.params, x, self._w, self._out)
        return self._out[0].copy() if single else self._out.copy()
