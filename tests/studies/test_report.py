"""A tiny study end to end on a LocalCluster, then `mav report` on it."""

from __future__ import annotations

import csv
import json
import shutil

import numpy as np
import pytest
from distributed import Client
from typer.testing import CliRunner

from mav.cli import app
from mav.shared.errors import MavError
from mav.studies.report import TABLE_COLUMNS, build_report
from mav.studies.sweep import load_manifest, local_cluster, parse_study, run_study

TINY = """
name = "tiny"
[experiment]
generations = 20
validation_epochs = 20
validate_every = 10
[[grid]]
architectures = [1, 5]
seeds = 2
[[grid]]
name = "evasive"
architectures = [5]
generations = 10
scenario = { kind = "evasive", target_speed_fraction = [0.2, 0.5] }
[[grid]]
name = "team"
architectures = [5]
generations = 10
scenario = { kind = "team" }
[[grid]]
name = "broken"
architectures = [5]
generations = 10
ga = { population = [30, 31] }
"""


@pytest.fixture(scope="module")
def study_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    updates = []
    with local_cluster(2) as cl, Client(cl) as client:
        result = run_study(parse_study(TINY), out, client, on_update=updates.append)
    assert updates, "the live display got no updates"
    assert result.session["warm_up_s"] > 0  # one worker loaded the kernel before the runs
    return out, result


def test_tiny_study_runs_every_combination_and_isolates_the_bad_one(study_dir):
    out, result = study_dir
    status = {r.name: r.status for r in result.records}
    assert len(status) == 4 + 2 + 1 + 2
    assert status.pop("broken-pop31-arch05-seed000") == "failed"
    assert set(status.values()) == {"finished"}
    doc = load_manifest(out)
    assert doc["counts"] == {"pending": 0, "running": 0, "finished": 8, "interrupted": 0, "failed": 1}
    bad = next(r for r in doc["runs"] if r["status"] == "failed")
    assert "population is 31" in bad["error"]
    for r in doc["runs"]:
        if r["status"] == "finished":
            assert (out / r["name"] / "champion.json").exists()
            assert 0 <= r["champion_success_rate"] <= 1
    assert (out / "study.toml").read_text() == TINY
    json.loads((out / "study.json").read_text())  # valid JSON, nothing else written


@pytest.fixture(scope="module")
def png_report(study_dir, tmp_path_factory):
    """The study copied aside and ``mav report`` on it, once: the tests that read the PNG report share
    it (the tests of other formats and of rebuilding write into ``study_dir``'s own report)."""
    out = tmp_path_factory.mktemp("png") / "study"
    shutil.copytree(study_dir[0], out)
    r = CliRunner().invoke(app, ["report", str(out)])
    return out, r


def test_mav_report_writes_table_and_figures(png_report):
    out, r = png_report
    assert r.exit_code == 0, r.output
    rep = out / "report"
    with (rep / "table2.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == TABLE_COLUMNS
    keys = [(row["group"], int(row["architecture"]), int(row["seeds"])) for row in rows]
    # scenario, then group, then grid parameters, then architecture
    assert keys == [("evasive-ts0.2", 5, 1), ("evasive-ts0.5", 5, 1), ("broken-pop30", 5, 1),
                    ("static", 1, 2), ("static", 5, 2), ("team", 5, 1)]
    for row in rows:
        assert float(row["fitness_max"]) >= float(row["fitness_avg"])
        assert 0 <= float(row["success_avg"]) <= float(row["success_max"]) <= 1
    md = (rep / "table2.md").read_text().splitlines()
    assert md[0].startswith("| group | arch |") and md[2 + len(rows)] == ""
    for name in ("fig4_success_static.png", "fig5_6_success_vs_speed_arch05.png", "fig8_team_arch05.png",
                 "fig5_6_success_over_generations_arch05.png", "throughput.csv",
                 "fitness/static-arch01.png", "fitness/team-arch05.png", "report.md"):
        data = (rep / name).read_bytes()
        assert name.endswith((".md", ".csv")) or data[:8] == b"\x89PNG\r\n\x1a\n", name
    text = (rep / "report.md").read_text()
    assert "broken-pop31-arch05-seed000" in text and "std" in text
    assert not list(out.glob(".report-*")), "temporary report folders left behind"


@pytest.mark.slow
def test_report_is_rebuilt_in_place(study_dir):
    """The files the last report wrote (its listing) are replaced, a stale figure of it included;
    a file of the user's in report/ is refused, never deleted (issue 23)."""
    from mav.studies.report import LISTING

    out, _ = study_dir
    build_report(out)
    listing = out / "report" / LISTING
    doc = json.loads(listing.read_text())
    (out / "report" / "fig4_success_gone.png").write_text("old")  # a group that is no longer there
    listing.write_text(json.dumps({**doc, "files": [*doc["files"], "fig4_success_gone.png"]}))
    rep = build_report(out)
    assert not (out / "report" / "fig4_success_gone.png").exists()
    assert (out / "report" / "table2.csv").exists() and rep.runs_used == 8
    assert [n for n, _ in rep.runs_missing] == ["broken-pop31-arch05-seed000"]
    (out / "report" / "stale.txt").write_text("mine")
    with pytest.raises(MavError, match="stale.txt"):
        build_report(out)
    (out / "report" / "stale.txt").unlink()


def test_sweeping_a_finished_study_runs_nothing(study_dir):
    out, _ = study_dir
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*/history.csv")}
    result = run_study(parse_study(TINY), out, None)  # nothing to do: no client needed
    assert result.count("finished") == 8 and result.session["submitted"] == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/history.csv")} == mtimes


def test_wall_time_estimate_extrapolates_measured_speed(study_dir):
    """generations / measured generations-per-second, summed, divided by the workers."""
    from mav.studies.report import estimate_wall_time, load_runs, throughput_rows

    out, _ = study_dir
    runs, _ = load_runs(out)
    rates = {(t["scenario"], t["architecture"]): t["late_generations_per_s"] for t in throughput_rows(runs)}
    assert rates[("static", 1)] > 0
    big = parse_study('name = "big"\n[experiment]\ngenerations = 1000\n[[grid]]\narchitectures = [1, 5, 7]\nseeds = 4\n')
    e1 = estimate_wall_time(big, rates, workers=1)
    e4 = estimate_wall_time(big, rates, workers=4)
    want = 4 * 1000 * (1 / rates[("static", 1)] + 1 / rates[("static", 5)]) / 3600
    assert e1["missing_rates"] == [("static", 7)] and e1["generations"] == 8000
    assert abs(e1["worker_hours"] - want) < 1e-9 and abs(e1["wall_hours"] - want) < 1e-9
    assert abs(e4["wall_hours"] - max(want / 4, e4["longest_run_hours"])) < 1e-9


def test_table2_md_states_its_units(png_report):
    out, r = png_report
    assert r.exit_code == 0, r.output
    md = (out / "report" / "table2.md").read_text()
    head = md.splitlines()[0]
    assert "avg success (%)" in head and "SE, std/n (% points)" in head and "avg fitness (points)" in head
    assert "% |" not in md.splitlines()[2]  # numbers only in the cells: the unit is in the header
    assert "fractions (0-1)" in md


@pytest.mark.parametrize("fmt, magic", [pytest.param("pdf", b"%PDF", marks=pytest.mark.slow), ("svg", b"<?xml")])
def test_report_figures_in_pdf_and_svg(study_dir, fmt, magic):
    out, _ = study_dir
    r = CliRunner().invoke(app, ["report", str(out), "--format", fmt])
    assert r.exit_code == 0, r.output
    figs = sorted((out / "report").rglob(f"*.{fmt}"))
    assert len(figs) >= 8 and not list((out / "report").rglob("*.png"))
    assert all(f.read_bytes()[:len(magic)] == magic for f in figs)
    assert f"fig4_success_static.{fmt}" in (out / "report" / "report.md").read_text()


def _png_width(path):
    import struct

    return struct.unpack(">I", path.read_bytes()[16:20])[0]


@pytest.mark.slow
def test_report_dpi_sets_the_png_resolution_and_defaults_above_110(study_dir):
    out, _ = study_dir
    build_report(out)
    default_w = _png_width(out / "report" / "fitness" / "static-arch01.png")
    assert default_w >= 7 * 200  # 7-inch figure at the default 200 dpi (was 110: 770 px)
    r = CliRunner().invoke(app, ["report", str(out), "--dpi", "300"])
    assert r.exit_code == 0, r.output
    assert _png_width(out / "report" / "fitness" / "static-arch01.png") == 7 * 300
    for bad in (["--dpi", "10"], ["--format", "jpg"]):
        r = CliRunner().invoke(app, ["report", str(out), *bad])
        assert r.exit_code == 2 and "Traceback" not in r.output


def test_fig4_puts_the_architecture_factors_under_the_numbers():
    from mav.studies.report import _fig4, arch_factors

    assert (arch_factors(1), arch_factors(5), arch_factors(24)) == ("Y\n--d", "YPR\n--d", "YPR\nHMc")
    rows = [{"architecture": a, "success_avg": 0.5, "success_se_paper": 0.01, "success_max": 0.6, "seeds": 2}
            for a in (1, 5, 24)]
    fig = _fig4("g", rows)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels == ["1\nY\n--d", "5\nYPR\n--d", "24\nYPR\nHMc"]
    assert "hidden layer" in ax.get_xlabel() and "memory" in ax.get_xlabel()


def test_success_curves_are_smoothed_means_with_a_band_over_seeds(study_dir):
    """Fig. 8 (2-seed team data would do; here the static runs' 2 seeds): mean line inside a min-max band."""
    import numpy as np

    from mav.studies.report import load_runs
    from mav.studies.report_figures import _success_curves

    out, _ = study_dir
    runs = [r for r in load_runs(out)[0] if r.group == "static" and r.arch == 1]
    assert len(runs) == 2
    fig = _success_curves([(runs, "best_successes", "-", "x")], runs[0].exp.epochs, "y", "t")
    ax = fig.axes[0]
    assert len(ax.collections) == 1  # the band
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    line = ax.lines[0].get_ydata()
    assert band.min() <= line.min() and line.max() <= band.max()
    assert "band: min to max over seeds" in ax.get_title()
    assert np.all(np.isfinite(line))


def test_fitness_figures_say_what_fitness_adds_up(study_dir):
    from mav.studies.report import _fitness_fig, load_runs

    out, _ = study_dir
    runs = load_runs(out)[0]
    static = [r for r in runs if r.group == "static" and r.arch == 1]
    team = [r for r in runs if r.group == "team"]
    assert _fitness_fig("static", 1, static).axes[0].get_ylabel() == "fitness: distance gained (GU) + 100 x successes"
    assert "50 x half-successes" in _fitness_fig("team", 5, team).axes[0].get_ylabel()


def test_long_csv_has_one_row_per_run_and_generation_with_the_runs_keys(png_report):
    out, r = png_report
    assert r.exit_code == 0, r.output
    with (out / "report" / "history_long.csv").open() as f:
        rows = list(csv.DictReader(f))
    head = list(rows[0])
    assert head[:6] == ["run", "group", "scenario", "architecture", "seed", "target_speed_fraction"]
    from mav.evolver.run import HISTORY_COLUMNS

    assert set(HISTORY_COLUMNS) <= set(head) and "population" in head  # grid axes are columns too
    from mav.studies.report import load_runs

    runs, _ = load_runs(out)
    assert len(rows) == sum(len(r.rows) for r in runs)
    by_run = {}
    for row in rows:
        by_run.setdefault(row["run"], []).append(row)
    assert set(by_run) == {r.name for r in runs}
    ev = by_run["evasive-ts0.5-arch05-seed000"]
    assert {row["target_speed_fraction"] for row in ev} == {"0.5"} and ev[0]["scenario"] == "evasive"
    assert [int(row["generation"]) for row in ev] == list(range(10))
    hist = (out / "evasive-ts0.5-arch05-seed000" / "history.csv").read_text().splitlines()
    first = dict(zip(hist[0].split(","), hist[1].split(","), strict=True))
    assert all(ev[0][k] == v for k, v in first.items())


OPTIMISERS = """
name = "tiny-optimisers"
[experiment]
generations = 6
validation_epochs = 10
validate_every = 2
[[grid]]
architectures = [1]
seeds = 2
optimizer = { name = ["ga", "cma-es", "openai-es"] }
"""


@pytest.fixture(scope="module")
def optimisers_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("optimisers")
    with local_cluster(2) as cl, Client(cl) as client:
        result = run_study(parse_study(OPTIMISERS), out, client)
    assert {r.status for r in result.records} == {"finished"}
    return out


@pytest.mark.slow  # a sweep of 6 runs and its report: 6 s
def test_report_compares_optimisers_against_episodes(optimisers_dir):
    """A study of several optimisers gets a table per optimiser and success against episodes."""
    from mav.studies.report import (
        OPTIMISER_COLUMNS,
        _fig_optimisers,
        episodes_curve,
        load_runs,
        optimiser_study,
    )

    out = optimisers_dir
    rep = build_report(out)
    assert {"optimisers.csv", "optimisers.md", "optimisers/static.png"} <= set(rep.files)
    with (out / "report" / "optimisers.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == OPTIMISER_COLUMNS
    got = {(r["task"], r["architecture"], r["optimizer"], r["seeds"], r["episodes"]) for r in rows}
    assert got == {("static", "1", "GA", "2", "720"), ("static", "1", "CMA-ES", "2", "720"),
                   ("static", "1", "OpenAI-ES", "2", "744")}  # 6 x 30 x 4; 6 x (2 x 15 + 1) x 4
    for r in rows:
        assert 0 <= float(r["success_min"]) <= float(r["success_avg"]) <= float(r["success_max"]) <= 1
    md = (out / "report" / "optimisers.md").read_text()
    assert "| arch | GA | CMA-ES | OpenAI-ES |" in md and "sigma0=3.0" in md and "pairs=15" in md
    assert "## Optimisers" in (out / "report" / "report.md").read_text()
    assert (out / "report" / "optimisers" / "static.png").read_bytes()[:4] == b"\x89PNG"
    # the table II outputs are still there, one group per optimiser as before
    assert {"table2.csv", "table2.md", "fig4_success_static-ga.png"} <= set(rep.files)

    runs = load_runs(out)[0]
    assert optimiser_study(runs) and not optimiser_study([r for r in runs if r.exp.optimizer.name == "ga"])
    for r in runs:
        x, y = episodes_curve(r)
        assert x[0] == r.exp.population * r.exp.epochs and np.all(np.diff(y) >= 0)
        assert y[-1] == pytest.approx(r.success)  # the curve ends at the champion's validation success
    ax = _fig_optimisers("static", runs).axes[0]
    assert len(ax.lines) == 3 and len(ax.collections) == 3  # a line and a min-max band per optimiser
    assert sorted(line.get_xdata()[-1] for line in ax.lines) == [720, 720, 744]
    for line, band in zip(ax.lines, ax.collections, strict=True):
        ys = band.get_paths()[0].vertices[:, 1]
        assert ys.min() <= min(line.get_ydata()) and max(line.get_ydata()) <= ys.max()


STAGED = """
name = "staged"
[experiment]
generations = 9
validation_epochs = 10
validate_every = 3
stages = [{ scenario = { target_radius_gu = 150.0 }, generations = 4, label = "large target" }]
[[grid]]
architectures = [1]
seeds = 2
"""


@pytest.mark.slow  # a staged run and a whole report: 4 s
def test_report_curves_mark_the_stage_switches(tmp_path):
    """Incremental evolution: the success and fitness curves show where the stages switch."""
    from mav.studies.report import _fitness_fig, load_runs, stage_starts
    from mav.studies.report_figures import _success_curves

    with local_cluster(1) as cl, Client(cl) as client:
        result = run_study(parse_study(STAGED), tmp_path, client)
    assert {r.status for r in result.records} == {"finished"}
    runs = load_runs(tmp_path)[0]
    assert [stage_starts(r) for r in runs] == [[4], [4]]  # 4 generations of the large target, then stage 1
    for fig in (_success_curves([(runs, "best_successes", "-", "x")], runs[0].exp.epochs, "y", "t"),
                _fitness_fig("static", 1, runs)):
        ax = fig.axes[0]
        marks = [ln for ln in ax.lines if ln.get_label() == "stage switch"]
        assert len(marks) == 1 and list(marks[0].get_xdata()) == [4, 4]
    assert "stage switch" in {t.get_text() for t in ax.get_legend().get_texts()}
    build_report(tmp_path)  # and the whole report builds
    # a run without stages has none
    static = load_runs(tmp_path)[0][0]
    static.rows = [{k: v for k, v in row.items() if k != "stage"} for row in static.rows]
    assert stage_starts(static) == []
