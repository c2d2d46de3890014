"""The city (docs/model.md §11): buildings standing on the ground of the flight box, and range sensors.

A city is part of the world (``World.city``): every scenario can fly in one. Its buildings are
axis-aligned boxes ``[x_min_gu, z_min_gu, size_x_gu, size_z_gu, height_gu]`` standing on the
ground (Y = 0), either

- generated from ``seed`` (:func:`generate_buildings`): a street grid of square blocks, each block
  an open plaza (chance ``plaza_fraction``) or split into ``lots_per_side`` x ``lots_per_side``
  lots; a lot holds a building with chance ``density``, whose sides are a fraction of the lot's,
  uniform in [``footprint_min``, ``footprint_max``], placed uniformly within the lot, and whose
  height is uniform in [``height_min_gu``, ``height_max_gu``]; or
- given as a list (``buildings``), read from a layout file (``file``: a path, or the name of a
  layout shipped in ``mav/shared/data/cities``). A file's buildings are embedded in the resolved
  configuration, so an individual file carries its city and replays without the layout file.

The MAVs sense the city with ``rays``: directions fixed in the body frame, each reading the
distance to the nearest building face or the ground within ``ray_range_gu``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

MAX_BUILDINGS = 5000
"""Most buildings in one city: far above a city quarter, low enough to check overlaps at once."""
MAX_RAYS = 32
"""Most range sensors per MAV."""
LAYOUT_FORMAT = "mav-city"
"""The ``format`` of a layout file."""
SHIPPED_LAYOUTS = ("business_quarter",)
"""Layouts shipped in ``mav/shared/data/cities`` (``file = "business_quarter"``)."""

Building = tuple[float, float, float, float, float]
"""x_min_gu, z_min_gu, size_x_gu, size_z_gu, height_gu."""
DEFAULT_RAYS: tuple[tuple[float, float], ...] = ((-60.0, 0.0), (-30.0, 0.0), (0.0, 0.0), (30.0, 0.0), (60.0, 0.0))
"""A fan of five rays in the wing plane, 30 degrees apart: (azimuth, elevation) in degrees."""


class City(BaseModel):
    """Buildings of the world and the MAVs' range sensors (docs/model.md §11)."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    seed: int = Field(0, ge=0, le=2**63 - 1)
    """Seed of a generated city (unused when ``buildings`` or ``file`` is given)."""
    block_size_gu: float = Field(150.0, gt=0, le=1e6)
    """Side of a square block of the street grid."""
    street_width_gu: float = Field(50.0, ge=0, le=1e6)
    """Width of the streets between blocks (and around the grid's edge, half of it)."""
    lots_per_side: int = Field(2, ge=1, le=16)
    """A block is split into lots_per_side x lots_per_side lots, at most one building each."""
    density: float = Field(0.6, ge=0, le=1)
    """Chance that a lot holds a building."""
    plaza_fraction: float = Field(0.1, ge=0, le=1)
    """Chance that a block is an open plaza, with no building."""
    footprint_min: float = Field(0.6, gt=0, le=1)
    """Smallest side of a building as a fraction of its lot's side."""
    footprint_max: float = Field(0.9, gt=0, le=1)
    """Largest side of a building as a fraction of its lot's side."""
    height_min_gu: float = Field(30.0, gt=0, le=1e6)
    """Lowest building."""
    height_max_gu: float = Field(250.0, gt=0, le=1e6)
    """Tallest building."""
    file: str | None = Field(None, max_length=4096)
    """A layout file (JSON, ``{"format": "mav-city", "buildings": [[x, z, sx, sz, h], ...]}``) or a
    shipped layout's name; its buildings are read once and embedded in ``buildings``."""
    buildings: tuple[Building, ...] | None = None
    """The buildings as [x_min_gu, z_min_gu, size_x_gu, size_z_gu, height_gu]; None: generated."""
    start_clearance_gu: float = Field(30.0, ge=0, le=1e6)
    """A MAV starts at least this far from every building."""
    target_clearance_gu: float = Field(10.0, ge=0, le=1e6)
    """The target sphere's surface keeps at least this distance from every building."""
    rays: tuple[tuple[float, float], ...] = DEFAULT_RAYS
    """Range sensors: (azimuth, elevation) in degrees in the body frame; azimuth positive to the
    right wing, elevation positive to the up vector; (0, 0) is the nose."""
    ray_range_gu: float = Field(200.0, gt=0, le=1e6)
    """Rays see this far; a ray seeing nothing reads 1 (continuous input) or 0 (discrete)."""
    cell_gu: float = Field(25.0, gt=0, le=1e6)
    """Side of the ground grid the kernel indexes buildings by: changes speed, never results."""

    @field_validator("buildings", "rays", mode="before")
    @classmethod
    def _lists(cls, v: Any) -> Any:
        # TOML and strict validation: a list of lists is the tuple of tuples
        if isinstance(v, list):
            return tuple(tuple(b) if isinstance(b, list) else b for b in v)
        return v

    @model_validator(mode="before")
    @classmethod
    def _read_file(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("file") is not None and data.get("buildings") is None:
            if not isinstance(data["file"], str):
                return data  # validation names the type
            data = {**data, "buildings": read_layout(data["file"])}
        return data

    @model_validator(mode="after")
    def _check(self) -> City:
        if self.footprint_min > self.footprint_max:
            raise ValueError(f"footprint_min {self.footprint_min} exceeds footprint_max {self.footprint_max}")
        if self.height_min_gu > self.height_max_gu:
            raise ValueError(f"height_min_gu {self.height_min_gu} exceeds height_max_gu {self.height_max_gu}")
        if not 1 <= len(self.rays) <= MAX_RAYS:
            raise ValueError(f"rays: give 1 to {MAX_RAYS} rays, not {len(self.rays)}")
        for i, (az, el) in enumerate(self.rays):
            if not (-180 <= az <= 180 and -90 <= el <= 90):
                raise ValueError(f"rays.{i}: azimuth must be in [-180, 180] and elevation in [-90, 90] degrees")
        if self.buildings is not None:
            check_buildings(self.buildings)
        return self

    def boxes(self, size_x_gu: float, size_z_gu: float) -> np.ndarray:
        """The buildings (B, 5) as [x_min, z_min, size_x, size_z, height] in a box of this size."""
        if self.buildings is not None:
            return np.array(self.buildings, dtype=np.float64).reshape(-1, 5)
        return generate_buildings(self, size_x_gu, size_z_gu)

    def describe(self) -> str:
        """A few words for people: "a city (generated, seed 0, density 0.6; 5 rays)", "the business
        quarter (5 rays)", "a city from my_city.json (12 buildings; 3 rays)"."""
        rays = f"{len(self.rays)} ray{'' if len(self.rays) == 1 else 's'}"
        if self.file in SHIPPED_LAYOUTS:
            return f"the {self.file.replace('_', ' ')} ({rays})"
        if self.buildings is None:
            return f"a city (generated, seed {self.seed}, density {self.density:g}; {rays})"
        n = f"{len(self.buildings)} building{'' if len(self.buildings) == 1 else 's'}"
        if self.file is not None:
            return f"a city from {Path(self.file).name} ({n}; {rays})"
        return f"a city of {n} ({rays})"

    def ray_directions(self) -> np.ndarray:
        """The rays (K, 3) as body-frame coefficients (forward, right, up) of unit vectors."""
        out = np.empty((len(self.rays), 3))
        for k, (az, el) in enumerate(self.rays):
            a, e = math.radians(az), math.radians(el)
            out[k] = (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))
        return out


def check_buildings(buildings, source: str = "buildings") -> None:
    """Raise ValueError (one line) for a building with a size not above 0, or two that overlap."""
    b = np.array(buildings, dtype=np.float64).reshape(-1, 5)
    if len(b) > MAX_BUILDINGS:
        raise ValueError(f"{source}: {len(b)} buildings, at most {MAX_BUILDINGS}")
    for col, name in ((2, "size_x_gu"), (3, "size_z_gu"), (4, "height_gu")):
        bad = np.flatnonzero(~(b[:, col] > 0))
        if bad.size:
            raise ValueError(f"{source}.{bad[0]}: {name} {b[bad[0], col]:g} is not above 0")
    x0, z0, x1, z1 = b[:, 0], b[:, 1], b[:, 0] + b[:, 2], b[:, 1] + b[:, 3]
    for i in range(len(b) - 1):  # interiors overlap; touching faces are allowed
        hit = np.flatnonzero((x0[i + 1 :] < x1[i]) & (x0[i] < x1[i + 1 :]) & (z0[i + 1 :] < z1[i]) & (z0[i] < z1[i + 1 :]))
        if hit.size:
            raise ValueError(f"{source}: buildings {i} and {i + 1 + hit[0]} overlap")


def check_in_box(b: np.ndarray, size_x_gu: float, size_y_gu: float, size_z_gu: float) -> None:
    """Raise ValueError (one line) for a building that does not stand inside the flight box."""
    out = np.flatnonzero((b[:, 0] < 0) | (b[:, 1] < 0) | (b[:, 0] + b[:, 2] > size_x_gu)
                         | (b[:, 1] + b[:, 3] > size_z_gu) | (b[:, 4] > size_y_gu))
    if out.size:
        x, z, sx, sz, h = b[out[0]]
        raise ValueError(f"city: building {out[0]} ([{x:g}, {z:g}, {sx:g}, {sz:g}, {h:g}]) is not inside the "
                         f"box ({size_x_gu:g} x {size_y_gu:g} x {size_z_gu:g}; docs/model.md §11)")


class _Layout(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)

    format: str
    name: str = ""
    description: str = ""
    buildings: list[tuple[float, float, float, float, float]]


def read_layout(name: str) -> tuple[Building, ...]:
    """The buildings of a layout file or of a shipped layout; any problem is one ValueError line."""
    if name in SHIPPED_LAYOUTS:
        return _shipped(name)
    from mav.shared.errors import MavError
    from mav.shared.files import MAX_LAYOUT_BYTES, read_user_file

    try:
        text = read_user_file(Path(name), max_bytes=MAX_LAYOUT_BYTES)
    except MavError as e:
        raise ValueError(f"city file {e}") from None
    return parse_layout(text, name)


@lru_cache(maxsize=4)
def _shipped(name: str) -> tuple[Building, ...]:
    text = resources.files("mav.shared").joinpath("data", "cities", f"{name}.json").read_text()
    return parse_layout(text, name)


def parse_layout(text: str, source: str) -> tuple[Building, ...]:
    """The buildings of a layout document (checked for sizes and overlaps; the box is checked with the world)."""
    from mav.shared.errors import MavError, validation_line
    from mav.shared.files import json_document

    try:
        json_document(text, f"city file {source}", "a city layout", LAYOUT_FORMAT)
    except MavError as e:
        raise ValueError(str(e)) from None
    try:
        lay = _Layout.model_validate_json(text)
    except ValidationError as e:
        raise ValueError(f"city file {source}: {validation_line(e)} (a building is "
                         f"[x_min_gu, z_min_gu, size_x_gu, size_z_gu, height_gu])") from None
    b = tuple(tuple(float(v) for v in row) for row in lay.buildings)
    if any(not math.isfinite(v) for row in b for v in row):
        raise ValueError(f"city file {source}: a building has a non-finite number")
    check_buildings(b, f"city file {source}: buildings")
    return b  # type: ignore[return-value]


def _blocks_along(size_gu: float, city: City) -> float:
    """Blocks that fit along one side of the box (a float: it may be astronomically large)."""
    if size_gu <= city.street_width_gu:
        return 0.0
    return (size_gu - city.street_width_gu) // (city.block_size_gu + city.street_width_gu)


def check_grid(city: City, size_x_gu: float, size_z_gu: float) -> tuple[int, int]:
    """The blocks (along X, along Z) of a generated city, counted without generating it; a grid
    whose lots could hold more than MAX_BUILDINGS buildings is a one-line ValueError (docs/model.md §11.1)."""
    nbx, nbz = _blocks_along(size_x_gu, city), _blocks_along(size_z_gu, city)
    lots = nbx * nbz * city.lots_per_side**2 if nbx and nbz else 0.0  # inf x 0 would be nan
    if lots > MAX_BUILDINGS:
        raise ValueError(
            f"city: a generated city of {nbx:.4g} x {nbz:.4g} blocks of {city.lots_per_side} x "
            f"{city.lots_per_side} lots could hold {lots:.4g} buildings, at most {MAX_BUILDINGS}: raise "
            f"block_size_gu or street_width_gu, or lower lots_per_side, world.size_x_gu or world.size_z_gu "
            f"(docs/model.md §11.1)")
    return int(nbx), int(nbz)


def generate_buildings(city: City, size_x_gu: float, size_z_gu: float) -> np.ndarray:
    """The buildings (B, 5) of a generated city (docs/model.md §11.1), a pure function of its fields.

    Blocks of ``block_size_gu`` with streets of ``street_width_gu`` between them, as many as fit
    along X and along Z, the grid centred in the box. Draws, block by block (X outer, Z inner): one
    uniform for the plaza; then per lot (row-major) one for whether it is built, two for the
    footprint, two for the position in the lot, one for the height.
    """
    nbx, nbz = check_grid(city, size_x_gu, size_z_gu)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence(city.seed, spawn_key=(11,))))
    pitch = city.block_size_gu + city.street_width_gu
    ox = (size_x_gu - nbx * pitch + city.street_width_gu) / 2
    oz = (size_z_gu - nbz * pitch + city.street_width_gu) / 2
    L = city.lots_per_side
    lot = city.block_size_gu / L
    out = []
    for i in range(nbx):
        for j in range(nbz):
            plaza = rng.random() < city.plaza_fraction
            u = rng.random((L * L, 6))
            if plaza:
                continue
            for k in range(L * L):
                if not u[k, 0] < city.density:
                    continue
                a, c = divmod(k, L)
                fmin, fmax = city.footprint_min, city.footprint_max
                sx = lot * (fmin + (fmax - fmin) * u[k, 1])
                sz = lot * (fmin + (fmax - fmin) * u[k, 2])
                x = ox + i * pitch + a * lot + (lot - sx) * u[k, 3]
                z = oz + j * pitch + c * lot + (lot - sz) * u[k, 4]
                h = city.height_min_gu + (city.height_max_gu - city.height_min_gu) * u[k, 5]
                out.append((x, z, sx, sz, h))
    return np.array(out, dtype=np.float64).reshape(-1, 5)


def box_distances(points: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (n, B) from each point (n, 3) to each building (B, 5), 0 inside or on one."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 1, 3)
    lo = np.stack([b[:, 0], np.zeros(len(b)), b[:, 1]], axis=1)[None]
    hi = np.stack([b[:, 0] + b[:, 2], b[:, 4], b[:, 1] + b[:, 3]], axis=1)[None]
    gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.sqrt((gap**2).sum(axis=2))


def clear_points(points: np.ndarray, b: np.ndarray, clearance: float, radius: float = 0.0) -> np.ndarray:
    """(n,) bool: a sphere of ``radius`` at each point (n, 3) touches no building and keeps
    ``clearance`` from each (radius 0: the point is outside every building)."""
    if len(b) == 0:
        return np.ones(len(points), dtype=bool)
    out = np.ones(len(points), dtype=bool)
    for s in range(0, len(points), 256):  # chunks: (256, B, 3) at a time
        d = box_distances(points[s : s + 256], b)
        out[s : s + 256] = ((d > radius) & (d >= radius + clearance)).all(axis=1)
    return out


def check_room(scenario) -> None:
    """Raise ValueError (one line) when the city leaves no room for starts or targets (docs/model.md §11)."""
    w, city = scenario.world, scenario.world.city
    b = w.buildings()
    if len(b) == 0:
        return
    size = np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu])
    rng = np.random.Generator(np.random.PCG64(12345))
    u = rng.random((4096, 3))
    starts = scenario.start_margin_gu + u * (size - 2 * scenario.start_margin_gu)
    if not clear_points(starts, b, city.start_clearance_gu).any():
        raise ValueError(f"the city leaves no room for starts: no point of the start region is "
                         f"start_clearance_gu {city.start_clearance_gu:g} from every building (docs/model.md §11)")
    pad = scenario.target_radius_gu + scenario.target_margin_gu
    targets = pad + u * (size - 2 * pad)
    if not clear_points(targets, b, city.target_clearance_gu, scenario.target_radius_gu).any():
        raise ValueError(f"the city leaves no room for targets: no target sphere keeps target_clearance_gu "
                         f"{city.target_clearance_gu:g} from every building (docs/model.md §11)")
