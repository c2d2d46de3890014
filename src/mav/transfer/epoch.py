"""One epoch of one MAV (static or evasive target) flown in the 6-DoF flight model (docs/model.md §13.5).

The epoch follows the kinematic one (docs/model.md §2-§5) with the aircraft in JSBSim: each
controller tick (``Units.dt_s``) the MAV senses the target from its 6-DoF state with mav's own
sensors (``sense_scalar``, on the flight-path frame: position, velocity direction, bank), runs the
network (``ReferenceNetwork``), ends if the end unit fires (success within the target radius, else
fired away), or else hands the rotation outputs to the autopilot through the mapping and flies one
tick. Endings: the kinematic ones (``success``, ``fired_away``, ``left_box``, ``out_of_energy``)
and ``ground`` (altitude at or below 0), ``stall`` (angle of attack above ``Endings``' limit) and
``loss_of_control`` (bank or pitch beyond ``Endings``' limits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mav.shared.config import Architecture, Scenario
from mav.shared.network import ReferenceNetwork, layout
from mav.shared.simulate import kernel_params
from mav.transfer.autopilot import Autopilot
from mav.transfer.config import AutopilotConfig, Endings, FdmConfig, Units
from mav.transfer.fdm import Flight
from mav.transfer.mapping import (
    Rotations,
    banked_frame,
    command_from_outputs,
    fly_tick,
    level_frame,
)

ENDINGS = ("success", "fired_away", "left_box", "out_of_energy", "ground", "stall", "loss_of_control")


def kernel_python(f):
    """A function of the kernel (``kernel.rules``, ``kernel.step``, ``kernel.fmath``) as plain Python:
    its ``py_func`` (the compiled one where there is none, under NUMBA_DISABLE_JIT), so the 6-DoF
    drivers follow the kernel's own rules without compiling them for Python's types."""
    return getattr(f, "py_func", f)


def fire_ending(d: float, radius: float) -> str:
    """The end unit fired at distance d: ``success`` or ``fired_away`` by the kernel's rule
    (``rules.fire_ending``, docs/model.md §5)."""
    from mav.shared.kernel import rules

    return {rules.HIT: "success", rules.FIRED_AWAY: "fired_away"}[kernel_python(rules.fire_ending)(d, radius)]


def fly_outputs_tick(flight, ap, outputs, rot, dt_s: float, mapping: str, frame: str, state: dict,
                     errors: list[float]) -> None:
    """One controller tick: the network's rotation outputs through the mapping to the autopilot,
    which flies them; under the autopilot mapping the tick's turn-rate error is appended to ``errors``."""
    cmd = command_from_outputs(flight, outputs, rot, dt_s, mapping=mapping, frame=frame, state=state)
    fly_tick(flight, ap, cmd, dt_s)
    if cmd.rates_rad_s is None:
        errors.append(abs(cmd.turn_rate_rad_s - ap.last.get("turn_rate", 0.0)))


@dataclass
class EpochResult:
    """What one 6-DoF epoch measured. Distances in GU; ``path_gu`` (T+1, 3) and ``bank_deg`` (T+1,)
    when recorded; ``turn_rate_error_deg_s`` the mean absolute error of the autopilot's turn rate
    over the ticks (commanded at the tick's start, flown at its end)."""

    ending: str
    steps: int
    d_start: float
    d_end: float
    time_s: float
    turn_rate_error_deg_s: float
    path_gu: np.ndarray | None = None
    bank_deg: np.ndarray | None = None


def start_forward(azimuth_rad: float) -> np.ndarray:
    """mav's start heading: f = (sin a, 0, cos a) by the kernel's own sincos (docs/model.md §12)."""
    from mav.shared.kernel import fmath

    s, c = kernel_python(fmath.sincos)(float(azimuth_rad))
    return np.array([s, 0.0, c])


def sense(flight: Flight, target_gu, p, frame: Literal["banked", "level", "network"] = "banked",
          bank_rad: float = 0.0) -> tuple[np.ndarray, float]:
    """The four inputs of docs/model.md §3 from the 6-DoF state, and the distance (GU): on the
    flight-path frame with the aircraft's bank (``banked``, the default: the roll input reads the
    bank), or with the bank taken out (``level``, a diagnostic: the roll input reads 0, as it
    always does in the kinematic model for an architecture without roll), or with the bank the
    network's rolls have built up (``network``, ``bank_rad``: the kinematic frame's bank)."""
    from mav.shared.kernel.step import sense_scalar  # compiled once, cached (NUMBA_CACHE_DIR)

    pos = flight.pos_gu
    if frame == "banked":
        f, u, r = flight.path_frame
    elif frame == "network":
        f, u, r = banked_frame(flight.path_frame[0], bank_rad)
    else:
        f, u, r = level_frame(flight.path_frame[0])
    *x, d = sense_scalar(pos[0], pos[1], pos[2], f[0], f[1], f[2], r[1], u[1], target_gu[0], target_gu[1],
                         target_gu[2], p.discrete, p.tan_deadband, p.target_radius_gu, p.distance_divisor,
                         p.angle_divisor, p.discrete_roll)
    return np.array(x), d


def _physical_ending(flight: Flight, box: np.ndarray, endings: Endings) -> str | None:
    pos = flight.pos_gu
    if flight.altitude_m <= 0.0:
        return "ground"
    if np.any(pos < 0) or np.any(pos > box):
        return "left_box"
    if flight.alpha_deg > endings.stall_alpha_deg:
        return "stall"
    phi, theta, _ = flight.euler_rad
    if (abs(math.degrees(phi)) > endings.loss_of_control_bank_deg
            or abs(math.degrees(theta)) > endings.loss_of_control_pitch_deg):
        return "loss_of_control"
    return None


class _Fleeing:
    """The evasive target's turn before the MAV's, each step (docs/model.md §6.2), by the kernel's
    own functions (``step.flee``, ``rules.detects``, ``step.epoch_uniform``): once it has detected
    the MAV it flees to the candidate farthest from it; then it detects the MAV within its radius
    with its probability, from the epoch's own stream (``target_seed``)."""

    def __init__(self, scenario: Scenario, arch: Architecture, p, target_seed) -> None:
        from mav.shared.simulate import flee_directions

        self.p, self.seed, self.detected = p, np.uint64(target_seed), False
        self.dirs = flee_directions(not arch.pitch)

    def turn(self, target: np.ndarray, pos_gu: np.ndarray, t: int) -> np.ndarray:
        from mav.shared.kernel import rules, step

        if self.detected:
            target = target.copy()
            kernel_python(step.flee)(target, pos_gu.reshape(1, 3), 0, self.dirs, self.p, None)
        d = float(np.linalg.norm(pos_gu - target))
        self.detected = kernel_python(rules.detects)(d, self.p.detection_radius_gu, self.detected, step.epoch_uniform(self.seed, t),
                                self.p.detection_probability)
        return target


def fly_epoch(genome, scenario: Scenario, arch: Architecture, mav_pos_gu, azimuth_rad: float, target_gu, *,
              units: Units | None = None, fdm: FdmConfig | None = None, autopilot: AutopilotConfig | None = None,
              endings: Endings | None = None, mapping: Literal["autopilot", "rates"] = "autopilot",
              frame: Literal["banked", "level", "network"] = "network",
              sense_frame: Literal["banked", "level", "network"] = "network",
              record: bool = False, target_seed: int | None = None) -> EpochResult:
    """Fly one epoch of ``genome`` against the static target or the evasive one (docs/model.md
    §6.1, §6.2; ``target_seed``: the epoch's own target stream, ``Starts.target_seed``) from a
    kinematic start (position GU (3,), heading azimuth, target centre GU (3,)) in the 6-DoF model.
    ``mapping`` and ``frame``: the command mapping (``mav.transfer.mapping``); ``sense_frame``: the
    sensors' frame (``sense``)."""
    if scenario.kind not in ("static", "evasive") or scenario.team_size != 1 or scenario.world.city is not None:
        raise ValueError("fly_epoch flies the static and the evasive target without a city (docs/model.md §6.1-§6.2)")
    if scenario.kind == "evasive" and target_seed is None:
        raise ValueError("an evasive epoch needs its target_seed (Starts.target_seed)")
    units, endings = units or Units(), endings or Endings()
    p = kernel_params(scenario, arch)
    net = ReferenceNetwork(np.asarray(genome, dtype=np.float64), layout(arch, scenario.n_inputs))
    flight = Flight(mav_pos_gu, start_forward(azimuth_rad), config=fdm, units=units)
    ap = Autopilot(autopilot or AutopilotConfig(), flight.trim, flight.config.cruise_mps)
    rot = Rotations(scenario.max_rotation_deg, arch.pitch, arch.roll, scenario.yaw_roll_coupling)
    target = np.asarray(target_gu, dtype=np.float64)
    w = scenario.world
    box = np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu])
    path, banks, errors = [flight.pos_gu], [flight.bank_deg], []
    ending, d_start, steps, state = "out_of_energy", None, 0, {"bank_rad": 0.0}
    # the evasive target has not detected the MAV at the start: its first turn leaves it in place
    fleeing = _Fleeing(scenario, arch, p, target_seed) if scenario.kind == "evasive" else None
    for t in range(scenario.energy_steps):
        if fleeing is not None:
            target = fleeing.turn(target, flight.pos_gu, t)
        x, d = sense(flight, target, p, sense_frame, state["bank_rad"])
        d_start = d if d_start is None else d_start
        outputs, fire = net.step(x)
        if fire:
            ending = fire_ending(d, scenario.target_radius_gu)
            break
        fly_outputs_tick(flight, ap, outputs, rot, units.dt_s, mapping, frame, state, errors)
        steps = t + 1
        if record:
            path.append(flight.pos_gu)
            banks.append(flight.bank_deg)
        stop = _physical_ending(flight, box, endings)
        if stop is not None:
            ending = stop
            break
    d_end = float(np.linalg.norm(target - flight.pos_gu))
    return EpochResult(ending=ending, steps=steps, d_start=float(d_start), d_end=d_end, time_s=flight.time_s,
                       turn_rate_error_deg_s=math.degrees(float(np.mean(errors))) if errors else 0.0,
                       path_gu=np.array(path) if record else None,
                       bank_deg=np.array(banks) if record else None)
