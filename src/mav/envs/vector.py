"""N single-MAV episodes stepped in one compiled call: a ``gymnasium.vector.VectorEnv``.

``gymnasium.make_vec("mav/Static-v0", num_envs=1024)`` (or ``MavVectorEnv("static", 1024)``)
advances all N episodes with one call of ``mav.shared.kernel.stepper.step_envs`` per step, on
one thread. Spaces, rewards and endings are those of ``MavEnv`` (``mav.envs.single``), batched.
Autoreset is Gymnasium's next-step mode: the step after an episode ended starts it again from a
fresh start (drawn from the env's ``np_random``), ignoring that env's action and paying 0.

``infos``: ``ending`` (N,) codes of ``mav.shared.kernel.ENDING_NAMES``, ``distance`` (N,) GU,
``steps`` (N,); ``fitness`` (N,) with its mask ``_fitness`` on the step an episode ended.
``reset(options={"starts": starts})``: the episodes of ``starts`` (E >= N epochs) in order, env n
the n-th; the autoresets then take the epochs after the N-th, then fresh ones. ``num_envs`` is at
most ``MAX_NUM_ENVS`` (1,000,000) and must fit in the machine's free memory.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mav.envs.core import (
    EnvOptionError,
    MavEnvParts,
    check_actions,
    check_batch,
)
from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.stepper import S_DONE
from mav.shared.simulate import Starts


class MavVectorEnv(MavEnvParts, VectorEnv):
    """``num_envs`` MAVs of the static or evasive scenario, one compiled call per step."""

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, kind: str = "static", num_envs: int = 1, arch: int | Architecture | dict = 5,
                 scenario: Scenario | dict | None = None, *, render_mode: str | None = None, **fields: Any) -> None:
        if kind not in ("static", "evasive"):
            raise EnvOptionError(f"the vector env runs the static or evasive scenario, not {kind!r}")
        self._check_render_mode(render_mode)  # before the batch is sized
        num_envs = check_batch(num_envs, "num_envs")
        self.kind = kind
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = self._build(kind, arch, scenario, fields,
                                                                              self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # VectorEnv's: seeds self.np_random
        b, N = self._batch, self.num_envs
        options = dict(options or {})
        given = options.pop("starts", None)
        if options:
            raise EnvOptionError(f"unknown reset option(s) {sorted(options)}; the vector env takes 'starts'")
        if given is None:
            st = b.sample(self.np_random, N)
        elif isinstance(given, Starts) and given.n_epochs >= N and given.mav_pos.shape[1] == 1:
            st = given
        else:
            raise EnvOptionError(f"reset option 'starts' must be a mav Starts of one MAV and at least {N} epochs")
        for n in range(N):
            b.begin(n, st.mav_pos[n], st.mav_azimuth_rad[n], st.target_pos[n], st.target_seed[n])
        rest = st.subset(slice(N, None))
        b.pool = Starts(*(np.ascontiguousarray(a) for a in (rest.mav_pos, rest.mav_azimuth_rad, rest.target_pos,
                                                             rest.target_seed)))
        b.pool_next[0] = 0
        self._started = True
        return b.obs[:, 0].copy(), self._infos(done=None)

    def step(self, actions):
        if not self._started:
            raise EnvOptionError("step() before reset(): call reset()")
        b, N = self._batch, self.num_envs
        a = check_actions(actions, (N, b.n_act), f"mav/{self.kind.capitalize()}-v0 vector env")
        b.refill(self.np_random, int(b.status[:, S_DONE].sum()))
        b.step(a.reshape(N, 1, b.n_act), autoreset=True)
        done = b.done.copy()
        return (b.obs[:, 0].copy(), b.reward[:, 0].copy(), done, np.zeros(N, dtype=np.bool_),
                self._infos(done=done))

    def _infos(self, *, done: np.ndarray | None) -> dict[str, np.ndarray]:
        b = self._batch
        infos = {"ending": b.ending[:, 0].astype(np.int8), "distance": b.d_sensed[:, 0].copy(),
                 "steps": b.steps[:, 0].astype(np.int32)}
        if done is not None and done.any():
            infos["fitness"] = np.where(done, b.fitness, 0.0)
            infos["_fitness"] = done
        return infos
