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
from mav.shared.errors import MavError, read_user_file, validation_line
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

    Validation is strict (``generations = true`` or ``"1.5"`` for a number is an error); ``given``
    maps the scenario fields set by command-line options to their flags, for the error that says an
    option does not apply to the scenario.
    """
    data: dict[str, Any] = dict(base or {})
    if isinstance(data.get("scenario"), dict):  # a format-1 block (an old config.json) states every kind's fields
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
        data = compat.optimizer_from_ga_block(data)  # mav 0.1's ga block: the paper's GA
    except ValueError as e:
        raise MavError(str(e)) from None
    try:
        if arch is not None:
            data["architecture"] = Architecture.from_number(arch).model_dump()
    except ValueError as e:
        raise MavError(str(e)) from None
    factors = {k: v for k, v in (arch_factors or {}).items() if v is not None}
    if factors:
        data["architecture"] = {**data.get("architecture", Architecture.from_number(5).model_dump()), **factors}
    ga_over = {k: v for k, v in (ga or {}).items() if v is not None}
    for key, over in (("scenario", scenario), ("optimizer", ga_over and {"name": "ga", **ga_over}),
                      ("optimizer", optimizer)):
        over = {k: v for k, v in (over or {}).items() if v is not None}
        if key == "optimizer" and over:
            old = dict(data.get("optimizer", {"name": Experiment().optimizer.name}))
            if "name" in over and over["name"] != old.get("name"):
                old = {"name": over["name"]}  # another optimiser: its own defaults
            extra = sorted(set(over) - set(OPTIMIZER_FIELDS.get(old["name"], over)))
            if extra and old["name"] in OPTIMIZER_FIELDS:
                flags = ", ".join((given or {}).get(k, k) for k in extra)
                raise MavError(f"{flags}: not a setting of the {old['name']} optimiser "
                               f"(its settings: {', '.join(OPTIMIZER_FIELDS[old['name']])})")
            data["optimizer"] = {**old, **over}
            continue
        if over:
            old = dict(data.get(key, {}))
            old_kind = old.get("kind", "static")
            if key == "scenario" and "kind" in over and over["kind"] != old_kind and isinstance(old_kind, str):
                # values that were only the old kind's defaults give way to the new kind's
                was = SCENARIOS[old_kind].config.model_fields if old_kind in SCENARIOS else {}
                old = {k: v for k, v in old.items() if not (k in was and k != "kind" and was[k].default == v)}
            data[key] = {**old, **over}
    data.update({k: v for k, v in top.items() if v is not None})
    city_over = {k: v for k, v in (city or {}).items() if v is not None}
    if city_over:  # --city options: fields of scenario.world.city (docs/model.md §11)
        sc = dict(data.get("scenario", {}))
        world = dict(sc.get("world", {})) if isinstance(sc.get("world"), dict) else {}
        old_city = world.get("city") if isinstance(world.get("city"), dict) else {}
        if "file" in city_over:
            old_city = {k: v for k, v in old_city.items() if k != "buildings"}  # the new file's, not the old
        world["city"] = resolve_city({**old_city, **{k: v for k, v in city_over.items() if k != "on"}}, None)
        sc["world"] = world
        data["scenario"] = sc
    check_scenario_fields(data, given)
    try:
        exp = Experiment.model_validate(data, strict=True)
    except ValidationError as e:
        raise MavError(validation_line(e)) from None
    return exp
