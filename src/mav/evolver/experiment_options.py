"""Building an Experiment from a config file plus command-line overrides."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mav.shared.config import (
    _SCENARIO_DEFAULTS,
    CMAES,
    GA,
    Architecture,
    Experiment,
    OpenAIES,
    Scenario,
)
from mav.shared.errors import MavError, loc_part, read_user_file

OPTIMIZER_FIELDS: dict[str, list[str]] = {c().name: list(c.model_fields) for c in (GA, CMAES, OpenAIES)}
"""Optimiser name -> the fields of its settings."""


def validation_message(err: ValidationError) -> str:
    """The first problem of a pydantic error, as one line."""
    e = err.errors()[0]
    where = ".".join(loc_part(p) for p in e["loc"])
    msg = " ".join(e["msg"].removeprefix("Value error, ").split())
    return f"{where}: {msg}" if where else msg


def read_config_file(path: Path) -> dict[str, Any]:
    """A TOML (or JSON) experiment file as a dict."""
    text = read_user_file(path)
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise MavError(f"{path}: cannot parse ({e})") from None
    except RecursionError:
        raise MavError(f"{path}: nested too deeply to be an experiment") from None
    if not isinstance(data, dict):
        raise MavError(f"{path}: expected a table of experiment fields")
    return data


# Scenario fields that mean something in one scenario only (SPEC 6.2, 6.3).
SCENARIO_ONLY: dict[str, str] = {
    "target_speed_fraction": "evasive", "detection_radius_gu": "evasive", "detection_probability": "evasive",
    "damage_duration_steps": "team", "teammate_radius_gu": "team", "half_success_bonus": "team",
}


def check_scenario_fields(exp: Experiment, given: dict[str, str] | None = None) -> None:
    """A one-line error for a field (or an option in ``given``: field -> flag) that the scenario ignores.

    An option given on the command line is an error whatever its value; a field of a file only when
    it differs from its default (a resolved configuration states every field).
    """
    kind = exp.scenario.kind
    for field, flag in (given or {}).items():
        only = SCENARIO_ONLY.get(field)
        if only is not None and only != kind:
            raise MavError(f"{flag} applies only to the {only} scenario (this run is {kind}: add --scenario {only})")
    defaults = Scenario(kind=kind)
    for field, only in SCENARIO_ONLY.items():
        if only != kind and getattr(exp.scenario, field) != getattr(defaults, field):
            raise MavError(f"scenario.{field} applies only to the {only} scenario (this run is {kind})")
    for i, stage in enumerate(exp.stages):
        for field in stage.scenario:
            only = SCENARIO_ONLY.get(field)
            if only is not None and only != kind:
                raise MavError(f"stages.{i}.scenario.{field} applies only to the {only} scenario (this run is {kind})")


def build_experiment(base: dict[str, Any] | None = None, *, arch: int | None = None,
                     arch_factors: dict[str, Any] | None = None, scenario: dict[str, Any] | None = None,
                     ga: dict[str, Any] | None = None, optimizer: dict[str, Any] | None = None,
                     given: dict[str, str] | None = None, **top: Any) -> Experiment:
    """Merge ``base`` (a config file's fields) with overrides; None overrides are ignored.

    Validation is strict (``generations = true`` or ``"1.5"`` for a number is an error); ``given``
    maps the scenario fields set by command-line options to their flags, for the error that says an
    option does not apply to the scenario.
    """
    data: dict[str, Any] = dict(base or {})
    if isinstance(data.get("optimizer"), str):
        data["optimizer"] = {"name": data["optimizer"]}
    if "stages" in data and not (isinstance(data["stages"], list)
                                 and all(isinstance(st, dict) for st in data["stages"])):
        raise MavError("stages: expected a list of tables ([[stages]] in TOML)")
    for key in ("architecture", "scenario", "ga", "optimizer"):
        if key in data and not isinstance(data[key], dict):
            raise MavError(f"{key}: expected a table of fields, not {type(data[key]).__name__}")
    if "ga" in data:  # the form of mav 0.1: a ga block means the paper's GA
        if "optimizer" in data:
            raise MavError('give the GA\'s settings inside optimizer (optimizer = {name = "ga", ...}), '
                           'not in a separate ga block')
        data["optimizer"] = {"name": "ga", **data.pop("ga")}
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
                was = _SCENARIO_DEFAULTS.get(old_kind, {})
                old = {k: v for k, v in old.items() if not (k in was and was[k] == v)}
            data[key] = {**old, **over}
    data.update({k: v for k, v in top.items() if v is not None})
    try:
        exp = Experiment.model_validate(data, strict=True)
    except ValidationError as e:
        raise MavError(validation_message(e)) from None
    check_scenario_fields(exp, given)
    return exp
