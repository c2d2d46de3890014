"""mav.shared.compat: each old run-directory format, one function, read as the current one."""

from __future__ import annotations

import ast
from pathlib import Path

from mav.shared import compat
from mav.shared.rundir.history import HISTORY_COLUMNS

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
