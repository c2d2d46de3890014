"""mav.shared.compat: each old format (the experiment's, the individual's, the run directory's) read as today's, one function each."""

from __future__ import annotations

import ast
import copy
from pathlib import Path

import pytest

from mav.shared import compat
from mav.shared.config import Experiment
from mav.shared.rundir.history import HISTORY_COLUMNS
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


COMPAT = Path(compat.__file__)


def test_compat_is_a_leaf_module():
    """It imports nothing of mav, so the config, the individual file and the run directory can all call it."""
    tree = ast.parse(COMPAT.read_text(encoding="utf-8"))
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [n for n in names if n == "mav" or n.startswith("mav.")], names


def test_the_old_history_gains_the_optimizer_and_stage_columns():
    lines = [",".join(compat.OLD_HISTORY_COLUMNS) + "\n", "0,1.5,1,0,2,0.5,1,0.5,0.25,0.25,100,0.100\r\n"]
    up = compat.history_without_optimizer_stage(lines, "ga")
    assert up == [",".join(HISTORY_COLUMNS) + "\n", "0,1.5,1,0,2,0.5,1,0.5,0.25,0.25,100,0.100,ga,0\n"]


def test_checkpoint_v1_keeps_its_champion_generation():
    doc = {"format": "mav-checkpoint", "version": 1, "generation": 4, "population": [[0.0]], "champion_generation": 2}
    assert compat.checkpoint_v1(doc) == {**doc, "version": 2}


def test_checkpoint_v2_makes_the_population_the_gas_state():
    doc = {"version": 2, "generation": 4, "population": [[0.5, 1.0]], "champion": {}}
    assert compat.checkpoint_v2(doc) == {"version": 3, "generation": 4, "champion": {},
                                         "optimizer": {"name": "ga", "state": {"generation": 4,
                                                                               "population": [[0.5, 1.0]]}}}
    assert "population" not in compat.checkpoint_v2({"version": 2, "generation": 4})["optimizer"]["state"]


def test_checkpoint_v3_flew_stage_0_and_v4_has_no_digest_of_its_own():
    v4 = compat.checkpoint_v3({"version": 3, "generation": 4})
    assert v4 == {"version": 4, "generation": 4,
                  "stage": {"index": 0, "held": 0, "start_generation": 0, "starts": [0]}}
    assert compat.checkpoint_v4(v4) == {**v4, "version": 5} and "sha256" not in compat.checkpoint_v4(v4)


def test_every_old_checkpoint_version_has_its_upgrade():
    from mav.shared.rundir import checkpoint

    assert sorted(checkpoint._UPGRADES) == list(range(1, checkpoint.CHECKPOINT_VERSION))
