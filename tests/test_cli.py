"""The command line: bad input gives one clear line and a non-zero exit; nothing is overwritten."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from mav.cli import app
from mav.evolver.run import evolve
from mav.shared.config import Architecture, Experiment

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def champion(tmp_path_factory) -> Path:
    """A copy of a shipped champion (architecture 1, 10 genes): the tests read and edit copies of it,
    and none needs a run of its own (``test_existing_run_is_not_overwritten`` makes one)."""
    d = tmp_path_factory.mktemp("champion")
    shutil.copy(ROOT / "saved_individuals" / "static_arch1.json", d / "champion.json")
    return d / "champion.json"


def _fails(args, *needles):
    r = runner.invoke(app, args)
    assert r.exit_code != 0, r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    text = r.output
    assert "Traceback" not in text
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, text
    for n in needles:
        assert n in text, text
    return text


def _usage_error(args, *needles):
    """A usage error (typer's box: a wrong choice or a non-number): exit 2, no traceback."""
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert "Traceback" not in r.output
    for n in needles:
        assert n in r.output, r.output
    return r.output


def _doc(champion: Path) -> dict:
    return json.loads(champion.read_text())


def test_evaluate_reports_rates_intervals_and_endings(champion):
    r = runner.invoke(app, ["evaluate", str(champion), "--epochs", "300", "--seed", "5", "--json"])
    assert r.exit_code == 0, r.output
    d = json.loads(r.stdout)
    assert d["epochs"] == 300 and d["seed"] == 5
    lo, hi = d["ci95"]
    assert lo <= d["success_rate"] <= hi
    assert sum(d["endings"].values()) == 300
    assert d["endings"]["success"] == d["successes"]
    r2 = runner.invoke(app, ["evaluate", str(champion)])
    assert r2.exit_code == 0 and "validation set" in r2.stdout
    v = _doc(champion)["validation"]
    assert f"{100 * v['success_rate']:.1f}%" in r2.stdout


@pytest.mark.parametrize(("name", "world"), [
    ("city_arch5.json", "static scenario in a city (generated, seed 0, density 0.6; 5 rays), arch 5"),
    ("city_quarter_arch10.json", "static scenario in the business quarter (5 rays), arch 10"),
    ("static_arch5.json", "static scenario, arch 5"),
])
def test_evaluate_and_the_viewer_title_say_the_world_the_champion_flies_in(name, world):
    """A city champion is not described as a plain "static scenario": mav evaluate's header line and
    the replay's summary (the viewer's title, mav view --html and mav record's line) name its city."""
    from mav.shared.individual import load_individual
    from mav.viewer.replay import Replay, choose_starts

    path = Path(__file__).resolve().parents[1] / "saved_individuals" / name
    r = runner.invoke(app, ["evaluate", str(path), "--epochs", "2"])
    assert r.exit_code == 0, r.output
    assert r.stdout.splitlines()[0].startswith(f"{path}: {world}: "), r.stdout
    ind = load_individual(path)
    assert Replay.build(ind, choose_starts(ind.experiment, epochs=1)).summary().startswith(f"{world}: ")


def test_malformed_json(tmp_path, champion):
    bad = tmp_path / "bad.json"
    bad.write_text(champion.read_text()[:200])
    _fails(["evaluate", str(bad)], "not valid JSON")


def test_not_an_individual_and_wrong_version(tmp_path, champion):
    p = tmp_path / "x.json"
    p.write_text("[1, 2]")
    _fails(["evaluate", str(p)], "not a mav individual file")
    d = _doc(champion)
    d["version"] = 99
    p.write_text(json.dumps(d))
    _fails(["evaluate", str(p)], "version 99 is not supported")


def test_wrong_genome_length(tmp_path, champion):
    d = _doc(champion)
    d["genome"] = d["genome"][:-1]
    p = tmp_path / "short.json"
    p.write_text(json.dumps(d))
    _fails(["evaluate", str(p)], "genome has 9 genes", "needs 10")


def test_nan_genes(tmp_path, champion):
    text = champion.read_text()
    d = _doc(champion)
    first = repr(d["genome"][0])
    p = tmp_path / "nan.json"
    p.write_text(text.replace(first, "NaN", 1))
    _fails(["evaluate", str(p)], "finite number")


def test_missing_file(tmp_path):
    _fails(["evaluate", str(tmp_path / "nope.json")], "no such file")


def test_unknown_architecture_and_impossible_parameters(tmp_path):
    _fails(["evolve", "--arch", "25", "--out", str(tmp_path / "a")], "unknown architecture 25")
    _fails(["evolve", "--generations", "-3", "--out", str(tmp_path / "b")], "generations")
    _fails(["evolve", "--optimizer", "ga", "--population", "31", "--out", str(tmp_path / "c")], "population")
    _fails(["evolve", "--parents", "3", "--out", str(tmp_path / "c")], "--parents", "not a setting of the cma-es")
    _usage_error(["evolve", "--scenario", "orbit", "--out", str(tmp_path / "d")], "orbit", "static")
    _fails(["evolve", "--no-pitch", "--roll", "--out", str(tmp_path / "e")], "roll must also have pitch")
    assert not any((tmp_path / n).exists() for n in "abcde")


def test_unwritable_out(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("keep me")
    _fails(["evolve", "--generations", "2", "--out", str(blocker / "run")], "cannot", str(blocker))
    assert blocker.read_text() == "keep me"


def test_existing_run_is_not_overwritten(tmp_path):
    run_dir = tmp_path / "run"
    evolve(Experiment(architecture=Architecture.from_number(1), generations=2, validation_epochs=10), run_dir)
    champion = run_dir / "champion.json"
    before = champion.read_text()
    _fails(["evolve", "--generations", "2", "--out", str(run_dir)], "already holds a run", "--resume")
    assert champion.read_text() == before


def test_config_file_errors(tmp_path):
    p = tmp_path / "exp.toml"
    p.write_text("generations = 5\n[ga]\npopulaton = 30\n")
    _fails(["evolve", "--config", str(p), "--out", str(tmp_path / "r")], "ga.populaton")
    p.write_text("generations = = 5\n")
    _fails(["evolve", "--config", str(p), "--out", str(tmp_path / "r")], "cannot parse")


def test_config_file_sets_every_field(tmp_path):
    p = tmp_path / "exp.toml"
    p.write_text('generations = 3\nseed = 9\nvalidation_epochs = 10\n[architecture]\npitch = false\nroll = false\n'
                 '[scenario]\nkind = "evasive"\ntarget_speed_fraction = 0.25\ndetection_radius_gu = 40\n')
    r = runner.invoke(app, ["evolve", "--config", str(p), "--out", str(tmp_path / "r"), "--quiet"])
    assert r.exit_code == 0, r.output
    cfg = json.loads((tmp_path / "r" / "config.json").read_text())
    assert cfg["seed"] == 9 and cfg["scenario"]["kind"] == "evasive"
    assert cfg["scenario"]["detection_radius_gu"] == 40 and cfg["architecture"]["pitch"] is False
    assert cfg["scenario"]["speed_gu_per_step"] == 2.0
    assert cfg["optimizer"]["name"] == "cma-es" and cfg["optimizer"]["population"] == 30  # mav's default


def test_config_file_chooses_the_optimizer_and_its_settings(tmp_path):
    """[optimizer] in TOML picks the method; --optimizer on the command line wins; a GA block means the GA."""
    p = tmp_path / "exp.toml"
    p.write_text('generations = 2\nvalidation_epochs = 5\n[optimizer]\nname = "openai-es"\npairs = 4\nsigma = 0.3\n')
    r = runner.invoke(app, ["evolve", "--config", str(p), "--out", str(tmp_path / "a"), "--quiet"])
    assert r.exit_code == 0, r.output
    cfg = json.loads((tmp_path / "a" / "config.json").read_text())["optimizer"]
    assert (cfg["name"], cfg["pairs"], cfg["sigma"]) == ("openai-es", 4, 0.3)
    r = runner.invoke(app, ["evolve", "--config", str(p), "--optimizer", "ga", "--out", str(tmp_path / "b"), "--quiet"])
    assert r.exit_code == 0, r.output
    assert json.loads((tmp_path / "b" / "config.json").read_text())["optimizer"]["name"] == "ga"
    p.write_text("generations = 2\nvalidation_epochs = 5\n[ga]\nmutation_range = 0.2\n")
    r = runner.invoke(app, ["evolve", "--config", str(p), "--out", str(tmp_path / "c"), "--quiet"])
    assert r.exit_code == 0, r.output
    cfg = json.loads((tmp_path / "c" / "config.json").read_text())["optimizer"]
    assert (cfg["name"], cfg["mutation_range"]) == ("ga", 0.2)
    p.write_text('[optimizer]\nname = "cma-es"\nsigma0 = -1\n')
    _fails(["evolve", "--config", str(p), "--out", str(tmp_path / "d")], "sigma0")
    p.write_text('[optimizer]\nname = "sgd"\n')
    _fails(["evolve", "--config", str(p), "--out", str(tmp_path / "e")], "optimizer")


def test_resume_of_a_finished_run_can_extend_it(tmp_path):
    out = tmp_path / "r"
    assert runner.invoke(app, ["evolve", "--generations", "5", "--out", str(out), "--quiet"]).exit_code == 0
    r = runner.invoke(app, ["evolve", "--resume", str(out), "--generations", "8", "--quiet"])
    assert r.exit_code == 0, r.output
    assert len((out / "history.csv").read_text().strip().splitlines()) == 1 + 8
    _fails(["evolve", "--resume", str(out), "--seed", "3"], "changes nothing but --generations")
