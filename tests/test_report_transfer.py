"""`mav report`'s Transfer section (docs/model.md §13.7): each champion flown in the 6-DoF flight
model by mav transfer's own functions, cached in its run directory, tabled per architecture and
setting, and drawn.

The quick tests report on study directories made by hand from the shipped champions (a champion,
its configuration and a history of one row per generation: what `mav report` reads), flying 2
epochs each in this process; the slow one sweeps ``studies/transfer-quick.toml`` and reports on it.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from mav.cli import app
from mav.shared.config import Scenario
from mav.shared.errors import MavError
from mav.shared.individual import load_individual, save_individual
from mav.shared.rundir import CHAMPION, HISTORY, TRANSFER
from mav.shared.rundir.config import write_config
from mav.shared.rundir.history import columns, header, row_text
from mav.studies.report import build_report
from mav.studies.report_transfer import COLUMNS, RUN_COLUMNS, setting_of, task_of
from mav.studies.study import TransferSettings, load_study, parse_study

ROOT = Path(__file__).resolve().parents[1]
SAVED = ROOT / "saved_individuals"
STUDY = """name = "hand-made"
[experiment]
scenario = {{ kind = "static" }}
[[grid]]
architectures = [1, 5]
[transfer]
{transfer}
"""
QUICK = "epochs = 2\nseed = 1\njobs = 1"
RUNS = {"static-arch01-seed000": "static_arch1.json", "static-arch05-seed000": "static_arch5.json",
        "city-arch05-seed000": "city_arch5.json"}


def _run_from_champion(run: Path, champion: Path) -> None:
    """A finished run directory around a shipped champion: its configuration, the champion, and a
    history of one (made-up) row per generation."""
    ind = load_individual(champion)
    exp = ind.experiment
    run.mkdir(parents=True)
    write_config(run, exp)
    save_individual(ind, run / CHAMPION)
    cols = columns(exp)
    base = {c: 0 for c in cols} | {"best_fitness": 100.0, "mean_fitness": 50.0, "wall_time_s": 0.0,
                                   "optimizer": "ga", "validation_success_rate": None,
                                   "champion_success_rate": None}
    text = header(cols) + "".join(row_text(cols, {**base, "generation": g, "wall_time_s": 0.01 * (g + 1)})
                                  for g in range(exp.generations))
    (run / HISTORY).write_text(text)


def _study(folder: Path, transfer: str = QUICK) -> Path:
    for name, file in RUNS.items():
        _run_from_champion(folder / name, SAVED / file)
    (folder / "study.toml").write_text(STUDY.format(transfer=transfer))
    return folder


def _set_transfer(folder: Path, transfer: str) -> None:
    (folder / "study.toml").write_text(STUDY.format(transfer=transfer))


@pytest.fixture(scope="module")
def reported(tmp_path_factory) -> Path:
    """The hand-made study, reported once (its champions flown and cached)."""
    folder = _study(tmp_path_factory.mktemp("transfer") / "study")
    build_report(folder)
    return folder


@pytest.fixture()
def study_copy(reported, tmp_path) -> Path:
    """A copy of the reported study, caches included, for a test to change."""
    return Path(shutil.copytree(reported, tmp_path / "study"))


@pytest.fixture()
def flights(monkeypatch) -> list[str]:
    """mav transfer's ``transfer`` counted: the runs flown (the champion files' paths)."""
    from mav.transfer import compare

    flown: list[str] = []
    real = compare.transfer

    def counted(ind, plan, starts, **kw):
        flown.append(plan.file)
        return real(ind, plan, starts, **kw)

    monkeypatch.setattr(compare, "transfer", counted)
    return flown


def _csv(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def test_the_report_has_a_transfer_section_tables_and_a_figure(reported):
    """Per task, setting and architecture, and per run; the city (which mav transfer refuses) is
    a row that says so; the figure is a real PNG, listed in the report's files."""
    rep = reported / "report"
    md = (rep / "report.md").read_text()
    assert "## Transfer" in md and "### Transfer per run" in md and "pooled Wilson 95%" in md
    assert "![fig_transfer_static.png](fig_transfer_static.png)" in md
    rows = _csv(rep / "transfer.csv")
    assert list(rows[0]) == COLUMNS
    assert [(r["task"], r["setting"], r["architecture"], r["seeds"]) for r in rows] == [
        ("city", "default", "5", "1"), ("static", "default", "1", "1"), ("static", "default", "5", "1")]
    assert rows[0]["refused"].startswith("mav transfer flies the static, evasive and team scenarios without a city")
    assert rows[0]["kinematic_mean"] == ""
    for r in rows[1:]:
        assert r["refused"] == "" and r["epochs"] == "2"
        for m in ("kinematic", "six_dof"):
            assert float(r[f"{m}_ci_low"]) <= float(r[f"{m}_mean"]) <= float(r[f"{m}_ci_high"])
        assert float(r["ratio"]) == pytest.approx(float(r["six_dof_mean"]) / float(r["kinematic_mean"]))
    runs = _csv(rep / "transfer_runs.csv")
    assert list(runs[0]) == RUN_COLUMNS and [r["run"] for r in runs] == list(sorted(RUNS))
    assert "| city-arch05-seed000 | refused: mav transfer flies" in md
    assert (rep / "fig_transfer_static.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    listing = json.loads((rep / ".mav-report.json").read_text())["files"]
    assert {"transfer.md", "transfer.csv", "transfer_runs.csv", "fig_transfer_static.png"} <= set(listing)
    assert not (reported / "city-arch05-seed000" / TRANSFER).exists()  # nothing flown, nothing cached


def test_the_flight_is_mav_transfers_own(reported):
    """The cached result is what `mav transfer RUN --epochs 2 --seed 1 --json` prints, but its file
    and timings."""
    run = reported / "static-arch05-seed000"
    cached = json.loads((run / TRANSFER).read_text())["result"]
    r = CliRunner().invoke(app, ["transfer", str(run), "--epochs", "2", "--seed", "1", "--jobs", "1", "--json"])
    assert r.exit_code == 0, r.output
    own = json.loads(r.stdout.strip().splitlines()[-1])
    for d in (cached, own):
        d.pop("timing")
        d.pop("file", None)
    assert cached == own


def test_a_second_report_flies_nothing(study_copy, monkeypatch):
    """The caches are read: the flyer may fail, the report is the same."""
    from mav.transfer import compare

    before = (study_copy / "report" / "transfer.md").read_text()

    def fail(*a, **kw):
        raise AssertionError("flown again")

    monkeypatch.setattr(compare, "transfer", fail)
    build_report(study_copy)
    assert (study_copy / "report" / "transfer.md").read_text() == before


def test_a_changed_setting_or_champion_is_flown_again_and_the_workers_are_not_a_setting(study_copy, flights):
    _set_transfer(study_copy, "epochs = 2\nseed = 1\njobs = 2")  # the results do not depend on it
    build_report(study_copy)
    assert flights == []
    _set_transfer(study_copy, "epochs = 3\nseed = 1\njobs = 1")
    build_report(study_copy)
    assert len(flights) == 2  # both static runs; the city is refused before anything is flown
    assert {r["epochs"] for r in _csv(study_copy / "report" / "transfer_runs.csv")} == {"3", ""}
    champion = study_copy / "static-arch01-seed000" / CHAMPION
    ind = load_individual(champion)
    save_individual(ind.model_copy(update={"genome": [g * 1.01 for g in ind.genome]}), champion)
    build_report(study_copy)
    assert flights[2:] == [str(champion.resolve())]


@pytest.mark.parametrize("damage", [b"{\"format\": \"mav-report-tr", b"[]", b"\xff\xfe not text", "successes", "fifo"])
def test_a_malformed_cache_is_flown_again(study_copy, flights, damage):
    """A cache file that does not read back as mav wrote it is no cache: the run is flown and the
    file written again, never a crash or a hang."""
    cache = study_copy / "static-arch01-seed000" / TRANSFER
    if damage == "successes":  # well-formed JSON of this key, impossible counts
        doc = json.loads(cache.read_text())
        doc["result"]["six_dof"]["successes"] = 99
        cache.write_text(json.dumps(doc))
    elif damage == "fifo":  # read, it would wait for a writer for ever
        cache.unlink()
        os.mkfifo(cache)
    else:
        cache.write_bytes(damage)
    build_report(study_copy)
    assert len(flights) == 1
    assert json.loads(cache.read_text())["result"]["six_dof"]["successes"] <= 2


@pytest.mark.parametrize(("table", "message"), [
    ("epoch = 8", "[transfer] unknown field 'epoch' (it has epochs, seed, jobs)"),
    ("epochs = 0", "[transfer] epochs: Input should be greater than or equal to 1"),
    ("epochs = true", "[transfer] epochs: Input should be a valid integer"),
    ("seed = -1", "[transfer] seed: Input should be greater than or equal to 0"),
    ("jobs = 1.5", "[transfer] jobs: Input should be a valid integer"),
])
def test_a_bad_transfer_table_is_one_clear_line(table, message, tmp_path):
    text = STUDY.format(transfer=table)
    with pytest.raises(MavError) as e:
        parse_study(text, "s.toml")
    assert str(e.value) == f"s.toml: {message}"
    (tmp_path / "s.toml").write_text(text)
    r = CliRunner().invoke(app, ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--dry-run"])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and message in r.output, r.output


def test_the_transfer_table_defaults_and_a_study_without_one(tmp_path):
    assert parse_study(STUDY.format(transfer="")).transfer == TransferSettings(epochs=200, seed=1, jobs=None)
    assert parse_study(STUDY.format(transfer="").replace("[transfer]", "")).transfer is None
    with pytest.raises(MavError, match=r"\[transfer\] must be a table"):
        parse_study("transfer = 3\n" + STUDY.format(transfer="").replace("[transfer]", ""))


def test_a_damaged_transfer_table_in_the_study_directory_is_one_line(study_copy):
    _set_transfer(study_copy, "epochs = 'many'")
    with pytest.raises(MavError, match=r"study\.toml: \[transfer\] epochs: Input should be a valid integer$"):
        build_report(study_copy)


def test_the_quick_study_has_two_settings_of_two_architectures_and_two_seeds():
    study = load_study(ROOT / "studies" / "transfer-quick.toml")
    assert study.transfer == TransferSettings(epochs=8, seed=1)
    plan = study.plan(Path("out"))
    assert len(plan) == 8 and all(p.experiment is not None for p in plan)
    assert {p.experiment.scenario.perturbed for p in plan} == {False, True}


def _run(params: dict, scenario: Scenario, group: str = "static") -> SimpleNamespace:
    return SimpleNamespace(params={"grid": 1, "group": group, "scenario": scenario.kind, "architecture": 5,
                                   "seed": 0, **params}, exp=SimpleNamespace(scenario=scenario), group=group)


def test_a_runs_setting_is_its_axes_and_readings_and_its_task_the_grid():
    """The setting names a run's axes (and readings off their defaults, docs/model.md §10.8) as the
    Readings columns do; without any it is ``default``."""
    static = Scenario(kind="static")
    assert setting_of(_run({}, static)) == "default"
    assert setting_of(_run({"max_rotation_deg": 2.0}, static)) == "max_rotation_deg=2.0"
    assert setting_of(_run({}, Scenario(kind="static", yaw_axis="world"))) == "yaw_axis=world"
    evasive = Scenario(kind="evasive", target_speed_fraction=0.5)
    assert setting_of(_run({"target_speed_fraction": 0.5}, evasive)) == "target_speed_fraction=0.5"
    assert task_of(_run({}, static, group="perturbed")) == "perturbed"
    assert setting_of(_run({}, Scenario(kind="static", perturb_wind_gu_per_step=0.2))) == "perturbed"


@pytest.mark.slow  # a sweep of 8 runs and 64 epochs flown in 6-DoF: about a minute on 2 busy cores
def test_the_quick_study_sweeps_and_reports_its_transfer(tmp_path):
    from distributed import Client

    from mav.studies.sweep import local_cluster, run_study

    with local_cluster(1) as cl, Client(cl) as client:
        result = run_study(load_study(ROOT / "studies" / "transfer-quick.toml"), tmp_path, client)
    assert {r.status for r in result.records} == {"finished"}
    r = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert r.exit_code == 0, r.output
    rows = _csv(tmp_path / "report" / "transfer.csv")
    assert [(x["task"], x["setting"], x["architecture"], x["seeds"], x["epochs"]) for x in rows] == [
        ("perturbed", "perturbed", "3", "2", "8"), ("perturbed", "perturbed", "5", "2", "8"),
        ("static", "default", "3", "2", "8"), ("static", "default", "5", "2", "8")]
    for task in ("static", "perturbed"):
        assert (tmp_path / "report" / f"fig_transfer_{task}.png").read_bytes()[:4] == b"\x89PNG"
    assert len(list(tmp_path.glob(f"*/{TRANSFER}"))) == 8
