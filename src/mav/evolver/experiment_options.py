"""Building an Experiment from a config file plus command-line overrides."""

from __future__ import annotations

import json
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from mav.shared import compat
from mav.shared.config import OPTIMIZERS, Architecture, Experiment
from mav.shared.errors import MavError, validation_line
from mav.shared.files import read_user_file
from mav.shared.scenarios import SCENARIOS, foreign_fields, upgrade_scenario_v1

OPTIMIZER_FIELDS: dict[str, list[str]] = {name: list(c.model_fields) for name, c in OPTIMIZERS.items()}
"""Optimiser name -> the fields of its settings."""


def resolve_city(city: Any, folder: Path | None, where: str = "scenario.world.city") -> Any:
    """A city table as the user wrote it, its layout ``file`` resolved against ``folder`` (the folder
    of the config or study file that names it; None: the working directory, for ``--city-file``)
    and stored absolute, so that ``config.json`` replays from anywhere (docs/model.md §11.1).

    A ``file`` beside ``buildings`` must hold those buildings (a resolved ``config.json`` given
    back as ``--config``); otherwise one of the two would be ignored, and that is an error.
    """
    if not isinstance(city, dict) or not isinstance(city.get("file"), str):
        return city
    from mav.shared.scenarios.city import SHIPPED_LAYOUTS, read_layout

    name = city["file"]
    if name not in SHIPPED_LAYOUTS:
        path = Path(name)
        city = {**city, "file": os.path.abspath(path if path.is_absolute() else (folder or Path.cwd()) / path)}
    given = city.get("buildings")
    if given is not None:
        try:
            same = _same_buildings(read_layout(city["file"]), given)
        except ValueError as e:
            raise MavError(f"{where}: file and buildings are both given, and {e}: name one or the other") from None
        if not same:
            raise MavError(f"{where}: file {name} and buildings are both given, and the file holds other "
                           f"buildings: name one or the other (docs/model.md §11.1)")
    return city


def _same_buildings(a: Any, b: Any) -> bool:
    try:
        return np.array_equal(np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    except (TypeError, ValueError):
        return False  # validation names what is wrong with the given buildings


def resolve_cities(doc: Any, folder: Path | None) -> Any:
    """An experiment table with the city of its scenario and of each stage resolved (:func:`resolve_city`)."""
    if not isinstance(doc, dict):
        return doc
    doc = dict(doc)

    def scenario(sc: Any, where: str) -> Any:
        world = sc.get("world") if isinstance(sc, dict) else None
        if not isinstance(world, dict) or "city" not in world:
            return sc
        return {**sc, "world": {**world, "city": resolve_city(world["city"], folder, f"{where}.world.city")}}

    if "scenario" in doc:
        doc["scenario"] = scenario(doc["scenario"], "scenario")
    if isinstance(doc.get("stages"), list):
        doc["stages"] = [{**st, "scenario": scenario(st["scenario"], f"stages.{i}.scenario")}
                         if isinstance(st, dict) and "scenario" in st else st for i, st in enumerate(doc["stages"])]
    return doc


def read_config_file(path: Path) -> dict[str, Any]:
    """A TOML (or JSON) experiment file as a dict, its layout files resolved against its folder."""
    text = read_user_file(path)
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise MavError(f"{path}: cannot parse ({e})") from None
    except RecursionError:
        raise MavError(f"{path}: nested too deeply to be an experiment") from None
    if not isinstance(data, dict):
        raise MavError(f"{path}: expected a table of experiment fields")
    try:
        return resolve_cities(data, Path(path).parent)
    except MavError as e:
        raise MavError(f"{path}: {e}") from None


def _only(owners: tuple[str, ...]) -> str:
    return " or ".join(owners)


def check_scenario_fields(data: dict[str, Any], given: dict[str, str] | None = None) -> None:
    """A one-line error for a scenario field (or an option in ``given``: field -> flag) of another kind.

    ``data`` is the experiment's fields before validation; the kinds' own fields are in the registry
    (``mav.shared.scenarios``).
    """
    sc = data.get("scenario", {})
    kind = sc.get("kind", "static") if isinstance(sc, dict) else getattr(sc, "kind", "static")
    if not isinstance(kind, str) or kind not in SCENARIOS:
        return  # validation names the kind
    for field, owners in foreign_fields(kind, list(given or {})):
        raise MavError(f"{(given or {})[field]} applies only to the {_only(owners)} scenario "
                       f"(this run is {kind}: add --scenario {owners[0]})")
    for field, owners in foreign_fields(kind, list(sc) if isinstance(sc, dict) else []):
        raise MavError(f"scenario.{field} applies only to the {_only(owners)} scenario (this run is {kind})")
    for i, stage in enumerate(data.get("stages") or []):
        over = stage.get("scenario", {}) if isinstance(stage, dict) else {}
        for field, owners in foreign_fields(kind, list(over) if isinstance(over, dict) else []):
            raise MavError(f"stages.{i}.scenario.{field} applies only to the {_only(owners)} scenario "
                           f"(this run is {kind})")


def build_experiment(base: dict[str, Any] | None = None, *, arch: int | None = None,
                     arch_factors: dict[str, Any] | None = None, scenario: dict[str, Any] | None = None,
                     ga: dict[str, Any] | None = None, optimizer: dict[str, Any] | None = None,
                     given: dict[str, str] | None = None, city: dict[str, Any] | None = None,
                     **top: Any) -> Experiment:
    """Merge ``base`` (a config file's fields) with overrides; None overrides are ignored.

    The steps, in order: the file's tables in today's form, the architecture, the scenario, the
    optimiser (``ga``'s settings, then ``optimizer``'s), the top-level fields, the city, then one
    strict validation (``generations = true`` or ``"1.5"`` for a number is an error). ``given``
    maps the fields set by command-line options to their flags, for the errors that say an option
    does not apply to the scenario or the optimiser.
    """
    data = _file_tables(base or {})
    _set_architecture(data, arch, _set(arch_factors))
    _merge_scenario(data, _set(scenario))
    ga_over = _set(ga)
    _merge_optimizer(data, ga_over and {"name": "ga", **ga_over}, given or {})
    _merge_optimizer(data, _set(optimizer), given or {})
    data.update(_set(top))
    _merge_city(data, _set(city))
    check_scenario_fields(data, given)
    try:
        return Experiment.model_validate(data, strict=True)
    except ValidationError as e:
        raise MavError(validation_line(e)) from None


def _set(options: dict[str, Any] | None) -> dict[str, Any]:
    """The options that were given (None: left out)."""
    return {k: v for k, v in (options or {}).items() if v is not None}


def _file_tables(base: dict[str, Any]) -> dict[str, Any]:
    """A config file's fields in today's form, their tables checked: a format-1 scenario block (an
    old config.json states every kind's fields), ``optimizer = "name"`` and mav 0.1's ``ga`` block
    (mav.shared.compat) become what they mean."""
    data = dict(base)
    if isinstance(data.get("scenario"), dict):
        data["scenario"] = upgrade_scenario_v1(data["scenario"])
    if isinstance(data.get("optimizer"), str):
        data["optimizer"] = {"name": data["optimizer"]}
    if "stages" in data and not (isinstance(data["stages"], list)
                                 and all(isinstance(st, dict) for st in data["stages"])):
        raise MavError("stages: expected a list of tables ([[stages]] in TOML)")
    for key in ("architecture", "scenario", "ga", "optimizer"):
        if key in data and not isinstance(data[key], dict):
            raise MavError(f"{key}: expected a table of fields, not {type(data[key]).__name__}")
    try:
        return compat.optimizer_from_ga_block(data)
    except ValueError as e:
        raise MavError(str(e)) from None


def _set_architecture(data: dict[str, Any], arch: int | None, factors: dict[str, Any]) -> None:
    """``--arch`` (a Table I number) replaces the architecture; its factor options then change it."""
    if arch is not None:
        try:
            data["architecture"] = Architecture.from_number(arch).model_dump()
        except ValueError as e:
            raise MavError(str(e)) from None
    if factors:
        data["architecture"] = {**data.get("architecture", Architecture.from_number(5).model_dump()), **factors}


def _merge_scenario(data: dict[str, Any], over: dict[str, Any]) -> None:
    """Scenario options over the file's block; another ``kind`` drops the values that were only the
    old kind's defaults, so that the new kind's apply."""
    if not over:
        return
    old = dict(data.get("scenario", {}))
    old_kind = old.get("kind", "static")
    if "kind" in over and over["kind"] != old_kind and isinstance(old_kind, str):
        was = SCENARIOS[old_kind].config.model_fields if old_kind in SCENARIOS else {}
        old = {k: v for k, v in old.items() if not (k in was and k != "kind" and was[k].default == v)}
    data["scenario"] = {**old, **over}


def _merge_optimizer(data: dict[str, Any], over: dict[str, Any], given: dict[str, str]) -> None:
    """Optimiser options over the file's table; another ``name`` starts from that optimiser's own
    defaults, and an option that is not a setting of the optimiser is an error naming its flag."""
    if not over:
        return
    old = dict(data.get("optimizer", {"name": Experiment().optimizer.name}))
    if "name" in over and over["name"] != old.get("name"):
        old = {"name": over["name"]}
    name = old.get("name")
    own = OPTIMIZER_FIELDS.get(name) if isinstance(name, str) else None  # None: validation names the problem
    extra = sorted(set(over) - set(own)) if own is not None else []
    if extra:
        flags = ", ".join(given.get(k, k) for k in extra)
        raise MavError(f"{flags}: not a setting of the {name} optimiser (its settings: {', '.join(own)})")
    data["optimizer"] = {**old, **over}


def _merge_city(data: dict[str, Any], over: dict[str, Any]) -> None:
    """``--city`` options: fields of scenario.world.city (docs/model.md §11); a new layout ``file``
    drops the old file's buildings."""
    if not over:
        return
    sc = dict(data.get("scenario", {}))
    world = dict(sc.get("world", {})) if isinstance(sc.get("world"), dict) else {}
    old_city = world.get("city") if isinstance(world.get("city"), dict) else {}
    if "file" in over:
        old_city = {k: v for k, v in old_city.items() if k != "buildings"}
    world["city"] = resolve_city({**old_city, **{k: v for k, v in over.items() if k != "on"}}, None)
    sc["world"] = world
    data["scenario"] = sc
