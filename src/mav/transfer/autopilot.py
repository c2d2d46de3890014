"""The autopilot of the 6-DoF flight model (docs/model.md §13.2): Python loops run at every JSBSim
step, between ``fdm.run()`` calls, so that they fly any JSBSim model through its standard control
properties (elevator, aileron, throttle) rather than only an airframe that carries them in its XML.

- Airspeed: throttle from a PI loop on airspeed, around the trim throttle.
- Turns: the coordinated-turn bank phi_c = atan(V psi_dot_c / g) plus a little turn-rate error,
  clipped to the bank limit and slewed at the roll-rate limit; the bank is held by the aileron
  (PD on bank and roll rate). No turn commanded means phi_c = 0: wings level.
- Climb: a commanded flight-path angle, clipped to its limit, gives a pitch-attitude command (trim
  pitch + gamma_c + PI on the flight-path-angle error + the extra angle of attack a bank needs),
  clipped to the pitch limit and held by the elevator (PD on pitch and pitch rate).
- L1 "rates" (a diagnostic): body-rate commands go straight to rate loops on aileron (p), elevator
  (q) and rudder (r); the airspeed loop stays on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mav.transfer.config import AutopilotConfig

G_MPS2 = 9.80665


@dataclass(frozen=True)
class AutopilotCommand:
    """What the autopilot is asked to fly until the next command."""

    turn_rate_rad_s: float = 0.0
    """Heading rate, positive turning right (clockwise seen from above)."""
    gamma_rad: float = 0.0
    """Flight-path angle, positive climbing."""
    airspeed_mps: float | None = None
    """Airspeed to hold; None: the trimmed cruise speed."""
    rates_rad_s: tuple[float, float, float] | None = None
    """L1 only: body rates (p, q, r) to track instead of turn and climb (right wing down, nose up,
    nose right positive)."""


def _clip(x: float, lim: float) -> float:
    return min(max(x, -lim), lim)


class Autopilot:
    """The loops' state (integrators, the slewed bank command) for one flight."""

    def __init__(self, config: AutopilotConfig, trim: dict, cruise_mps: float) -> None:
        self.config = config
        self.trim = trim
        self.cruise_mps = cruise_mps
        self.bank_cmd = 0.0
        self.i_gamma = 0.0
        self.i_speed = 0.0
        self.last = {}

    def climb_gamma(self, climb_mps: float, speed_mps: float) -> float:
        """The flight-path angle of a climb rate at a speed."""
        return math.asin(max(-1.0, min(1.0, climb_mps / speed_mps)))

    def step(self, flight, cmd: AutopilotCommand, dt: float) -> None:
        """Read the flight's state, set its controls for the next ``dt`` seconds."""
        s = flight.sample()
        throttle = self._throttle(s, cmd, dt)
        if cmd.rates_rad_s is not None:
            aileron, elevator, rudder = self._rates(s, cmd.rates_rad_s)
        else:
            rate = self.turn_rate(s)
            aileron = self._lateral(s, rate, cmd, dt)
            elevator = self._longitudinal(s, rate, cmd, dt)
            rudder = 0.0
        flight.set_controls(elevator=elevator, aileron=aileron, throttle=throttle, rudder=rudder)

    def _throttle(self, s, cmd: AutopilotCommand, dt: float) -> float:
        c = self.config
        target = self.cruise_mps if cmd.airspeed_mps is None else cmd.airspeed_mps
        err = target - s.speed
        if c.airspeed_ki > 0:
            self.i_speed = _clip(self.i_speed + err * dt, 1.0 / c.airspeed_ki)
        u = self.trim["throttle"] + c.airspeed_kp * err + c.airspeed_ki * self.i_speed
        return min(max(u, 0.0), 1.0)

    @staticmethod
    def turn_rate(s) -> float:
        """Heading rate from the body rates of a ``Flight.sample()`` (Euler kinematics)."""
        return (s.q * math.sin(s.phi) + s.r * math.cos(s.phi)) / max(math.cos(s.theta), 1e-3)

    def _lateral(self, s, rate: float, cmd: AutopilotCommand, dt: float) -> float:
        c = self.config
        rate_c = _clip(cmd.turn_rate_rad_s, math.radians(c.turn_rate_limit_deg_s))
        target = math.atan(max(s.speed, 0.1) * rate_c / G_MPS2) + c.turn_rate_kp * (rate_c - rate)
        target = _clip(target, c.bank_limit_rad)
        slew = math.radians(c.roll_rate_limit_deg_s) * dt
        self.bank_cmd += _clip(target - self.bank_cmd, slew)
        self.last["turn_rate"] = rate
        return _clip(c.bank_kp * (self.bank_cmd - s.phi) - c.roll_rate_kd * s.p, 1.0)

    def _longitudinal(self, s, rate: float, cmd: AutopilotCommand, dt: float) -> float:
        c = self.config
        pitch_lim = math.radians(c.pitch_limit_deg)
        gamma_c = _clip(cmd.gamma_rad, math.radians(c.gamma_limit_deg))
        err = gamma_c - s.gamma
        if c.gamma_ki > 0:
            self.i_gamma = _clip(self.i_gamma + err * dt, pitch_lim / c.gamma_ki)
        # a bank phi needs 1/cos(phi) of the lift: about that much more angle of attack
        alpha = self.trim["alpha_rad"]
        bank_alpha = alpha * (1.0 / max(math.cos(s.phi), 0.3) - 1.0)
        theta_c = _clip(alpha + gamma_c + c.gamma_kp * err + c.gamma_ki * self.i_gamma + bank_alpha, pitch_lim)
        q_turn = rate * math.sin(s.phi) * math.cos(s.theta)  # the pitch rate a level turn has
        u = self.trim["elevator"] - c.pitch_kp * (theta_c - s.theta) + c.pitch_rate_kd * (s.q - q_turn)
        return _clip(u, 1.0)

    def _rates(self, s, rates) -> tuple[float, float, float]:
        c = self.config
        pc, qc, rc = rates
        aileron = _clip(c.rate_kp * (pc - s.p), 1.0)
        elevator = _clip(self.trim["elevator"] - c.rate_kp * (qc - s.q), 1.0)
        rudder = _clip(c.rate_kp * (rc - s.r), 1.0)
        return aileron, elevator, rudder


def fly_for(flight, autopilot: Autopilot, cmd: AutopilotCommand, seconds: float) -> None:
    """Fly ``seconds`` (rounded to JSBSim steps) under one command, the autopilot at every step."""
    dt = flight.config.fdm_dt_s
    for _ in range(max(1, round(seconds / dt))):
        autopilot.step(flight, cmd, dt)
        flight.fdm.run()
