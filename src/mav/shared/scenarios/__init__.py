"""The scenarios (docs/model.md §6): one file per kind, and this registry.

A kind is one file (its config class, with its own defaults and fields, its docstring in
Gymnasium's env manner, and its :class:`ScenarioSpec`) and one line in ``SCENARIOS``. Everything
else that lists scenarios reads this registry: the ``--scenario`` choices, ``mav bench``'s cases,
``mav report``'s figures, the viewer's labels, the kernel's kind codes and the envs' input names.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Annotated, Any, Union

from pydantic import Discriminator, Tag

from mav.shared.scenarios import evasive, static, team
from mav.shared.scenarios.base import READINGS, Scenario, ScenarioSpec, SingleMavScenario, World
from mav.shared.scenarios.evasive import EvasiveScenario
from mav.shared.scenarios.static import StaticScenario
from mav.shared.scenarios.team import TeamScenario

SCENARIOS: dict[str, ScenarioSpec] = {spec.kind: spec for spec in (static.SPEC, evasive.SPEC, team.SPEC)}
"""kind -> its registry row, in the order people read them."""
SCENARIO_KINDS: tuple[str, ...] = tuple(SCENARIOS)

def _kind_of(value: Any) -> Any:
    """The union's tag: ``kind``, static when left out (every field has a default)."""
    kind = value.get("kind", "static") if isinstance(value, dict) else getattr(value, "kind", None)
    return kind if isinstance(kind, str) else None


ScenarioConfig = Annotated[
    Union[tuple(Annotated[spec.config, Tag(kind)] for kind, spec in SCENARIOS.items())],  # noqa: UP007
    Discriminator(_kind_of, custom_error_type="scenario_kind",
                  custom_error_message=f"unknown scenario kind: choose {', '.join(SCENARIOS)}"),
]
"""A scenario of any kind, chosen by ``kind`` (the type of ``Experiment.scenario``)."""

SCENARIO_FIELDS: tuple[str, ...] = tuple(dict.fromkeys(f for s in SCENARIOS.values() for f in s.config.model_fields))
"""Every field of some scenario kind, ``kind`` first."""

# The fields of format 1's single Scenario class that now belong to some kinds only, at their
# format-1 values for the kinds without them (a format-1 document states every field).
_V1_FIELDS: dict[str, Any] = {
    "target_speed_fraction": 0.2, "detection_radius_gu": 35.0, "detection_probability": 0.5, "team_size": 1,
    "damage_duration_steps": 200, "teammate_radius_gu": 60.0, "half_success_bonus": 50.0,
}


def spec_of(kind: str) -> ScenarioSpec:
    """The registry row of ``kind`` (KeyError naming the choices)."""
    try:
        return SCENARIOS[kind]
    except KeyError:
        raise KeyError(f"unknown scenario {kind!r}: choose {', '.join(SCENARIOS)}") from None


@lru_cache(maxsize=1)
def field_owners() -> dict[str, tuple[str, ...]]:
    """Fields that only some kinds have -> those kinds."""
    every = set.intersection(*(set(s.config.model_fields) for s in SCENARIOS.values()))
    return {f: tuple(k for k, s in SCENARIOS.items() if f in s.config.model_fields)
            for f in SCENARIO_FIELDS if f not in every}


def foreign_fields(kind: str, names) -> list[tuple[str, tuple[str, ...]]]:
    """The ``names`` that are fields of other kinds than ``kind``, each with the kinds that have it."""
    own = SCENARIOS[kind].config.model_fields if isinstance(kind, str) and kind in SCENARIOS else {}
    owners = field_owners()
    return [(n, owners[n]) for n in names if n in owners and n not in own]


def error_loc(loc: tuple) -> tuple:
    """A validation error's location without the union's kind tag (``scenario.team.x``: ``scenario.x``)."""
    return tuple(p for i, p in enumerate(loc) if not (i > 0 and loc[i - 1] == "scenario" and p in SCENARIOS))


def upgrade_scenario_v1(doc: Any) -> Any:
    """A format-1 scenario block (every field of every kind) as its kind's block.

    Fields the kind does not have are dropped when they hold format 1's value (what a format-1
    writer stated for them); any other value stays, so that validation names it.
    """
    if not isinstance(doc, dict):
        return doc
    kind = doc.get("kind", "static")
    if not isinstance(kind, str) or kind not in SCENARIOS:
        return doc
    own = SCENARIOS[kind].config.model_fields
    return {k: v for k, v in doc.items()
            if k in own or k not in _V1_FIELDS or isinstance(v, bool) or v != _V1_FIELDS[k]}


def without_default_readings(doc: Any) -> Any:
    """A scenario block without the reading fields (docs/model.md §10.8) that hold their defaults:
    the block as a mav before the readings wrote it (a config digest of either is the same)."""
    if not isinstance(doc, dict):
        return doc
    return {k: v for k, v in doc.items() if not (k in READINGS and v == READINGS[k][0])}


def reading_of(scenario: Scenario) -> dict[str, str]:
    """The scenario's readings that are not the defaults (docs/model.md §10.8), in field order."""
    return {k: getattr(scenario, k) for k, choices in READINGS.items() if getattr(scenario, k) != choices[0]}


def scenario_v1(doc: dict) -> dict:
    """A scenario block as format 1 stated it: the fields its kind lacks at their format-1 values."""
    return {**doc, **{k: v for k, v in _V1_FIELDS.items() if k not in doc}}


__all__ = ["READINGS", "SCENARIOS", "SCENARIO_FIELDS", "SCENARIO_KINDS", "EvasiveScenario", "Scenario", "ScenarioConfig",
           "ScenarioSpec", "SingleMavScenario", "StaticScenario", "TeamScenario", "World", "error_loc", "field_owners",
           "foreign_fields", "reading_of", "scenario_v1", "spec_of", "upgrade_scenario_v1",
           "without_default_readings"]
