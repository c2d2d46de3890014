"""The individual file, format 2 (docs/model.md §9.2): the scenario block of its kind only; format 1
files load through the upgrader, the upgrade is byte-stable, the packaged copies equal their twins."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mav.shared.errors import MavError
from mav.shared.individual import VERSION, load_individual, parse_individual, upgrade_file
from mav.shared.scenarios import SCENARIOS, scenario_v1
from mav.shared.upgrade import main as upgrade_main

ROOT = Path(__file__).resolve().parents[2]
SAVED = sorted((ROOT / "saved_individuals").glob("*.json"))
PACKAGED = sorted((ROOT / "src" / "mav" / "shared" / "data").glob("*.json"))


def _v1(doc: dict) -> dict:
    """A format-2 document as a format-1 writer stated it: every kind's fields in one block."""
    exp = doc["experiment"]
    return {**doc, "version": 1, "experiment": {**exp, "scenario": scenario_v1(exp["scenario"])}}


def test_shipped_individuals_are_format_2_with_their_kinds_fields_only():
    assert VERSION == 2
    for path in SAVED + PACKAGED:
        doc = json.loads(path.read_text())
        assert doc["version"] == 2, path.name
        sc = doc["experiment"]["scenario"]
        config = SCENARIOS[sc["kind"]].config
        # written before the readings (docs/model.md §10.8) and the perturbations (§14), which a file
        # may leave out
        assert list(sc) == [f for f in config.model_fields if f not in config.OMITTED_AT_DEFAULT or f in sc], path.name


@pytest.mark.parametrize("packaged", PACKAGED, ids=lambda p: p.name)
def test_each_packaged_copy_equals_its_saved_individuals_twin(packaged):
    """evolved_<kind>_arch<N>.json is byte-for-byte a saved_individuals/<kind>..._arch<N>[_...].json."""
    kind, arch = packaged.stem.removeprefix("evolved_").split("_")
    named = [p for p in SAVED if p.stem.split("_")[0] == kind and arch in p.stem.split("_")]
    assert named, f"{packaged.name}: no saved_individuals/{kind}*_{arch}*.json"
    assert packaged.read_bytes() in [p.read_bytes() for p in named], \
        f"{packaged.name} differs from {', '.join(p.name for p in named)}"


@pytest.mark.parametrize("path", SAVED, ids=lambda p: p.name)
def test_a_format_1_file_loads_as_the_same_individual_and_upgrades_to_the_same_bytes(tmp_path, path):
    old = tmp_path / path.name
    old.write_text(json.dumps(_v1(json.loads(path.read_text())), indent=1) + "\n")
    assert load_individual(old) == load_individual(path)
    assert upgrade_file(old) is True
    assert old.read_bytes() == path.read_bytes()
    assert upgrade_file(old) is False  # byte-stable: a second upgrade changes nothing


def test_a_format_1_block_with_a_foreign_value_is_refused_in_one_line():
    doc = _v1(json.loads(SAVED[0].read_text()))
    kind = doc["experiment"]["scenario"]["kind"]
    field = "team_size" if kind != "team" else "detection_radius_gu"
    doc["experiment"]["scenario"][field] = 3
    with pytest.raises(MavError) as e:
        parse_individual(json.dumps(doc), "x.json")
    assert "\n" not in str(e.value) and f"{field} applies only to" in str(e.value)


@pytest.mark.parametrize("version", [0, 3, True, "2"])
def test_other_versions_are_refused_in_one_line(version):
    doc = {**json.loads(SAVED[0].read_text()), "version": version}
    with pytest.raises(MavError, match="is not supported"):
        parse_individual(json.dumps(doc), "x.json")


def test_the_upgrade_command_rewrites_files_and_says_what_it_did(tmp_path, capsys):
    old = tmp_path / "a.json"
    old.write_text(json.dumps(_v1(json.loads(PACKAGED[0].read_text()))))
    assert upgrade_main([str(old)]) == 0 and upgrade_main([str(old)]) == 0
    assert capsys.readouterr().out.splitlines() == [f"{old}: upgraded to format 2", f"{old}: already format 2"]
    (tmp_path / "b.json").write_text("{}")
    assert upgrade_main([str(tmp_path / "b.json")]) == 2
