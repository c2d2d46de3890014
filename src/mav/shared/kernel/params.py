"""Every scalar the kernel reads, by name: one ``Params`` NamedTuple built from the configuration.

Fields carry the configuration's own names and units (``Scenario``, ``World``, ``Architecture``,
the network ``Layout``); the three values the kernel would otherwise derive on every call are
precomputed here and named for what they are (``max_rotation_rad``, ``tan_deadband``,
``diagonal_gu``, the input scales ``angle_divisor`` and ``distance_divisor``). The readings
(docs/model.md §10.8) are string choices in the configuration and int codes here: the index of the
choice in ``READINGS``, 0 for the default; the kernel branches on them outside its arithmetic. numba compiles attribute access on a NamedTuple (``p.detection_radius_gu``) to a
field load, so naming costs nothing at run time. The thread count is not a model parameter: it is
an argument of ``run_batch``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

from mav.shared.config import Architecture, Scenario
from mav.shared.network import MEMORY_NONE, layout
from mav.shared.scenarios import READINGS, SCENARIOS, evasive, static, team

# Scenario kinds as the kernel sees them (``Scenario.kind``): each kind's file states its code, and
# the kernel's one branch per kind tests these globals (numba folds them as constants).
KIND_STATIC, KIND_EVASIVE, KIND_TEAM = static.KERNEL_CODE, evasive.KERNEL_CODE, team.KERNEL_CODE
KIND_CODES: dict[str, int] = {kind: spec.kernel_code for kind, spec in SCENARIOS.items()}

# Reading codes (docs/model.md §10.8): the index of the choice in READINGS; the kernel names the
# ones it tests.
ROLL_ADDED, ROLL_SHARED_LIMIT = (READINGS["roll_coupling"].index(v) for v in ("added", "shared_limit"))
YAW_BODY, YAW_WORLD = (READINGS["yaw_axis"].index(v) for v in ("body", "world"))
ORDER_YAW_PITCH_ROLL = READINGS["rotation_order"].index("yaw_pitch_roll")
ROLL_SIGN, ROLL_LEVELS5 = (READINGS["discrete_roll"].index(v) for v in ("sign", "levels5"))


def reading_code(scenario: Scenario, name: str) -> int:
    """The kernel's code of the scenario's reading ``name``."""
    return READINGS[name].index(getattr(scenario, name))


def angle_divisor(scenario: Scenario) -> float:
    """Continuous angle input = angle in radians / this (docs/model.md §3, §10.8)."""
    return {"fraction_of_pi": math.pi, "radians": 1.0, "degrees": math.pi / 180.0}[scenario.angle_scale]


def distance_divisor(scenario: Scenario) -> float:
    """Continuous distance input = distance in GU / this (docs/model.md §3, §10.8)."""
    return {"diagonal": scenario.world.diagonal_gu, "gu": 1.0,
            "target_radius": scenario.target_radius_gu}[scenario.distance_scale]


class Params(NamedTuple):
    """The model parameters of one kernel call (docs/model.md §2-§6), under the configuration's names."""

    kind: int  # KIND_* code of Scenario.kind
    team_size: int  # M
    energy_steps: int  # steps of energy per MAV: the episode's longest length T
    damage_duration_steps: int
    # the network (mav.shared.network.Layout)
    n_in: int
    n_rot: int
    n_hidden: int  # 0 without a hidden layer
    memory: int  # MEMORY_* code
    discrete: bool
    feedforward: bool  # no hidden layer and no memory: the network is one matrix product
    # the architecture's rotations (yaw always)
    pitch: bool
    roll: bool
    # the world and the MAV
    size_x_gu: float
    size_y_gu: float
    size_z_gu: float
    diagonal_gu: float
    target_radius_gu: float
    speed_gu_per_step: float
    max_rotation_rad: float  # radians(Scenario.max_rotation_deg)
    yaw_roll_coupling: float
    tan_deadband: float  # tan(radians(Scenario.deadband_deg)), for the discrete inputs
    # the readings (docs/model.md §10.8): codes of the choices (0 = default) and the input scales
    roll_coupling: int  # ROLL_ADDED or ROLL_SHARED_LIMIT
    rotation_order: int  # index in READINGS["rotation_order"]
    yaw_axis: int  # YAW_BODY or YAW_WORLD
    discrete_roll: int  # ROLL_SIGN or ROLL_LEVELS5
    angle_divisor: float  # continuous angle input = radians / this (pi: fractions of 180 degrees)
    distance_divisor: float  # continuous distance input = GU / this (the diagonal by default)
    default_kinematics: bool  # roll_coupling, rotation_order and yaw_axis all at their defaults
    # the evasive target (0 for the kinds without one)
    target_speed_gu_per_step: float
    detection_radius_gu: float
    detection_probability: float
    # the team (0 for the kinds without one)
    teammate_radius_gu: float
    # fitness (equations 1 and 2)
    success_bonus: float
    half_success_bonus: float
    # the perturbations (docs/model.md §14; all 0 and ``perturbed`` False for the paper's model)
    perturbed: bool  # any of them on: the drivers take the perturbed step
    noise_tan: float  # tan of each sensed angle's noise's standard deviation (the angle plus atan(noise_tan z))
    noise_gu: float  # of the sensed distance's, GU
    lag_alpha: float  # the rotation lag's step response per step: 1 - exp(-1 / tau), 1 without a lag
    turn_spread: float  # per-epoch factors uniform in [1 - s, 1 + s]
    speed_spread: float
    wind_gu: float  # the largest steady wind, GU per step
    gust_a: float  # the gusts' decay per step, exp(-1 / tau_g)
    gust_b: float  # the gusts' innovation per step, sigma * sqrt(1 - a ** 2)


@lru_cache(maxsize=64)
def kernel_params(scenario: Scenario, arch: Architecture) -> Params:
    """The kernel's ``Params`` for ``scenario`` flown by ``arch``.

    A field the scenario's kind does not have is 0: the kernel reads it only in that kind's branch
    (the half-success bonus multiplies a count that is 0 outside the team scenario).
    """
    lay = layout(arch, scenario.n_inputs)
    w = scenario.world
    return Params(
        kind=KIND_CODES[scenario.kind],
        team_size=int(scenario.team_size),
        energy_steps=int(scenario.energy_steps),
        damage_duration_steps=int(getattr(scenario, "damage_duration_steps", 0)),
        n_in=int(lay.n_in),
        n_rot=int(lay.n_rot),
        n_hidden=int(lay.n_hidden),
        memory=int(lay.memory),
        discrete=bool(lay.discrete),
        feedforward=lay.n_hidden == 0 and lay.memory == MEMORY_NONE,
        pitch=bool(arch.pitch),
        roll=bool(arch.roll),
        size_x_gu=float(w.size_x_gu),
        size_y_gu=float(w.size_y_gu),
        size_z_gu=float(w.size_z_gu),
        diagonal_gu=float(w.diagonal_gu),
        target_radius_gu=float(scenario.target_radius_gu),
        speed_gu_per_step=float(scenario.speed_gu_per_step),
        max_rotation_rad=math.radians(scenario.max_rotation_deg),
        yaw_roll_coupling=float(scenario.yaw_roll_coupling),
        tan_deadband=math.tan(math.radians(scenario.deadband_deg)),
        roll_coupling=reading_code(scenario, "roll_coupling"),
        rotation_order=reading_code(scenario, "rotation_order"),
        yaw_axis=reading_code(scenario, "yaw_axis"),
        discrete_roll=reading_code(scenario, "discrete_roll"),
        angle_divisor=float(angle_divisor(scenario)),
        distance_divisor=float(distance_divisor(scenario)),
        default_kinematics=all(reading_code(scenario, k) == 0 for k in ("roll_coupling", "rotation_order", "yaw_axis")),
        target_speed_gu_per_step=float(scenario.target_speed_gu_per_step),
        detection_radius_gu=float(getattr(scenario, "detection_radius_gu", 0)),
        detection_probability=float(getattr(scenario, "detection_probability", 0)),
        teammate_radius_gu=float(getattr(scenario, "teammate_radius_gu", 0)),
        success_bonus=float(scenario.success_bonus),
        half_success_bonus=float(getattr(scenario, "half_success_bonus", 0)),
        **_perturbation_params(scenario),
    )


def _perturbation_params(scenario: Scenario) -> dict:
    """The perturbations' ``Params`` (docs/model.md §14): what the kernel reads, precomputed."""
    tau = float(getattr(scenario, "perturb_rotation_lag_steps", 0.0))
    tau_g = float(getattr(scenario, "perturb_gust_time_steps", 1.0))
    gust = float(getattr(scenario, "perturb_gust_gu_per_step", 0.0))
    a = math.exp(-1.0 / tau_g)
    return dict(
        perturbed=bool(getattr(scenario, "perturbed", False)),
        noise_tan=math.tan(math.radians(float(getattr(scenario, "perturb_sensor_noise_deg", 0.0)))),
        noise_gu=float(getattr(scenario, "perturb_sensor_noise_gu", 0.0)),
        lag_alpha=1.0 if tau == 0.0 else -math.expm1(-1.0 / tau),
        turn_spread=float(getattr(scenario, "perturb_turn_rate_spread", 0.0)),
        speed_spread=float(getattr(scenario, "perturb_speed_spread", 0.0)),
        wind_gu=float(getattr(scenario, "perturb_wind_gu_per_step", 0.0)),
        gust_a=a,
        gust_b=gust * math.sqrt(-math.expm1(-2.0 / tau_g)),
    )
