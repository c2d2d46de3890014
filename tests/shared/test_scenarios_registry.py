"""The scenario registry (docs/model.md §6): one file and one registry line per kind, per-kind
configs in a union on ``kind``, and everything that lists scenarios reads the registry."""

from __future__ import annotations

import importlib
import json

import pytest
from pydantic import ValidationError

from mav.evolver.experiment_options import build_experiment
from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.errors import MavError
from mav.shared.scenarios import (
    SCENARIO_FIELDS,
    SCENARIO_KINDS,
    SCENARIOS,
    EvasiveScenario,
    StaticScenario,
    TeamScenario,
    field_owners,
)

SECTIONS = ("## Description", "## Inputs", "## Outputs", "## Starting state", "## Episode end", "## Fitness",
            "## Version history")


def test_the_registry_lists_the_three_kinds_each_with_its_own_class_and_kernel_code():
    assert SCENARIO_KINDS == ("static", "evasive", "team")
    assert [s.config for s in SCENARIOS.values()] == [StaticScenario, EvasiveScenario, TeamScenario]
    for kind, spec in SCENARIOS.items():
        assert spec.kind == kind and spec.config.model_fields["kind"].default == kind
        assert spec.config.spec is spec
    assert K.KIND_CODES == {"static": K.KIND_STATIC, "evasive": K.KIND_EVASIVE, "team": K.KIND_TEAM}
    assert len(set(K.KIND_CODES.values())) == len(SCENARIOS)


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_each_scenario_file_has_a_gymnasium_style_docstring(kind):
    doc = importlib.import_module(f"mav.shared.scenarios.{kind}").__doc__
    positions = [doc.index(s) for s in SECTIONS]
    assert positions == sorted(positions), f"{kind}: sections out of order"


def test_scenario_builds_the_class_of_its_kind():
    sc = Scenario(kind="evasive", target_speed_fraction=0.2)
    assert type(sc) is EvasiveScenario and isinstance(sc, Scenario)
    assert type(Scenario()) is StaticScenario
    assert type(Scenario.model_validate({"kind": "team", "team_size": 3})) is TeamScenario
    assert Scenario.model_validate_json(sc.model_dump_json()) == sc


def test_each_kind_has_its_own_defaults():
    static, evasive, team = Scenario(), Scenario(kind="evasive"), Scenario(kind="team")
    assert (static.speed_gu_per_step, static.energy_steps, static.max_rotation_deg, static.team_size) == (2, 5000, 1, 1)
    assert (evasive.speed_gu_per_step, evasive.energy_steps, evasive.team_size) == (2, 5000, 1)
    assert (evasive.target_speed_fraction, evasive.detection_radius_gu, evasive.detection_probability) == (0.2, 35, 0.5)
    assert (team.speed_gu_per_step, team.energy_steps, team.max_rotation_deg, team.team_size) == (1, 15000, 3, 4)
    assert (team.damage_duration_steps, team.teammate_radius_gu, team.half_success_bonus) == (200, 60, 50)
    assert (static.n_inputs, evasive.n_inputs, team.n_inputs) == (4, 4, 6)
    assert (static.target_speed_gu_per_step, evasive.target_speed_gu_per_step) == (0.0, 0.4)


@pytest.mark.parametrize(("kind", "field", "owner"), [
    ("static", "target_speed_fraction", "evasive"), ("static", "team_size", "team"),
    ("evasive", "half_success_bonus", "team"), ("team", "detection_probability", "evasive"),
])
def test_a_field_of_another_kind_is_a_one_line_error(kind, field, owner):
    with pytest.raises(ValidationError, match=f"{field} applies only to the {owner} scenario"):
        Scenario(kind=kind, **{field: 3})
    with pytest.raises(MavError) as e:
        build_experiment({"scenario": {"kind": kind, field: 3}})
    assert "\n" not in str(e.value) and f"scenario.{field} applies only to the {owner}" in str(e.value)


def test_a_config_file_of_format_1_loads_its_foreign_fields_at_their_old_values_dropped():
    """An old run's config.json states every kind's fields; at format 1's values they are no error."""
    old = {"kind": "static", "target_speed_fraction": 0.2, "team_size": 1, "half_success_bonus": 50.0}
    assert build_experiment({"scenario": old}).scenario == Scenario()


@pytest.mark.parametrize("kind", SCENARIO_KINDS)
def test_an_experiment_holds_and_writes_the_fields_of_its_kind_only(kind):
    exp = Experiment(scenario={"kind": kind})
    doc = json.loads(exp.model_dump_json())["scenario"]
    # every field, but the readings and the perturbations at their defaults (docs/model.md §10.8, §14),
    # which files leave out
    config = SCENARIOS[kind].config
    assert list(doc) == [f for f in config.model_fields if f not in config.OMITTED_AT_DEFAULT]
    assert Experiment.model_validate_json(exp.model_dump_json()) == exp
    assert set(doc) <= set(SCENARIO_FIELDS)
    every = set.intersection(*(set(s.config.model_fields) for s in SCENARIOS.values()))
    assert set(field_owners()) == set(SCENARIO_FIELDS) - every
    assert field_owners()["perturb_wind_gu_per_step"] == ("static", "evasive")


def test_an_error_in_a_scenario_field_names_it_without_the_union_tag():
    with pytest.raises(MavError, match=r"^scenario\.energy_steps: "):
        build_experiment({"scenario": {"kind": "team", "energy_steps": -1}})
    with pytest.raises(MavError, match="unknown scenario kind: choose static, evasive, team"):
        build_experiment({"scenario": {"kind": "loop"}})


def test_cli_bench_envs_and_viewer_read_the_registry():
    from mav.envs.core import observation_names
    from mav.evolver.bench import EVOLVED
    from mav.evolver.cli import ScenarioChoice
    from mav.viewer.replay import input_names

    assert [c.value for c in ScenarioChoice] == list(SCENARIO_KINDS)
    assert list(EVOLVED) == list(SCENARIO_KINDS)
    arch = Architecture.from_number(1)
    for kind, spec in SCENARIOS.items():
        sc = Scenario(kind=kind)
        assert observation_names(sc, arch)[4:] == spec.extra_inputs
        assert input_names(Experiment(scenario=sc, architecture=arch))[4:] == list(spec.extra_inputs)
    assert [s.target_state for s in SCENARIOS.values()] == [None, "detected", "damaged"]


def test_a_stage_overrides_fields_of_its_kind_and_refuses_others():
    exp = build_experiment({"scenario": {"kind": "evasive", "target_speed_fraction": 1.0},
                            "stages": [{"generations": 5, "scenario": {"target_speed_fraction": 0.5}}]})
    assert type(exp.stage_experiment(0).scenario) is EvasiveScenario
    assert exp.stage_experiment(0).scenario.target_speed_fraction == 0.5
    with pytest.raises(MavError, match=r"stages\.0\.scenario\.team_size applies only to the team"):
        build_experiment({"stages": [{"generations": 5, "scenario": {"team_size": 2}}]})
