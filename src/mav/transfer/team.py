"""One team epoch in the 6-DoF flight model (docs/model.md §13.6): the paper's team of four
(docs/model.md §6.3), each MAV an aircraft in JSBSim behind its own autopilot.

The epoch keeps the kinematic team's order of a step (``kernel.episode.team_steps``): the
damage wears off; every flying MAV senses (the target's four inputs from its 6-DoF state as in
``epoch.sense``, the target's damage, a teammate within ``teammate_radius_gu``) and thinks on the
state at the start of the step; then, in MAV order, a MAV whose end unit fires ends (a hit
damages the target or, on a damaged one, wins the epoch), the others fly one tick through the
mapping. The rules are the kernel's own (``kernel.rules``: the fire's ending, the hit's outcome,
the damage window, energy, whether the epoch goes on), called here in Python. Endings as in
``epoch``: the kinematic ones and ``ground``, ``stall``, ``loss_of_control``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from mav.shared.config import Architecture, Scenario
from mav.shared.kernel import rules
from mav.shared.network import ReferenceNetwork, layout
from mav.shared.simulate import kernel_params
from mav.transfer.autopilot import Autopilot
from mav.transfer.config import AutopilotConfig, Endings, FdmConfig, Units
from mav.transfer.epoch import (
    _physical_ending,
    fire_ending,
    fly_outputs_tick,
    kernel_python,
    sense,
    start_forward,
)
from mav.transfer.fdm import Flight
from mav.transfer.mapping import Rotations

OUTCOMES = ("fail", "half_success", "success")
"""A team epoch's outcome by the kernel's code (``rules.FAIL``, ``HALF_SUCCESS``, ``SUCCESS``)."""


HIT_OUTCOME, WEARS_OFF = kernel_python(rules.hit_outcome), kernel_python(rules.damage_wears_off)
GOES_ON, OUT_OF_ENERGY = kernel_python(rules.episode_goes_on), kernel_python(rules.out_of_energy)


@dataclass
class TeamEpochResult:
    """What one 6-DoF team epoch measured: per MAV (M,) its ending, steps, distance at the start
    and at its end (GU); the epoch's outcome, length (steps) and hits; the mean absolute turn-rate
    error of the autopilots (deg/s); ``paths_gu`` (M, T+1, 3) and ``bank_deg`` (M, T+1) when
    recorded (a MAV that stopped keeps its last position)."""

    endings: list[str]
    steps: list[int]
    d_start: list[float]
    d_end: list[float]
    outcome: str
    length: int
    hits: int
    time_s: float
    turn_rate_error_deg_s: float
    paths_gu: np.ndarray | None = None
    bank_deg: np.ndarray | None = None


class _Mav:
    """One aircraft of the team with its network, autopilot and mapping state."""

    def __init__(self, genome, scenario, arch, pos_gu, azimuth_rad, *, units, fdm, autopilot):
        self.flight = Flight(pos_gu, start_forward(azimuth_rad), config=fdm, units=units)
        self.ap = Autopilot(autopilot or AutopilotConfig(), self.flight.trim, self.flight.config.cruise_mps)
        self.net = ReferenceNetwork(np.asarray(genome, dtype=np.float64), layout(arch, scenario.n_inputs))
        self.state = {"bank_rad": 0.0}
        self.flying = True
        self.ending = "out_of_energy"
        self.steps = 0
        self.d_start = 0.0
        self.d_end = 0.0
        self.outputs = None
        self.fire = False


def _near(mavs: list[_Mav], m: int, radius: float) -> float:
    """1 if a flying teammate of MAV m is within ``radius`` GU at the start of the step (docs/model.md §3)."""
    p = mavs[m].flight.pos_gu
    for q, other in enumerate(mavs):
        if q != m and other.flying and float(np.linalg.norm(p - other.flight.pos_gu)) <= radius:
            return 1.0
    return 0.0


class _TeamEpoch:
    """The state of one team epoch between steps: the MAVs, the target's damage (since
    ``damaged_at``), the hits, the outcome so far and the MAVs still flying."""

    def __init__(self, mavs: list[_Mav], target: np.ndarray, p, box: np.ndarray, endings: Endings) -> None:
        self.mavs, self.target, self.p, self.box, self.endings = mavs, target, p, box, endings
        self.damaged, self.damaged_at, self.hits, self.outcome, self.n_flying = False, 0, 0, rules.FAIL, len(mavs)
        self.errors: list[float] = []
        self.paths = [[mav.flight.pos_gu] for mav in mavs]
        self.banks = [[mav.flight.bank_deg] for mav in mavs]

    def record_row(self) -> None:
        for m, mav in enumerate(self.mavs):
            self.paths[m].append(mav.flight.pos_gu)
            self.banks[m].append(mav.flight.bank_deg)

    def finish(self, t: int) -> None:
        """MAVs still flying when the epoch ended (a win): their current distance counts."""
        for mav in self.mavs:
            if mav.flying:
                mav.steps, mav.ending, mav.d_end = t, "still_flying", self.distance(mav)

    def distance(self, mav: _Mav) -> float:
        return float(np.linalg.norm(self.target - mav.flight.pos_gu))

    def think(self, sense_frame: str) -> None:
        """Every flying MAV senses and thinks on the state at the start of the step (docs/model.md §3)."""
        for m, mav in enumerate(self.mavs):
            if mav.flying:
                x, _ = sense(mav.flight, self.target, self.p, sense_frame, mav.state["bank_rad"])
                near = _near(self.mavs, m, self.p.teammate_radius_gu)
                mav.outputs, mav.fire = mav.net.step(np.concatenate([x, [1.0 if self.damaged else 0.0, near]]))

    def fire(self, mav: _Mav, t: int) -> None:
        """The end unit fired: a hit damages the target, or on a damaged one wins (kernel.rules)."""
        d = self.distance(mav)
        mav.flying, mav.steps, mav.d_end, mav.ending = False, t, d, fire_ending(d, self.p.target_radius_gu)
        self.n_flying -= 1
        if mav.ending == "success":
            self.hits += 1
            self.outcome = HIT_OUTCOME(True, self.damaged)
            if not self.damaged:
                self.damaged, self.damaged_at = True, t

    def fly(self, mav: _Mav, t: int, rot: Rotations, dt_s: float, mapping: str, frame: str) -> None:
        """One tick through the mapping and the autopilot; then the 6-DoF endings and energy."""
        fly_outputs_tick(mav.flight, mav.ap, mav.outputs, rot, dt_s, mapping, frame, mav.state, self.errors)
        stop = _physical_ending(mav.flight, self.box, self.endings)
        if stop is None and OUT_OF_ENERGY(t + 1, self.p.energy_steps):
            stop = "out_of_energy"
        if stop is not None:
            mav.flying, mav.ending, mav.steps, mav.d_end = False, stop, t + 1, self.distance(mav)
            self.n_flying -= 1


def fly_team_epoch(genome, scenario: Scenario, arch: Architecture, mav_pos_gu, azimuth_rad, target_gu, *,
                   units: Units | None = None, fdm: FdmConfig | None = None,
                   autopilot: AutopilotConfig | None = None, endings: Endings | None = None,
                   mapping: Literal["autopilot", "rates"] = "autopilot",
                   frame: Literal["banked", "level", "network"] = "network",
                   sense_frame: Literal["banked", "level", "network"] = "network",
                   record: bool = False) -> TeamEpochResult:
    """Fly one team epoch of ``genome`` (every MAV flies the same network, docs/model.md §6.3) from
    a kinematic start: positions (M, 3) and azimuths (M,) of the MAVs, the target's centre (3,), GU."""
    if scenario.kind != "team" or scenario.world.city is not None:
        raise ValueError("fly_team_epoch flies the team scenario without a city (docs/model.md §6.3)")
    units = units or Units()
    p = kernel_params(scenario, arch)
    M = int(scenario.team_size)
    pos0 = np.asarray(mav_pos_gu, dtype=np.float64).reshape(M, 3)
    az0 = np.asarray(azimuth_rad, dtype=np.float64).reshape(M)
    mavs = [_Mav(genome, scenario, arch, pos0[m], float(az0[m]), units=units, fdm=fdm, autopilot=autopilot)
            for m in range(M)]
    rot = Rotations(scenario.max_rotation_deg, arch.pitch, arch.roll, scenario.yaw_roll_coupling)
    w = scenario.world
    ep = _TeamEpoch(mavs, np.asarray(target_gu, dtype=np.float64), p,
                    np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu]), endings or Endings())
    for mav in mavs:
        mav.d_start = ep.distance(mav)
    t = 0
    while GOES_ON(t, p.energy_steps, ep.n_flying, ep.outcome):
        if WEARS_OFF(ep.damaged, t, ep.damaged_at, p.damage_duration_steps):
            ep.damaged = False
        ep.think(sense_frame)
        for mav in mavs:  # the end unit, in MAV order; then the flight of one tick
            if mav.flying:
                ep.fire(mav, t) if mav.fire else ep.fly(mav, t, rot, units.dt_s, mapping, frame)
        if record:
            ep.record_row()
        t += 1
    ep.finish(t)
    return TeamEpochResult(
        endings=[m.ending for m in mavs], steps=[m.steps for m in mavs], d_start=[m.d_start for m in mavs],
        d_end=[m.d_end for m in mavs], outcome=OUTCOMES[ep.outcome], length=t, hits=ep.hits,
        time_s=max(m.flight.time_s for m in mavs),
        turn_rate_error_deg_s=math.degrees(float(np.mean(ep.errors))) if ep.errors else 0.0,
        paths_gu=np.array(ep.paths) if record else None, bank_deg=np.array(ep.banks) if record else None)


def matched_units(scenario: Scenario, fdm: FdmConfig | None = None, dt_s: float = 0.2) -> Units:
    """The units that make the scenario's kinematic speed the airframe's cruise speed at ``dt_s``
    seconds a step (docs/model.md §13.3): 1 GU = 1 m for the static target's 2 GU a step at 0.2 s
    and 10 m/s, 2 m for the team's 1 GU a step."""
    cruise = (fdm or FdmConfig()).cruise_mps
    return Units(gu_m=cruise * dt_s / scenario.speed_gu_per_step, dt_s=dt_s)
