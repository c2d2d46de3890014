"""Building an Experiment from a config file plus command-line overrides."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from mav.shared.config import _SCENARIO_DEFAULTS, Architecture, Experiment
from mav.shared.errors import MavError, read_user_file


def validation_message(err: ValidationError) -> str:
    """The first problem of a pydantic error, as one line."""
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"])
    msg = e["msg"].removeprefix("Value error, ")
    return f"{where}: {msg}" if where else msg


def read_config_file(path: Path) -> dict[str, Any]:
    """A TOML (or JSON) experiment file as a dict."""
    text = read_user_file(path)
    try:
        data = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as e:
        raise MavError(f"{path}: cannot parse ({e})") from None
    if not isinstance(data, dict):
        raise MavError(f"{path}: expected a table of experiment fields")
    return data


def build_experiment(base: dict[str, Any] | None = None, *, arch: int | None = None,
                     arch_factors: dict[str, Any] | None = None, scenario: dict[str, Any] | None = None,
                     ga: dict[str, Any] | None = None, **top: Any) -> Experiment:
    """Merge ``base`` (a config file's fields) with overrides; None values are ignored."""
    data: dict[str, Any] = dict(base or {})
    try:
        if arch is not None:
            data["architecture"] = Architecture.from_number(arch).model_dump()
    except ValueError as e:
        raise MavError(str(e)) from None
    factors = {k: v for k, v in (arch_factors or {}).items() if v is not None}
    if factors:
        data["architecture"] = {**data.get("architecture", Architecture.from_number(5).model_dump()), **factors}
    for key, over in (("scenario", scenario), ("ga", ga)):
        over = {k: v for k, v in (over or {}).items() if v is not None}
        if over:
            old = dict(data.get(key, {}))
            if key == "scenario" and "kind" in over and over["kind"] != old.get("kind", "static"):
                # values that were only the old kind's defaults give way to the new kind's
                was = _SCENARIO_DEFAULTS.get(old.get("kind", "static"), {})
                old = {k: v for k, v in old.items() if not (k in was and was[k] == v)}
            data[key] = {**old, **over}
    data.update({k: v for k, v in top.items() if v is not None})
    try:
        return Experiment.model_validate(data)
    except ValidationError as e:
        raise MavError(validation_message(e)) from None
