"""`mav transfer` (docs/model.md §13.7): a shipped static champion flown in both models on the same
epochs, the JSON and the CSV, the same results whatever --jobs, a run directory's validation set,
--aircraft, McNemar's exact test, and bad input as one line. Cost: the champion run (6 epochs, in
this process) about 4 s on a busy core, once per module; the two-worker run about 8 s (marked
slow: two interpreters start); the others 1 to 3 s (2 or 3 epochs) or well under a second (bad
input)"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.cli import app
from mav.shared.evaluate import evaluate_individual
from mav.shared.individual import load_individual
from mav.shared.stats import wilson_interval
from mav.transfer.compare import CSV_COLUMNS, KINEMATIC_ENDINGS, mcnemar_p
from mav.transfer.epoch import ENDINGS

SAVED = Path(__file__).resolve().parents[2] / "saved_individuals"
ARCH5 = SAVED / "static_arch5.json"
ARGS = [str(ARCH5), "--epochs", "6", "--seed", "1", "--json", "--quiet"]
runner = CliRunner()


def transfer(*args: str) -> dict:
    r = runner.invoke(app, ["transfer", *args])
    assert r.exit_code == 0, f"{r.output}\n{r.exception!r}"
    return json.loads(r.stdout)


@pytest.fixture(scope="module")
def one_job(tmp_path_factory):
    """The champion's 6 epochs with --jobs 1 (in this process): the JSON and the CSV rows."""
    out = tmp_path_factory.mktemp("transfer") / "epochs.csv"
    d = transfer(*ARGS, "--jobs", "1", "--csv", str(out))
    with open(out, newline="") as f:
        return d, list(csv.DictReader(f)), out.read_text()


def test_the_json_reports_both_models_paired(one_job):
    d, _, _ = one_job
    assert (d["scenario"], d["architecture"], d["epochs"], d["epoch_set"], d["seed"]) == ("static", 5, 6, "fresh", 1)
    assert d["six_dof_model"]["model"] == "mav_wing" and d["six_dof_model"]["cruise_mps"] == pytest.approx(10.0)
    for name, endings in (("kinematic", KINEMATIC_ENDINGS), ("six_dof", ENDINGS)):
        m = d[name]
        assert list(m["endings"]) == list(endings) and sum(m["endings"].values()) == 6
        assert m["successes"] == m["endings"]["success"]
        assert m["ci95"] == list(wilson_interval(m["successes"], 6))
        assert set(m["miss"]) == {"fired", "mean_gu", "median_gu", "max_gu", "mean_m", "median_m", "max_m",
                                     "fired_away", "fired_away_median_gu"}
        assert m["miss"]["fired"] == m["endings"]["success"] + m["endings"]["fired_away"]
        if m["successes"]:
            assert m["time_to_hit"]["steps"] > 0 and m["time_to_hit"]["s"] > 0
    assert d["six_dof"]["tracking_error_deg_s"] >= 0 and "tracking_error_deg_s" not in d["kinematic"]
    p = d["paired"]
    assert p["both"] + p["kinematic_only"] + p["six_dof_only"] + p["neither"] == 6
    assert p["both"] + p["kinematic_only"] == d["kinematic"]["successes"]
    assert p["both"] + p["six_dof_only"] == d["six_dof"]["successes"]
    assert p["mcnemar_p"] == mcnemar_p(p["kinematic_only"], p["six_dof_only"])
    assert d["timing"]["jobs"] == 1 and d["timing"]["six_dof_epochs_per_cpu_s"] > 0


def test_the_kinematic_side_is_what_mav_evaluate_measures(one_job):
    d, _, _ = one_job
    ev = evaluate_individual(load_individual(ARCH5), epochs=6, seed=1)
    assert d["kinematic"]["successes"] == ev.successes
    assert d["kinematic"]["endings"] == ev.endings


def test_the_csv_has_a_row_per_epoch_that_agrees_with_the_json(one_job):
    d, rows, _ = one_job
    assert list(rows[0]) == list(CSV_COLUMNS)
    assert [int(r["epoch"]) for r in rows] == list(range(6))
    assert sum(r["kinematic_ending"] == "success" for r in rows) == d["kinematic"]["successes"]
    assert sum(r["six_dof_ending"] == "success" for r in rows) == d["six_dof"]["successes"]
    for r in rows:
        assert r["six_dof_ending"] in ENDINGS and r["kinematic_ending"] in KINEMATIC_ENDINGS
        assert float(r["six_dof_time_s"]) == pytest.approx(0.2 * int(r["six_dof_steps"]), abs=0.01)
        assert math.isfinite(float(r["kinematic_d_end_gu"])) and math.isfinite(float(r["six_dof_d_end_gu"]))


@pytest.mark.slow
def test_two_workers_give_the_same_results_as_one(one_job, tmp_path):
    d1, _, csv1 = one_job
    out = tmp_path / "two.csv"
    d2 = transfer(*ARGS, "--jobs", "2", "--csv", str(out))
    assert d2.pop("timing")["jobs"] == 2
    assert d2 == {k: v for k, v in d1.items() if k != "timing"}
    assert out.read_text() == csv1


def test_mcnemars_exact_test():
    assert mcnemar_p(0, 0) == 1.0
    assert mcnemar_p(3, 3) == 1.0
    assert mcnemar_p(0, 5) == mcnemar_p(5, 0) == 2 / 32
    assert mcnemar_p(1, 9) == pytest.approx(2 * (1 + 10) / 1024)
    assert mcnemar_p(10, 30) == pytest.approx(0.002221, rel=1e-3)  # two-sided binomial, n 40, k 10
    assert mcnemar_p(600, 700) == pytest.approx(0.006016, rel=1e-3)  # past float's 2**1024 (normal approx. 0.00604)
    assert mcnemar_p(20_000, 20_000) == 1.0


def _one_line_error(args, *, contains: str) -> None:
    r = runner.invoke(app, ["transfer", *args])
    assert r.exit_code == 2, f"exit {r.exit_code}: {r.output}"
    lines = [ln for ln in r.output.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), r.output
    assert contains in lines[0], lines[0]


def test_a_city_is_refused_naming_what_is_flown():
    _one_line_error([str(SAVED / "city_arch5.json")], contains="flies the static, evasive and team scenarios without a city only")
    _one_line_error([str(SAVED / "city_arch5.json")], contains="in a city")


def test_the_evasive_target_flees_in_6dof_as_in_the_kernel():
    """evasive_third_arch5.json on 3 fresh epochs: the kinematic side mav evaluate's; in 6-DoF the
    target flees by the kernel's own rule from the epoch's own stream (measured on 8 epochs of seed
    1: 8 hits in each model, the 6-DoF ones 1 to 12 steps later)."""
    ev_file = SAVED / "evasive_third_arch5.json"
    d = transfer(str(ev_file), "--epochs", "3", "--seed", "1", "--json", "--quiet", "--jobs", "1")
    ev = evaluate_individual(load_individual(ev_file), epochs=3, seed=1)
    assert d["scenario"] == "evasive" and d["kinematic"]["successes"] == ev.successes == 3
    assert d["six_dof"]["successes"] == 3


def test_the_team_is_flown_four_aircraft_at_2_m_a_gu_its_outcomes_paired(tmp_path):
    """team_arch1.json on 2 fresh epochs: the epochs' outcomes (success, half success, fail) in both
    models, the kinematic ones mav evaluate's, each MAV's endings beside them; the team's 1 GU a
    step at mav_wing's 10 m/s (2 m a GU) by default; the CSV's endings are the outcomes."""
    team = SAVED / "team_arch1.json"
    out = tmp_path / "team.csv"
    d = transfer(str(team), "--epochs", "2", "--seed", "1", "--json", "--quiet", "--jobs", "1", "--csv", str(out))
    assert d["scenario"] == "team" and d["six_dof_model"]["gu_m"] == 2.0 and d["six_dof_model"]["cruise_mps"] == 10.0
    ev = evaluate_individual(load_individual(team), epochs=2, seed=1)
    assert d["kinematic"]["successes"] == ev.successes
    for side in ("kinematic", "six_dof"):
        assert set(d[side]["endings"]) == {"fail", "half_success", "success"}
        assert sum(d[side]["endings"].values()) == 2 and sum(d[side]["mav_endings"].values()) == 8
    assert d["kinematic"]["mav_endings"].get("success", 0) >= 2 * d["kinematic"]["successes"]
    with open(out, newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["six_dof_ending"] in ("fail", "half_success", "success") for r in rows] == [True, True]


@pytest.mark.parametrize(("option", "says"), [
    (["--gu-m", "nan"], "--gu-m must be a finite number"), (["--gu-m", "inf"], "--gu-m must be a finite number"),
    (["--gu-m", "-1"], "--gu-m: Input should be greater than 0"), (["--dt-s", "0"], "--dt-s"),
    (["--dt-s", "nan"], "--dt-s must be a finite number"), (["--dt-s", "20"], "--dt-s"),
    (["--gu-m", "100"], "1000 m/s"), (["--gu-m", "0.1"], "cannot trim at 1 m/s"),
    (["--jobs", "0"], "--jobs"), (["--epochs", "0"], "--epochs"), (["--seed", "-1"], "--seed"),
])
def test_impossible_options_are_one_line(option, says):
    _one_line_error([str(ARCH5), "--epochs", "2", *option], contains=says)


def test_a_missing_or_malformed_aircraft_file_is_one_line(tmp_path):
    _one_line_error([str(ARCH5), "--aircraft", str(tmp_path / "nowing.xml")], contains="no such file")
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "broken.xml").write_text("<fdm_config><metrics></fdm_config>")
    for where in (tmp_path / "broken", tmp_path / "broken" / "broken.xml"):
        _one_line_error([str(ARCH5), "--aircraft", str(where)], contains="not well-formed XML")
    (tmp_path / "loose.xml").write_text("<fdm_config/>")
    _one_line_error([str(ARCH5), "--aircraft", str(tmp_path / "loose.xml")], contains="<folder>/<name>/<name>.xml")


def test_a_wrong_genome_length_and_a_run_directory_without_a_champion_are_one_line(tmp_path):
    doc = json.loads(ARCH5.read_text())
    doc["genome"] = doc["genome"][:-1]
    short = tmp_path / "short.json"
    short.write_text(json.dumps(doc))
    _one_line_error([str(short)], contains="genome has 19 genes")
    (tmp_path / "run").mkdir()
    _one_line_error([str(tmp_path / "run")], contains="no champion.json")


def test_a_csv_path_that_cannot_be_written_is_refused_before_any_flight(tmp_path):
    _one_line_error([str(ARCH5), "--csv", str(tmp_path / "no" / "x.csv")], contains="does not exist")
    _one_line_error([str(ARCH5), "--csv", str(tmp_path)], contains="is a directory")


def test_without_a_terminal_it_prints_plain_progress_lines_and_a_table():
    r = runner.invoke(app, ["transfer", str(ARCH5), "--epochs", "2", "--seed", "1", "--jobs", "1"])
    assert r.exit_code == 0, r.output
    assert "epoch 2/2  hits: kinematic" in r.stderr
    for line in ("epochs: 2 (seed 1)", "success (95% CI)", "loss of control", "miss when fired",
                 "time to hit", "turn-rate error", "McNemar p"):
        assert line in r.stdout, r.stdout


def small_validation_set(tmp_path: Path, epochs: int = 3) -> Path:
    """A run directory whose champion is static_arch5 with a validation set of ``epochs``."""
    doc = json.loads(ARCH5.read_text())
    doc["experiment"]["validation_epochs"] = epochs
    doc.pop("validation", None)
    run = tmp_path / "run"
    run.mkdir()
    (run / "champion.json").write_text(json.dumps(doc))
    return run


def test_a_run_directory_is_flown_on_its_validation_set_as_mav_evaluate_measures_it(tmp_path):
    run = small_validation_set(tmp_path)
    d = transfer(str(run), "--json", "--quiet", "--jobs", "1")
    assert (d["epoch_set"], d["seed"], d["epochs"]) == ("validation", None, 3)
    assert d["file"] == str(run / "champion.json")
    ev = evaluate_individual(load_individual(run / "champion.json"))
    assert (d["kinematic"]["successes"], d["kinematic"]["endings"]) == (ev.successes, ev.endings)


@pytest.mark.slow  # 10-17 s: the c172p trimmed by JSBSim (test_fdm.py flies it through the aircraft field in the loop)
def test_aircraft_flies_the_jsbsim_model_it_names(tmp_path):
    """A copy of mav_wing under another name, given by its folder or its file, flies as mav_wing."""
    from importlib import resources

    src = Path(str(resources.files("mav.transfer") / "data" / "aircraft" / "mav_wing" / "mav_wing.xml"))
    (tmp_path / "ac" / "copy").mkdir(parents=True)
    (tmp_path / "ac" / "copy" / "copy.xml").write_text(src.read_text())
    run = small_validation_set(tmp_path, epochs=2)
    base = transfer(str(run), "--json", "--quiet", "--jobs", "1")
    for where in (tmp_path / "ac" / "copy", tmp_path / "ac" / "copy" / "copy.xml"):
        d = transfer(str(run), "--json", "--quiet", "--jobs", "1", "--aircraft", str(where))
        assert d["six_dof_model"]["model"] == "copy"
        assert d["six_dof_model"]["aircraft"] == str((tmp_path / "ac").resolve())
        assert d["six_dof"] == base["six_dof"] and d["paired"] == base["paired"]


def test_a_worker_answers_a_plan_it_cannot_fly_with_one_error_line(tmp_path):
    """The worker protocol (``python -m mav.transfer.worker``): a plan on stdin whose file is not an
    individual gets one JSON line ``{"error": ...}`` and exit status 2, nothing else on stdout."""
    import subprocess
    import sys

    from mav.transfer.compare import _worker_env

    plan = json.dumps({"file": str(tmp_path / "missing.json")})
    r = subprocess.run([sys.executable, "-m", "mav.transfer.worker"], input=plan + "\n", capture_output=True,
                       text=True, timeout=120, env=_worker_env())
    assert r.returncode == 2
    (line,) = r.stdout.splitlines()
    assert "missing.json" in json.loads(line)["error"]
