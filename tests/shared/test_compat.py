"""mav.shared.compat: each old format read as today's, without touching its argument."""

from __future__ import annotations

import copy

import pytest

from mav.shared import compat
from mav.shared.config import Experiment
from mav.shared.scenarios import READINGS, kind_fields

KINDS = kind_fields()


@pytest.mark.parametrize("kind", ["static", "evasive", "team"])
def test_a_format_1_block_reads_as_its_kind_and_back(kind):
    """Format 1 stated every kind's fields; its kind's block keeps only its own (and the reverse
    restores exactly what format 1 wrote)."""
    block = Experiment.model_validate({"scenario": {"kind": kind}}).scenario.model_dump()
    old = compat.scenario_as_v1(block)
    assert set(old) >= set(compat.SCENARIO_V1_FIELDS)
    frozen = copy.deepcopy(old)
    assert compat.scenario_from_v1(old, KINDS) == block
    assert old == frozen  # the argument is left as it was


def test_a_format_1_value_that_is_not_format_1s_stays_for_validation_to_name():
    doc = {"kind": "static", "team_size": 3, "detection_radius_gu": 35.0}
    assert compat.scenario_from_v1(doc, KINDS) == {"kind": "static", "team_size": 3}
    assert compat.scenario_from_v1({"kind": "nope", "team_size": 1}, KINDS) == {"kind": "nope", "team_size": 1}
    assert compat.scenario_from_v1("x", KINDS) == "x"


def test_a_version_1_individual_reads_as_version_2():
    doc = {"version": 1, "genome": [0.0], "experiment": {"seed": 3, "scenario": compat.scenario_as_v1({"kind": "team"})}}
    new = compat.individual_from_v1(doc, KINDS)
    assert new["version"] == 2 and new["genome"] == [0.0] and new["experiment"]["seed"] == 3
    assert "detection_radius_gu" not in new["experiment"]["scenario"] and doc["version"] == 1


def test_mav_0_1s_ga_block_is_the_papers_ga_and_never_beside_an_optimizer():
    assert compat.optimizer_from_ga_block({"ga": {"population": 40}, "seed": 1}) == {
        "seed": 1, "optimizer": {"name": "ga", "population": 40}}
    assert compat.optimizer_from_ga_block({"seed": 1}) == {"seed": 1}
    with pytest.raises(ValueError, match="not in a separate ga block"):
        compat.optimizer_from_ga_block({"ga": {}, "optimizer": {"name": "ga"}})
    assert Experiment.model_validate({"ga": {"immigrants": 5}}).optimizer.name == "ga"


def test_default_readings_are_left_out_of_a_block_for_its_digest():
    defaults = {k: choices[0] for k, choices in READINGS.items()}
    block = {"kind": "static", **defaults}
    assert compat.scenario_without_default_readings(block, defaults) == {"kind": "static"}
    other = {k: choices[-1] for k, choices in READINGS.items()}
    assert compat.scenario_without_default_readings({"kind": "static", **other}, defaults) == {"kind": "static", **other}
