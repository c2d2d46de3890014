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

from mav.shared import compat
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


@lru_cache(maxsize=1)
def kind_fields() -> dict[str, tuple[str, ...]]:
    """kind -> the names of its config's fields (what mav.shared.compat's upgrades are handed)."""
    return {k: tuple(s.config.model_fields) for k, s in SCENARIOS.items()}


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
    """A format-1 scenario block (every field of every kind) as its kind's block
    (:func:`mav.shared.compat.scenario_from_v1` with this registry's kinds)."""
    return compat.scenario_from_v1(doc, kind_fields())


def without_default_readings(doc: Any) -> Any:
    """A scenario block without the readings at their defaults (docs/model.md §10.8):
    :func:`mav.shared.compat.scenario_without_default_readings` with this registry's readings."""
    return compat.scenario_without_default_readings(doc, {k: choices[0] for k, choices in READINGS.items()})


def reading_of(scenario: Scenario) -> dict[str, str]:
    """The scenario's readings that are not the defaults (docs/model.md §10.8), in field order."""
    return {k: getattr(scenario, k) for k, choices in READINGS.items() if getattr(scenario, k) != choices[0]}


scenario_v1 = compat.scenario_as_v1
"""A scenario block as format 1 stated it (:func:`mav.shared.compat.scenario_as_v1`)."""


__all__ = ["READINGS", "SCENARIOS", "SCENARIO_FIELDS", "SCENARIO_KINDS", "EvasiveScenario", "Scenario", "ScenarioConfig",
           "ScenarioSpec", "SingleMavScenario", "StaticScenario", "TeamScenario", "World", "error_loc", "field_owners",
           "foreign_fields", "kind_fields", "reading_of", "scenario_v1", "upgrade_scenario_v1",
           "without_default_readings"]
