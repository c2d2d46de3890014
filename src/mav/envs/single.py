"""``mav/Static-v0`` and ``mav/Evasive-v0``: one MAV against a static or an evasive target (docs/model.md §2-§6).

## Description
A fixed-wing MAV flies at constant speed in a box and must fire its end unit within the target's
radius (docs/model.md). The env is stepped by the batch kernel's own step code
(``mav.shared.kernel.stepper``), so a policy is measured on exactly the task evolution measures.

## Observation space
``Box(n_in,)`` float64, the scenario's sensor inputs (docs/model.md §3), named in ``env.observation_names``:
discrete architectures see ``psi_sign, theta_sign, phi_sign`` in {-1, 0, 1} and
``target_in_radius`` in {0, 1}; continuous ones ``psi_over_pi, theta_over_pi, phi_over_pi`` in
[-1, 1] and ``distance_over_diagonal`` in [0, 1]. Other readings of the scenario (docs/model.md
§10.8) rename and rescale them: ``phi_level`` in {-1, -0.5, 0, 0.5, 1}, angles ``*_rad`` or ``*_deg``,
``distance_gu`` or ``distance_over_radius``, each bounded by the box diagonal on its scale.

## Action space
``Box([-1, 1]^(n_rot + 1))`` float64, named in ``env.action_names``: the rotation outputs
(yaw, then pitch and roll if the architecture has them), times ``max_rotation_deg`` as a network's
tanh outputs are (values beyond [-1, 1] are clipped), then the end unit, which fires when > 0.

## Starting state
``simulate.sample_starts`` from the env's ``np_random`` (``reset(seed=...)``), or a given start:
``reset(options={"starts": starts, "epoch": e})`` or the arrays ``mav_pos``, ``mav_azimuth_rad``,
``target_pos`` (and ``target_seed`` of the evasive target's stream).

## Episode end
``terminated`` on the paper's endings (docs/model.md §5): the end unit fired (``success`` within the
radius, else ``fired_away``), ``left_box`` or ``out_of_energy``; ``truncated`` is never set.
``info``: ``ending``, ``distance`` (GU), ``steps``; at the end ``fitness``, ``outcome``,
``d_start``, ``d_end``.

## Rewards
0 on every step, and on the last the episode's fitness (equation 1 for one epoch: d_start - d_end,
or 0 after leaving the box or running out of energy, plus ``success_bonus`` for a hit): the return
is mav's fitness of that epoch. ``mav.envs.DistanceShaping`` adds a dense, potential-based term.

## Rendering
``render_mode="rerun"`` logs every episode to an in-memory Rerun recording (``mav.envs.render``);
``env.render()`` returns it as ``.rrd`` bytes.

## Arguments
``gymnasium.make("mav/Static-v0", arch=5, scenario=None, render_mode=None, **fields)``: ``arch`` a Table I number,
an ``Architecture`` or a dict; ``scenario`` a ``Scenario`` or a dict; ``fields`` any scenario field
(``target_radius_gu=20``, ``world={"size_x_gu": 800}``, ...). An unknown field is an error.

## Version history
- v0: the model of docs/model.md, mav 0.1.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from mav.envs.core import (
    EnvOptionError,
    MavEnvParts,
    check_actions,
    start_from_options,
)
from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.stepper import S_DONE


class MavEnv(MavEnvParts, gymnasium.Env):
    """One MAV of the static or evasive scenario as a Gymnasium env (see the module docstring)."""

    metadata = {"render_modes": ["rerun"], "render_fps": 30}
    render_modes = ("rerun",)
    kind = "static"

    def __init__(self, arch: int | Architecture | dict = 5, scenario: Scenario | dict | None = None, *,
                 render_mode: str | None = None, **fields: Any) -> None:
        self.observation_space, self.action_space = self._build(self.kind, arch, scenario, fields, 1,
                                                                render_mode=render_mode)
        if self.scenario.team_size != 1:
            raise EnvOptionError("a single-MAV env has team_size 1; use mav.envs.MavTeamEnv for teams")
        self._started = False
        self._rerun = None
        if render_mode == "rerun":
            from mav.envs.render import RerunLog

            self._rerun = RerunLog(self.scenario, f"mav/{self.kind.capitalize()}-v0, {self.arch.describe()}")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        b = self._batch
        start = start_from_options(options, self.scenario)
        if start is None:
            st = b.sample(self.np_random, 1)
            start = (st.mav_pos[0], st.mav_azimuth_rad[0], st.target_pos[0], st.target_seed[0])
        b.begin(0, *start)
        self._started = True
        if self._rerun is not None:
            self._rerun.begin()
            self._log()
        return b.obs[0, 0].copy(), b.info(0)

    def step(self, action):
        b = self._batch
        if not self._started or b.status[0, S_DONE]:
            raise EnvOptionError("step() before reset() or after the episode ended: call reset()")
        a = check_actions(action, (b.n_act,), f"mav/{self.kind.capitalize()}-v0")
        b.step(a.reshape(1, 1, -1))
        done = bool(b.done[0])
        if self._rerun is not None:
            self._log()
        return b.obs[0, 0].copy(), float(b.reward[0, 0]), done, False, b.info(0)

    def render(self) -> bytes | None:
        """With ``render_mode="rerun"``: the Rerun recording of the episodes so far, as .rrd bytes."""
        return None if self._rerun is None else self._rerun.rrd_bytes()

    def close(self) -> None:
        if self._rerun is not None:
            self._rerun.close()
            self._rerun = None
        super().close()

    def _log(self) -> None:
        b = self._batch
        self._rerun.log(int(b.status[0, 0]), b.state[0, :, :3], b.target[0], b.d_sensed[0])


class StaticEnv(MavEnv):
    """``mav/Static-v0``: a static target (docs/model.md §6.1)."""

    kind = "static"


class EvasiveEnv(MavEnv):
    """``mav/Evasive-v0``: a target that flees once it detects the MAV (docs/model.md §6.2)."""

    kind = "evasive"
