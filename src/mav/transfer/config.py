"""The 6-DoF flight model's configuration (docs/model.md §13): units, the flight dynamics model and
the autopilot. Frozen pydantic models like mav's own (no unknown fields, every number finite)."""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, model_validator

from mav.shared.scenarios.base import Frozen


class Units(Frozen):
    """How the kinematic model's units map to the flight model's (docs/model.md §13.3)."""

    gu_m: float = Field(1.0, gt=0)
    """Metres per graphical unit (GU)."""
    dt_s: float = Field(0.2, gt=0, le=10.0)
    """Seconds per kinematic step, one controller tick. 0.2 s makes the static scenario's
    2 GU a step (docs/model.md §6) 10 m/s, mav_wing's cruise, and 1 degree a step 5 degrees a second."""

    def speed_mps(self, speed_gu_per_step: float) -> float:
        """The kinematic speed in metres per second."""
        return speed_gu_per_step * self.gu_m / self.dt_s


class FdmConfig(Frozen):
    """The JSBSim model and how it is run (docs/model.md §13.1)."""

    aircraft: str | None = None
    """Folder holding ``<model>/<model>.xml`` (JSBSim's aircraft folder layout); None: mav's own
    airframes (``mav/transfer/data/aircraft``)."""
    model: str = Field("mav_wing", min_length=1)
    """The aircraft's name: the folder and the file under ``aircraft``."""
    cruise_mps: float = Field(10.0, gt=0, le=400.0)
    """Airspeed the flight starts at (trimmed) and the autopilot holds, m/s."""
    fdm_dt_s: float = Field(1.0 / 120.0, gt=0, le=0.1)
    """JSBSim's time step (its default, 1/120 s); the autopilot runs at every step."""
    trim: Literal["mav", "jsbsim"] = "mav"
    """How the start is trimmed for level flight: ``mav`` solves for angle of attack, elevator and
    throttle on JSBSim's own accelerations (any model with an instant throttle, like mav_wing);
    ``jsbsim`` calls JSBSim's trim (models with engines and propellers)."""
    lat0_deg: float = Field(0.0, ge=-80, le=80)
    """Latitude of the world's origin (mav's box corner)."""
    lon0_deg: float = Field(0.0, ge=-180, le=180)
    """Longitude of the world's origin."""


class Endings(Frozen):
    """When a 6-DoF epoch ends besides the kinematic endings (docs/model.md §13.5)."""

    stall_alpha_deg: float = Field(20.0, gt=0, lt=90)
    """Angle of attack above which the aircraft has stalled (mav_wing's lift is linear to about 20
    degrees and peaks at 25)."""
    loss_of_control_bank_deg: float = Field(75.0, gt=0, le=180)
    """Bank beyond which the aircraft is out of control (the autopilot commands at most its bank limit)."""
    loss_of_control_pitch_deg: float = Field(60.0, gt=0, le=90)
    """Pitch attitude (up or down) beyond which the aircraft is out of control."""


class AutopilotConfig(Frozen):
    """The autopilot's gains and limits (docs/model.md §13.2). Angles in degrees, rates in degrees
    per second; gains are per radian (or per m/s for airspeed) and give normalised control
    commands (elevator, aileron in [-1, 1], throttle in [0, 1])."""

    bank_limit_deg: float = Field(35.0, gt=0, lt=80)
    """Largest bank the turn loop commands."""
    roll_rate_limit_deg_s: float = Field(60.0, gt=0, le=720)
    """Largest rate of change of the commanded bank."""
    pitch_limit_deg: float = Field(25.0, gt=0, lt=80)
    """Largest pitch attitude (up or down) the climb loop commands."""
    gamma_limit_deg: float = Field(20.0, gt=0, lt=80)
    """Largest flight-path angle (climb or dive) the autopilot accepts as a command."""
    turn_rate_limit_deg_s: float = Field(30.0, gt=0, le=360)
    """Largest turn rate accepted as a command (the bank limit usually binds first)."""
    turn_rate_kp: float = Field(0.5, ge=0, le=100)
    """Bank added per rad/s of turn-rate error, on top of the coordinated-turn bank."""
    bank_kp: float = Field(1.5, ge=0, le=100)
    """Aileron per radian of bank error."""
    roll_rate_kd: float = Field(0.15, ge=0, le=100)
    """Aileron per rad/s of roll rate (damping)."""
    gamma_kp: float = Field(1.0, ge=0, le=100)
    """Pitch command per radian of flight-path-angle error."""
    gamma_ki: float = Field(0.4, ge=0, le=100)
    """Pitch command per radian-second of integrated flight-path-angle error (its integral is the
    height below the commanded path over the speed: it holds altitude)."""
    pitch_kp: float = Field(2.0, ge=0, le=100)
    """Elevator per radian of pitch error (a positive elevator lowers the nose)."""
    pitch_rate_kd: float = Field(0.3, ge=0, le=100)
    """Elevator per rad/s of pitch rate (damping)."""
    rate_kp: float = Field(0.5, ge=0, le=100)
    """L1 mapping only: aileron and elevator per rad/s of body-rate error."""
    airspeed_kp: float = Field(0.15, ge=0, le=100)
    """Throttle per m/s of airspeed error."""
    airspeed_ki: float = Field(0.05, ge=0, le=100)
    """Throttle per m of integrated airspeed error."""

    @model_validator(mode="after")
    def _limits(self) -> AutopilotConfig:
        if self.gamma_limit_deg > self.pitch_limit_deg:
            raise ValueError(f"gamma_limit_deg {self.gamma_limit_deg} exceeds pitch_limit_deg "
                             f"{self.pitch_limit_deg}: the aircraft could not reach the climb it accepts")
        return self

    @property
    def bank_limit_rad(self) -> float:
        return math.radians(self.bank_limit_deg)
