"""`mav report`'s Readings table: which reading (docs/model.md §10.8) upholds which claims."""

from __future__ import annotations

import csv
import io
import re
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mav.evolver.run import evolve
from mav.shared.config import Scenario
from mav.studies.claims import (
    ALPHA,
    DEFAULT_READING,
    RunRecord,
    claims_csv,
    default_claims,
    evaluate_claims,
    permutation_test,
    reading_label,
    reading_study,
    readings_csv,
    readings_markdown,
    record_of,
)
from mav.studies.report import build_report
from mav.studies.sweep import load_study, run_study

ROOT = Path(__file__).resolve().parents[2]
CLAIMS = {c.id: c for c in default_claims()}
ROLL = [CLAIMS["static.roll_hurts"], CLAIMS["static.hidden_helps_without_memory"]]


def _runs(values: dict[int, float], reading: str, variant: str, *, seeds: int = 6, seed: int = 0,
          optimizer: str = "ga") -> list[RunRecord]:
    rng = np.random.default_rng(seed)
    return [RunRecord("static", a, s, float(np.clip(v + rng.uniform(-0.02, 0.02), 0, 1)), None, optimizer,
                      variant, reading)
            for a, v in values.items() for s in range(seeds)]


# Roll hurts (5, 6, 11, 12 below 3, 4, 9, 10) and the hidden layer helps (7-12 above 1-6, but 11 vs 5)
UPHOLDS = {1: 0.3, 2: 0.3, 3: 0.5, 4: 0.5, 5: 0.2, 6: 0.2, 7: 0.6, 8: 0.6, 9: 0.8, 10: 0.8, 11: 0.4, 12: 0.4}
# roll does not hurt (5 = 3), and 9, 10 below 3, 4
CONTRADICTS = {1: 0.3, 2: 0.3, 3: 0.6, 4: 0.6, 5: 0.6, 6: 0.6, 7: 0.6, 8: 0.6, 9: 0.3, 10: 0.3, 11: 0.6, 12: 0.6}


def _study() -> list[RunRecord]:
    return (_runs(CONTRADICTS, DEFAULT_READING, "group=static")
            + _runs(UPHOLDS, "roll_coupling=shared_limit", "group=static roll_coupling=shared_limit", seed=1))


def test_each_reading_gets_its_own_verdicts():
    results = evaluate_claims(ROLL, _study())
    got = {(r.reading, r.claim.id): r.verdict for r in results}
    assert got == {("default", "static.roll_hurts"): "fails",
                   ("default", "static.hidden_helps_without_memory"): "fails",
                   ("roll_coupling=shared_limit", "static.roll_hurts"): "holds",
                   ("roll_coupling=shared_limit", "static.hidden_helps_without_memory"): "holds"}
    assert reading_study(results) and not reading_study([r for r in results if r.reading == "default"])
    rows = list(csv.DictReader(io.StringIO(claims_csv(results))))
    assert {r["reading"] for r in rows} == {"default", "roll_coupling=shared_limit"}


def test_readings_table_has_a_column_per_reading_default_first_and_counts_the_claims_held():
    md = readings_markdown(evaluate_claims(ROLL, _study()))
    lines = md.splitlines()
    assert lines[0] == "## Readings"
    header = next(x for x in lines if x.startswith("| claim |"))
    assert header == "| claim | default | roll_coupling=shared_limit |"
    roll = next(x for x in lines if x.startswith("| static.roll_hurts |"))
    cells = [c.strip() for c in roll.strip("|").split("|")]
    assert cells[1].startswith("fails ") and cells[2].startswith("**holds** ")
    assert re.fullmatch(r"\*\*holds\*\* \d+\.\d% / \d+\.\d%", cells[2]), cells[2]
    assert lines[lines.index(roll) + 1].startswith("| static.hidden_helps_without_memory |")
    count = next(x for x in lines if x.startswith("| **claims held** |"))
    assert count == "| **claims held** | 0 hold, 2 fail of 2 | 2 hold, 0 fail of 2 |"


def test_readings_csv_pivots_the_verdicts():
    rows = list(csv.reader(io.StringIO(readings_csv(evaluate_claims(ROLL, _study())))))
    assert rows[0] == ["optimizer", "claim", "statement", "default", "roll_coupling=shared_limit"]
    assert rows[1][:2] == ["ga", "static.roll_hurts"] and rows[1][3:] == ["fails", "holds"]


def test_readings_are_given_per_optimizer():
    runs = _study() + _runs(UPHOLDS, DEFAULT_READING, "group=static", optimizer="cma-es", seed=2)
    md = readings_markdown(evaluate_claims(ROLL, runs))
    assert "### Optimizer cma-es" in md and "### Optimizer ga" in md
    cma = md[md.index("### Optimizer cma-es"):md.index("### Optimizer ga")]
    assert "| claim | default |\n" in cma  # cma-es ran the default reading only
    rows = list(csv.reader(io.StringIO(readings_csv(evaluate_claims(ROLL, runs)))))
    assert rows[0][3:] == ["default", "roll_coupling=shared_limit"]
    assert [r[3:] for r in rows[1:] if r[0] == "cma-es"] == [["holds", ""], ["holds", ""]]


def test_two_groups_of_one_reading_are_told_apart_by_their_variant():
    runs = (_runs(UPHOLDS, DEFAULT_READING, "group=a") + _runs(CONTRADICTS, DEFAULT_READING, "group=b", seed=3)
            + _runs(UPHOLDS, "yaw_axis=world", "group=a yaw_axis=world", seed=4))
    header = next(x for x in readings_markdown(evaluate_claims(ROLL, runs)).splitlines() if x.startswith("| claim"))
    assert header == "| claim | default (group=a) | default (group=b) | yaw_axis=world |"


def test_reading_label_reads_the_scenario_and_a_generations_axis():
    assert reading_label({}, Scenario()) == "default"
    assert reading_label({"generations": 3000}, Scenario()) == "generations=3000"
    sc = Scenario(yaw_axis="world", angle_scale="degrees")
    assert reading_label({}, sc) == "yaw_axis=world angle_scale=degrees"
    assert reading_label({}, SimpleNamespace(kind="static")) == "default"  # an object without the fields


def test_record_of_gives_a_reading_fixed_for_a_grid_its_own_group():
    def run(params, sc):
        return SimpleNamespace(params=params, exp=SimpleNamespace(seed=0, scenario=sc, optimizer=None),
                               success=0.5, arch=5)

    on_axis = record_of(run({"group": "static", "architecture": 5, "seed": 0, "scenario": "static",
                             "discrete_roll": "levels5"}, Scenario(discrete_roll="levels5")))
    fixed = record_of(run({"group": "lv", "architecture": 5, "seed": 0, "scenario": "static"},
                          Scenario(discrete_roll="levels5")))
    plain = record_of(run({"group": "static", "architecture": 5, "seed": 0, "scenario": "static"}, Scenario()))
    assert on_axis.reading == fixed.reading == "discrete_roll=levels5" and plain.reading == "default"
    assert on_axis.variant == "discrete_roll=levels5 group=static"
    assert fixed.variant == "discrete_roll=levels5 group=lv" and plain.variant == "group=static"


# ----------------------------------------------------------------------------- the shipped studies


def test_the_readings_study_changes_one_field_at_a_time_over_archs_1_to_12():
    study = load_study(ROOT / "studies" / "readings.toml")
    plan = study.plan("/nonexistent/readings")
    assert all(p.error is None for p in plan)
    by: dict[str, set] = {}
    for p in plan:
        exp = p.experiment
        label = reading_label(p.params, exp.scenario)
        assert label == "default" or " " not in label  # one field changed at a time
        by.setdefault(label, set()).add((p.params["architecture"], p.params["seed"]))
        assert exp.optimizer.name == "ga" and exp.generations == (3000 if "generations" in label else 1000)
    alternatives = {f"{k}={v}" for k, v in [
        ("roll_coupling", "shared_limit"), ("rotation_order", "roll_pitch_yaw"), ("rotation_order", "pitch_yaw_roll"),
        ("yaw_axis", "world"), ("discrete_roll", "levels5"), ("angle_scale", "radians"), ("angle_scale", "degrees"),
        ("distance_scale", "gu"), ("distance_scale", "target_radius"), ("generations", 3000)]}
    assert set(by) == {"default"} | alternatives
    assert all(cells == {(a, s) for a in range(1, 13) for s in range(5)} for cells in by.values())
    # its seeds can decide a pairs claim: one pair, clearly apart, tests below alpha (3 seeds cannot)
    rng = np.random.default_rng(0)
    for n, decides in ((5, True), (3, False)):
        t = permutation_test([0.1 + 0.01 * np.arange(n)], [0.9 + 0.01 * np.arange(n)], rng=rng)
        assert (t.p < ALPHA) is decides


@pytest.fixture(scope="module")
def quick_study(tmp_path_factory):
    """studies/readings-quick.toml swept without Dask (each run evolved, then the sweep records them),
    on a tenth of its generations (4, and 8 for its generations axis): the 66 runs and their 11
    readings are the study's, and no shipped file holds a swept study."""
    text = (ROOT / "studies" / "readings-quick.toml").read_text()
    text, n = re.subn(r"^generations = 40$", "generations = 4", text, flags=re.M)
    text, m = re.subn(r"^generations = \[80\]$", "generations = [8]", text, flags=re.M)
    assert (n, m) == (1, 1), "the shipped study's budget changed: shrink it here too"
    out = tmp_path_factory.mktemp("rq") / "readings-quick"
    (out.parent / "readings-quick.toml").write_text(text)
    study = load_study(out.parent / "readings-quick.toml")
    t0 = time.perf_counter()
    for p in study.plan(out):
        assert p.error is None, p.error
        evolve(p.experiment, p.run_dir)
    result = run_study(study, out, None)
    assert {r.status for r in result.records} == {"finished"}
    return out, time.perf_counter() - t0


@pytest.mark.slow
def test_readings_quick_sweeps_and_reports_a_column_per_reading(quick_study):
    out, _ = quick_study
    rep = build_report(out)
    assert {"readings.md", "readings.csv", "claims.csv"} <= set(rep.files)
    md = (out / "report" / "report.md").read_text()
    assert "## Readings" in md and "## Claims" in md and md.index("## Readings") < md.index("## Claims")
    header = next(x for x in md.splitlines() if x.startswith("| claim | default |"))
    cols = [c.strip() for c in header.strip("|").split("|")][1:]
    assert len(cols) == 11 and cols[0] == "default" and "generations=8" in cols and "yaw_axis=world" in cols
    rows = list(csv.reader((out / "report" / "readings.csv").open()))
    assert rows[0][3:] == cols
    verdicts = {v for r in rows[1:] for v in r[3:]}
    assert verdicts <= {"holds", "fails", "undecided", "untested"}
    # archs 3, 5, 6 only: the roll claim needs 4, 9-12 too; the table lists it below, not as a row
    assert next(r for r in rows if r[1] == "static.roll_hurts")[3:] == ["untested"] * 11
    readings = md[md.index("## Readings"):md.index("## Claims")]
    assert "| static.roll_hurts |" not in readings and "static.roll_hurts" in readings.split("Untested in every")[1]
    assert "| static.discrete_beats_continuous |" in readings
