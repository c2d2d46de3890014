"""The team scenario as a PettingZoo ``ParallelEnv``: one agent per MAV (docs/model.md §6.3).

## Description
M MAVs (``team_size``, 4 by default) must hit a target twice, the second hit while it is still
damaged from the first. Stepped by the batch kernel's own step code
(``mav.shared.kernel.stepper``), all MAVs in one compiled call.

## Agents, observations, actions
Agents ``mav_0`` ... ``mav_{M-1}``. Each observes the six team sensor inputs (docs/model.md §3), a float64
``Box(6,)`` named in ``env.observation_names``: the four of ``MavEnv`` then ``damaged`` and
``teammate_near`` in {0, 1}; each acts as in ``MavEnv``: ``Box([-1, 1]^(n_rot + 1))``, rotation
outputs then the end unit (fires when > 0). A step needs an action for every agent in
``env.agents``; all sense the state at the start of the step, then act in agent order.

## Episode end
An agent is terminated when its MAV's part ends (docs/model.md §5: it fired, left the box or ran out of
energy) and leaves ``env.agents``; all are terminated when the episode ends (a success, or no MAV
flying). ``truncations`` are never set. ``infos[agent]``: ``ending``, ``distance`` (GU),
``steps``; when the episode ended, ``fitness`` (equation 2 of the epoch) and ``outcome``.

## Rewards
The team's fitness (equation 2 for one epoch), paid to the MAVs that earn it when their part
ends: alpha/M (d_start - d_end, 0 after leaving the box or energy) to each MAV, the half-success
bonus to the first hitter, the rest of the success bonus to the one that hits the damaged target
(a hit after the damage wore off pays nothing more). The agents' returns sum
to the epoch's fitness.

## Arguments
``MavTeamEnv(arch=1, scenario=None, **fields)``, as ``MavEnv``; ``reset(seed=..., options=...)``
as ``MavEnv.reset``, starts of M MAVs; an unknown reset option is a warning here, not an error
(PettingZoo's ``parallel_api_test`` resets with an arbitrary option).

## Version history
- v0: the model of docs/model.md, mav 0.1.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv

from mav.envs.core import (
    EnvOptionError,
    GymnasiumRNG,
    MavEnvParts,
    action_space,
    check_actions,
    observation_space,
    start_from_options,
)
from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.stepper import S_DONE


class MavTeamEnv(MavEnvParts, GymnasiumRNG, ParallelEnv):
    """The team scenario, one PettingZoo agent per MAV (see the module docstring)."""

    metadata = {"render_modes": [], "name": "mav_team_v0", "is_parallelizable": True}

    def __init__(self, arch: int | Architecture | dict = 1, scenario: Scenario | dict | None = None, *,
                 render_mode: str | None = None, **fields: Any) -> None:
        self._build("team", arch, scenario, fields, 1, render_mode=render_mode)
        M = self.scenario.team_size
        self.possible_agents = [f"mav_{m}" for m in range(M)]
        self.agents: list[str] = []
        self._index = {a: m for m, a in enumerate(self.possible_agents)}
        # a space of its own for each agent, as PettingZoo's envs have (each samples from its own RNG)
        self.observation_spaces = {a: observation_space(self.scenario, self.arch) for a in self.possible_agents}
        self.action_spaces = {a: action_space(self.arch) for a in self.possible_agents}
        self._actions = np.zeros((1, M, self._batch.n_act))

    def observation_space(self, agent):
        return self.observation_spaces[agent]

    def action_space(self, agent):
        return self.action_spaces[agent]

    def reset(self, seed: int | None = None, options: dict | None = None):
        self._seed(seed)  # Gymnasium's: a non-negative int, the same stream as a Gymnasium env's
        b = self._batch
        start = start_from_options(options, self.scenario, strict=False)
        if start is None:
            st = b.sample(self.np_random, 1)
            start = (st.mav_pos[0], st.mav_azimuth_rad[0], st.target_pos[0], st.target_seed[0])
        b.begin(0, *start)
        self.agents = list(self.possible_agents)
        obs = {a: b.obs[0, m].copy() for m, a in enumerate(self.agents)}
        return obs, {a: b.info(0, m) for m, a in enumerate(self.agents)}

    def step(self, actions: dict):
        b = self._batch
        if not self.agents or b.status[0, S_DONE]:
            raise EnvOptionError("step() before reset() or after the episode ended: call reset()")
        if not isinstance(actions, Mapping):
            raise EnvOptionError(f"actions must be a dict of agent -> action for the live agents {self.agents}, "
                                 f"not {type(actions).__name__}")
        missing = [a for a in self.agents if a not in actions]
        extra = [a for a in actions if a not in self._index or a not in self.agents]
        if missing or extra:
            raise EnvOptionError(f"actions needed for exactly the live agents {self.agents}: "
                                 f"missing {missing}, unexpected {extra}")
        acts = self._actions
        acts[:] = 0.0
        for a in self.agents:
            acts[0, self._index[a]] = check_actions(actions[a], (b.n_act,), f"mav team env, agent {a}")
        b.step(acts)
        live = self.agents
        obs = {a: b.obs[0, self._index[a]].copy() for a in live}
        rewards = {a: float(b.reward[0, self._index[a]]) for a in live}
        terminations = {a: bool(b.ended[0, self._index[a]]) for a in live}
        truncations = {a: False for a in live}
        infos = {a: b.info(0, self._index[a]) for a in live}
        self.agents = [a for a in live if not terminations[a]]
        return obs, rewards, terminations, truncations, infos

    def state(self) -> np.ndarray:
        """The global state: every MAV's position, forward, up, right (M * 12), then the target (3)."""
        b = self._batch
        return np.concatenate([b.state[0].ravel(), b.target[0]])

    def close(self) -> None:
        pass
