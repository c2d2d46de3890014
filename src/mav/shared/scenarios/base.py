"""What every scenario shares: the frozen-model base, the flight box, and the ``Scenario`` base class.

A scenario kind is one file of this package (``static.py``, ``evasive.py``, ``team.py``): its config
class, a subclass of :class:`Scenario` with its own defaults and fields, and its
:class:`ScenarioSpec` (inputs, kernel code, labels), listed once in the registry
(``mav.shared.scenarios``). ``Scenario(kind="evasive", ...)`` builds the kind's own class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, ClassVar, Literal, get_args

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_serializer, model_validator

from mav.shared.scenarios.city import City

# Upper bounds: far above any use, low enough that a typo cannot ask for terabytes or years.
MAX_SIZE_GU = 1e6
"""Largest world extent, radius or margin, in GU."""
MAX_ENERGY_STEPS = 1_000_000
"""Longest episode (steps); the paper's longest is 15,000."""


class Frozen(BaseModel):
    """Base: immutable, no unknown fields (a typo in a config file is an error).

    ``OMITTED_AT_DEFAULT`` names fields added after files were first written (a city, the
    readings, stages, restarts): at their default they are left out of the serialised document, so
    the files and the digests of configurations that do not use them stay as mav wrote them before.
    """

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)
    OMITTED_AT_DEFAULT: ClassVar[tuple[str, ...]] = ()

    @model_serializer(mode="wrap")
    def _omit_fields_at_default(self, handler: Any) -> Any:
        doc = handler(self)
        if isinstance(doc, dict):
            fields = type(self).model_fields
            for name in self.OMITTED_AT_DEFAULT:
                if getattr(self, name) == fields[name].default:
                    doc.pop(name, None)
        return doc


class World(Frozen):
    """The flight box (docs/model.md §1). Y is up."""

    OMITTED_AT_DEFAULT = ("city",)

    size_x_gu: float = Field(1000.0, gt=0, le=MAX_SIZE_GU)
    """Extent of the box along X, from 0."""
    size_y_gu: float = Field(600.0, gt=0, le=MAX_SIZE_GU)
    """Extent of the box along Y (altitude), from 0."""
    size_z_gu: float = Field(1500.0, gt=0, le=MAX_SIZE_GU)
    """Extent of the box along Z, from 0."""
    city: City | None = None
    """Buildings on the ground and the MAVs' range sensors (docs/model.md §11); None: the empty box."""

    @model_validator(mode="after")
    def _city_in_box(self) -> World:
        if self.city is not None:
            from mav.shared.scenarios.city import check_grid, check_in_box

            if self.city.buildings is None:
                check_grid(self.city, self.size_x_gu, self.size_z_gu)  # before generating (§11.1)
            check_in_box(self.buildings(), self.size_x_gu, self.size_y_gu, self.size_z_gu)
        return self

    def buildings(self) -> np.ndarray:
        """The city's buildings (B, 5) as [x_min, z_min, size_x, size_z, height] (read-only); (0, 5) without one."""
        return _buildings(self.city, self.size_x_gu, self.size_z_gu)

    @property
    def diagonal_gu(self) -> float:
        """Length of the box diagonal: the scale of the continuous distance input (§3)."""
        return math.sqrt(self.size_x_gu**2 + self.size_y_gu**2 + self.size_z_gu**2)


# The readings (docs/model.md §10.8): choices the paper leaves open, each a scenario field whose
# first value is mav's default.
RollCoupling = Literal["added", "shared_limit"]
RotationOrder = Literal["yaw_pitch_roll", "yaw_roll_pitch", "pitch_yaw_roll", "pitch_roll_yaw",
                        "roll_yaw_pitch", "roll_pitch_yaw"]
YawAxis = Literal["body", "world"]
DiscreteRoll = Literal["sign", "levels5"]
AngleScale = Literal["fraction_of_pi", "radians", "degrees"]
DistanceScale = Literal["diagonal", "gu", "target_radius"]
READINGS: dict[str, tuple[str, ...]] = {
    "roll_coupling": get_args(RollCoupling), "rotation_order": get_args(RotationOrder),
    "yaw_axis": get_args(YawAxis), "discrete_roll": get_args(DiscreteRoll),
    "angle_scale": get_args(AngleScale), "distance_scale": get_args(DistanceScale),
}
"""Reading field -> its choices, the default first (docs/model.md §10.8)."""
LEVELS5_BOUND_DEG = 45.0
"""``discrete_roll = "levels5"``: a bank beyond this many degrees reads +-1, a smaller one +-0.5."""


@dataclass(frozen=True)
class ScenarioSpec:
    """One scenario kind as the rest of mav sees it: the registry's row."""

    kind: str
    """The ``kind`` tag of its config (and its ``--scenario`` choice)."""
    config: type[Scenario]
    """Its config class."""
    kernel_code: int
    """Its code in the kernel (``mav.shared.kernel.params.KIND_*``)."""
    extra_inputs: tuple[str, ...] = ()
    """Sensor inputs it adds to the four of every MAV (§3), in network order."""
    extra_input_meanings: tuple[str, ...] = ()
    """What each of ``extra_inputs`` measures, for people (the viewer's hints); ``{field}`` is
    replaced by the scenario's value of that field."""
    title: str = ""
    """A few words for people: "static target"."""
    target_state: str | None = None
    """What the target's one bit of state means ("detected", "damaged"), or None."""
    target_alert: str | None = None
    """Legend text for the target's alert colour ("once it has ..."), or None."""
    champion_file: str | None = None
    """The evolved controller packaged for it in ``mav/shared/data`` (``mav bench``'s evolved case)."""
    report_figures: tuple[str, ...] = ()
    """Figures ``mav report`` draws for its runs, beside those of every kind ("success_vs_speed", "team")."""


class Scenario(Frozen):
    """Task, aircraft and sensing parameters every scenario has (docs/model.md §2, 3, 5, 6).

    ``Scenario(kind=..., ...)`` and ``Scenario.model_validate`` build the kind's own class
    (``StaticScenario``, ``EvasiveScenario``, ``TeamScenario``); a field of another kind is an error.
    """

    OMITTED_AT_DEFAULT = tuple(READINGS)  # §10.8

    kind: str = "static"
    """The scenario kind (``mav.shared.scenarios.SCENARIO_KINDS``)."""
    world: World = World()
    """The flight box."""
    target_radius_gu: float = Field(15.0, gt=0, le=MAX_SIZE_GU)
    """Radius of the target sphere; firing within it is a hit (§1, 5)."""
    speed_gu_per_step: float = Field(2.0, gt=0, le=MAX_SIZE_GU)
    """MAV speed in GU per step (§2)."""
    energy_steps: int = Field(5000, gt=0, le=MAX_ENERGY_STEPS)
    """Starting energy, one unit spent per step (§2)."""
    max_rotation_deg: float = Field(1.0, gt=0, le=180)
    """Largest yaw, pitch or roll per step, in degrees (§2)."""
    yaw_roll_coupling: float = Field(1.0, ge=-100, le=100)
    """Automatic roll added per degree of yaw, for architectures with roll (§2)."""
    deadband_deg: float = Field(1.0, ge=0, lt=90)
    """Discrete angle inputs are 0 within this dead band (§3)."""
    start_margin_gu: float = Field(100.0, ge=0, le=MAX_SIZE_GU)
    """MAV start positions keep this distance from every face of the box (§5)."""
    target_margin_gu: float = Field(50.0, ge=0, le=MAX_SIZE_GU)
    """Target centres keep target radius + this from every face (§5)."""
    min_start_distance_gu: float = Field(100.0, ge=0, le=MAX_SIZE_GU)
    """A start closer than this to the target is redrawn (§5)."""
    success_bonus: float = Field(100.0, ge=-1e9, le=1e9)
    """Fitness per successful epoch, equations 1 and 2 (§6)."""
    # The readings (§10.8): the default of each is mav's original choice.
    roll_coupling: RollCoupling = "added"
    """The yaw-induced roll on top of the commanded roll ("added"), or the sum clipped to
    +-max_rotation_deg ("shared_limit") (§2, §10.8)."""
    rotation_order: RotationOrder = "yaw_pitch_roll"
    """The order of the three body rotations within a step (§2, §10.8)."""
    yaw_axis: YawAxis = "body"
    """Yaw about the body's up vector ("body") or about the world vertical +Y ("world") (§2, §10.8)."""
    discrete_roll: DiscreteRoll = "sign"
    """Discrete roll input: the sign with the dead band ("sign"), or five levels -1, -0.5, 0, 0.5, 1
    ("levels5", +-1 beyond 45 degrees of bank) (§3, §10.8)."""
    angle_scale: AngleScale = "fraction_of_pi"
    """Continuous angle inputs as fractions of 180 degrees, in radians or in degrees (§3, §10.8)."""
    distance_scale: DistanceScale = "diagonal"
    """Continuous distance input over the box diagonal, in GU, or over the target radius (§3, §10.8)."""

    spec: ClassVar[ScenarioSpec]
    """The kind's registry row (set by each kind's file)."""

    def __new__(cls, *args: Any, **data: Any) -> Scenario:
        if cls is Scenario:  # the base builds the kind's own class
            cls = _config_class(data.get("kind", "static"))
        return super().__new__(cls)

    @classmethod
    def model_validate(cls, obj: Any, **kwargs: Any) -> Scenario:  # type: ignore[override]
        if cls is Scenario:
            kind = obj.get("kind", "static") if isinstance(obj, dict) else getattr(obj, "kind", "static")
            return _config_class(kind).model_validate(obj, **kwargs)
        return super().model_validate(obj, **kwargs)

    @classmethod
    def model_validate_json(cls, json_data: Any, **kwargs: Any) -> Scenario:  # type: ignore[override]
        if cls is Scenario:
            import json

            return cls.model_validate(json.loads(json_data), **kwargs)
        return super().model_validate_json(json_data, **kwargs)

    @model_validator(mode="before")
    @classmethod
    def _fields_of_the_kind(cls, data: Any) -> Any:
        if isinstance(data, dict) and cls is not Scenario:
            from mav.shared.scenarios import field_owners

            owners = field_owners()
            for name in data:
                if name not in cls.model_fields and name in owners:
                    raise ValueError(f"{name} applies only to the {' or '.join(owners[name])} scenario "
                                     f"(this is {cls.spec.kind})")
        return data

    @model_validator(mode="after")
    def _check_geometry(self) -> Scenario:
        w = self.world
        for name, size in (("x", w.size_x_gu), ("y", w.size_y_gu), ("z", w.size_z_gu)):
            if 2 * self.start_margin_gu >= size:
                raise ValueError(f"start_margin_gu {self.start_margin_gu} leaves no room along {name} (box {size})")
            if 2 * (self.target_radius_gu + self.target_margin_gu) >= size:
                raise ValueError(f"target margin leaves no room along {name} (box {size})")
        return self

    @model_validator(mode="after")
    def _check_city(self) -> Scenario:
        if self.world.city is not None:
            from mav.shared.scenarios.city import check_room

            check_room(self)
        return self

    def describe(self) -> str:
        """What is flown, where, in a few words for people: "static scenario", "team scenario in the
        business quarter (5 rays)" (every command's header line and the viewer's title say it)."""
        city = self.world.city
        return f"{self.kind} scenario" + ("" if city is None else f" in {city.describe()}")

    @property
    def n_inputs(self) -> int:
        """Sensor inputs per MAV: the four of §3, the kind's own, then one per ray of the city (§11)."""
        return 4 + len(self.spec.extra_inputs) + self.n_rays

    @property
    def n_rays(self) -> int:
        """Range sensors per MAV (docs/model.md §11): the city's rays, 0 without a city."""
        city = self.world.city
        return 0 if city is None else len(city.rays)

    @property
    def target_speed_gu_per_step(self) -> float:
        """Target speed in GU per step; 0 for a target that does not move."""
        return 0.0


PERTURBATIONS = ("perturb_sensor_noise_deg", "perturb_sensor_noise_gu", "perturb_rotation_lag_steps",
                 "perturb_turn_rate_spread", "perturb_speed_spread", "perturb_wind_gu_per_step",
                 "perturb_gust_gu_per_step")
"""The perturbation fields (docs/model.md §14) that turn the perturbed model on, each off at 0."""
TRANSFER_PERTURBATIONS: dict[str, float] = {
    "perturb_sensor_noise_deg": 3.0, "perturb_sensor_noise_gu": 3.0, "perturb_rotation_lag_steps": 5.0,
    "perturb_turn_rate_spread": 0.4, "perturb_speed_spread": 0.2, "perturb_wind_gu_per_step": 0.3,
    "perturb_gust_gu_per_step": 0.15,
}
"""Every perturbation on, at the sizes ``studies/transfer.toml`` evolves with and ``mav bench``'s
perturbed case measures (docs/model.md §14.5)."""


class SingleMavScenario(Scenario):
    """A scenario flown by one MAV.

    The ``perturb_*`` fields (docs/model.md §14) make the flight less ideal than the paper's model,
    to evolve controllers that do not rely on it (noise envelopes, domain randomisation): every one
    is off at 0, and the model is then the paper's to the bit.
    """

    OMITTED_AT_DEFAULT = (*Scenario.OMITTED_AT_DEFAULT, *PERTURBATIONS, "perturb_gust_time_steps")
    perturb_sensor_noise_deg: float = Field(0.0, ge=0, le=45)
    """Spread sigma of the noise on each sensed angle (azimuth, elevation, bank), degrees, drawn every
    step: the angle plus atan(tan(sigma) z), z of unit variance (§14.1)."""
    perturb_sensor_noise_gu: float = Field(0.0, ge=0, le=MAX_SIZE_GU)
    """Standard deviation of the noise on the sensed distance, GU, drawn every step (§14.1)."""
    perturb_rotation_lag_steps: float = Field(0.0, ge=0, le=1000)
    """Time constant of a first-order lag between the network's rotation outputs and the rotation
    flown, in steps (the autopilot's response); 0: none (§14.2)."""
    perturb_turn_rate_spread: float = Field(0.0, ge=0, le=0.9)
    """Each epoch's rotation limit is ``max_rotation_deg`` times a factor uniform in [1 - s, 1 + s] (§14.3)."""
    perturb_speed_spread: float = Field(0.0, ge=0, le=0.9)
    """Each epoch's speed is ``speed_gu_per_step`` times a factor uniform in [1 - s, 1 + s] (§14.3)."""
    perturb_wind_gu_per_step: float = Field(0.0, ge=0, le=MAX_SIZE_GU)
    """Largest steady wind: each epoch's is horizontal, its speed uniform in [0, this], its direction
    uniform; it drifts the MAV, not the target (§14.4)."""
    perturb_gust_gu_per_step: float = Field(0.0, ge=0, le=MAX_SIZE_GU)
    """Standard deviation of the gusts on each axis, GU per step, on top of the steady wind (§14.4)."""
    perturb_gust_time_steps: float = Field(20.0, gt=0, le=1e6)
    """Correlation time of the gusts, steps (§14.4)."""

    @model_validator(mode="after")
    def _perturbations_in_the_open(self) -> SingleMavScenario:
        if self.perturbed and self.world.city is not None:
            raise ValueError("the perturbations (docs/model.md §14) are not flown in a city at this version: "
                             "set the perturb_* fields to 0 or remove the city")
        return self

    def describe(self) -> str:
        """``Scenario.describe``, and "perturbed" when a perturbation is on (docs/model.md §14)."""
        return super().describe() + (", perturbed (docs/model.md §14)" if self.perturbed else "")

    @property
    def perturbed(self) -> bool:
        """Whether any perturbation is on (docs/model.md §14)."""
        return any(getattr(self, name) != 0.0 for name in PERTURBATIONS)

    def nominal(self) -> SingleMavScenario:
        """This scenario with every perturbation off: the paper's model (``mav transfer``'s
        kinematic side)."""
        off = {name: 0.0 for name in PERTURBATIONS}
        return self.model_copy(update=off) if self.perturbed else self

    @property
    def team_size(self) -> int:
        """MAVs per epoch: one."""
        return 1

    @property
    def half_success_bonus(self) -> float:
        """No half-success without a team: equation 1 is equation 2 with this 0."""
        return 0.0


def _config_class(kind: Any) -> type[Scenario]:
    from mav.shared.scenarios import SCENARIOS

    spec = SCENARIOS.get(kind) if isinstance(kind, str) else None
    if spec is None:
        raise ValueError(f"unknown scenario kind {kind!r}: choose {', '.join(SCENARIOS)}")
    return spec.config


@lru_cache(maxsize=16)
def _buildings(city: City | None, size_x_gu: float, size_z_gu: float) -> np.ndarray:
    b = np.zeros((0, 5)) if city is None else city.boxes(size_x_gu, size_z_gu)
    b.setflags(write=False)
    return b
