"""From a network's rotation outputs to the autopilot's command, once per controller tick
(docs/model.md §13.4).

L2 ``autopilot`` (the default): the outputs, as angles, rotate the aircraft's current frame with
mav's own rotation step (``mav.shared.kernel.step.rotate_scalar``: yaw about up, pitch about the
new right, roll about the new forward). The frame is the flight-path frame (forward along the
velocity, as the kinematic MAV's nose is its velocity) with the bank taken out (``frame="level"``,
the default: the coordinated-turn bank is how the autopilot flies a yaw, not a roll the network
asked for, and a yaw about a banked up vector also lowers the nose: 36 s of full yaw and no pitch
sank an architecture with pitch 34 m banked, 3.8 m level) or with the aircraft's bank
(``frame="banked"``). An architecture without pitch is commanded level flight (gamma* = 0), as
its kinematic twin flies. The intended next forward vector f' gives the desired heading psi* and
flight-path angle gamma*; the autopilot is handed the turn rate wrap(psi* - psi) / dt and gamma*.

L1 ``rates`` (a diagnostic): the angles over dt are body-rate commands (roll -> p, pitch -> q,
yaw -> r) for the autopilot's rate loops.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mav.transfer.autopilot import AutopilotCommand
from mav.transfer.fdm import cross


@dataclass(frozen=True)
class Rotations:
    """How a network's outputs become angles (docs/model.md §2): the scenario's and the
    architecture's fields."""

    max_rotation_deg: float = 1.0
    has_pitch: bool = True
    has_roll: bool = True
    yaw_roll_coupling: float = 1.0

    def angles_rad(self, yaw_out: float, pitch_out: float, roll_out: float) -> tuple[float, float, float]:
        """Yaw, pitch, roll in radians: each output times the limit, the roll plus the automatic roll
        of the yaw (docs/model.md §2); 0 for a rotation the architecture lacks."""
        lim = math.radians(self.max_rotation_deg)
        yaw = yaw_out * lim
        pitch = pitch_out * lim if self.has_pitch else 0.0
        roll = roll_out * lim + self.yaw_roll_coupling * yaw if self.has_roll else 0.0
        return yaw, pitch, roll


def _rotate(f, u, r, yaw: float, pitch: float, roll: float, rot: Rotations):
    """mav's rotation step on a frame (each (3,)), returns the new (f, u, r)."""
    from mav.shared.kernel.step import rotate_scalar  # compiled once, cached (NUMBA_CACHE_DIR)

    out = rotate_scalar(f[0], f[1], f[2], u[0], u[1], u[2], r[0], r[1], r[2], yaw, pitch, roll,
                        rot.has_pitch, rot.has_roll)
    return np.array(out[0:3]), np.array(out[3:6]), np.array(out[6:9])


def level_frame(fwd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame with forward ``fwd`` (3,) and no bank: right horizontal, up = right x forward."""
    right = np.array([-fwd[2], 0.0, fwd[0]])  # fwd x (0, 1, 0)
    n = math.hypot(fwd[0], fwd[2])
    right = np.array([0.0, 0.0, 1.0]) if n < 1e-9 else right / n
    return fwd, cross(right, fwd), right


def banked_frame(fwd: np.ndarray, bank_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame with forward ``fwd`` (3,) rolled by ``bank_rad`` (right wing down positive, mav's roll)."""
    f, u, r = level_frame(fwd)
    s, c = math.sin(bank_rad), math.cos(bank_rad)
    return f, c * u + s * r, c * r - s * u


def wrap_rad(a: float) -> float:
    """An angle in [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def command_from_outputs(flight, outputs, rot: Rotations, dt_s: float, *,
                         mapping: Literal["autopilot", "rates"] = "autopilot",
                         frame: Literal["banked", "level", "network"] = "level",
                         state: dict | None = None) -> AutopilotCommand:
    """The autopilot's command for one tick of ``dt_s`` seconds from the network's rotation
    outputs (yaw, pitch, roll; each in [-1, 1], missing ones 0). ``frame="network"`` rotates the
    path frame rolled by the bank the network's own rolls have built up (``state["bank_rad"]``,
    0 at the start, updated here): the kinematic frame's bank, kept across ticks."""
    yaw_out, pitch_out, roll_out = (list(outputs) + [0.0, 0.0, 0.0])[:3]
    yaw, pitch, roll = rot.angles_rad(yaw_out, pitch_out, roll_out)
    if mapping == "rates":
        return AutopilotCommand(rates_rad_s=(roll / dt_s, pitch / dt_s, yaw / dt_s))
    if frame == "banked":
        f, u, r = flight.path_frame
    elif frame == "network":
        f, u, r = banked_frame(flight.path_frame[0], state.get("bank_rad", 0.0))
    else:
        f, u, r = level_frame(flight.path_frame[0])
    f2, u2, r2 = _rotate(f, u, r, yaw, pitch, roll, rot)
    if frame == "network":
        state["bank_rad"] = math.atan2(-r2[1], u2[1])
    psi_star = math.atan2(f2[2], f2[0])
    gamma_star = math.asin(max(-1.0, min(1.0, f2[1])))
    if not rot.has_pitch:  # the kinematic MAV without pitch flies level all epoch (docs/model.md §2)
        gamma_star = 0.0
    psi = math.atan2(f[2], f[0])
    return AutopilotCommand(turn_rate_rad_s=wrap_rad(psi_star - psi) / dt_s, gamma_rad=gamma_star)


def fly_tick(flight, autopilot, cmd: AutopilotCommand, dt_s: float) -> None:
    """One controller tick: round(dt_s / fdm_dt_s) JSBSim steps, the autopilot at each."""
    dt = flight.config.fdm_dt_s
    for _ in range(max(1, round(dt_s / dt))):
        autopilot.step(flight, cmd, dt)
        flight.fdm.run()
