"""A run directory written before per-kind scenarios (config.json, champion and bests stating every
kind's fields; the checkpoint's digest of that config.json) resumes to the uninterrupted history."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from mav.evolver.run import config_digest, evolve, load_run_config
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.scenarios import scenario_v1
from tests.helpers import stop_after

EXP = Experiment(scenario=Scenario(kind="evasive", energy_steps=300), architecture=Architecture.from_number(1),
                 generations=9, validate_every=3, validation_epochs=10, checkpoint_every_generations=2)


def _history(run_dir: Path) -> list[dict]:
    with (run_dir / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def _as_format_1(run_dir: Path, *, checkpoint: bool = True) -> None:
    """Rewrite a run directory as mav wrote it before per-kind scenarios (``checkpoint``: its digest too)."""
    config = json.loads((run_dir / "config.json").read_text())
    config["scenario"] = scenario_v1(config["scenario"])
    (run_dir / "config.json").write_text(json.dumps(config, indent=1) + "\n")
    if checkpoint:
        ck = json.loads((run_dir / "checkpoint.json").read_text())
        assert ck["config_sha256"] != config_digest(config)
        ck["config_sha256"] = config_digest(config)
        ck["version"] = 4  # the last checkpoint format without a digest of its own contents
        del ck["sha256"]
        ck["champion"]["version"] = 1  # the champion it embeds, in format 1 too
        ck["champion"]["experiment"]["scenario"] = scenario_v1(ck["champion"]["experiment"]["scenario"])
        (run_dir / "checkpoint.json").write_text(json.dumps(ck))
    for path in [run_dir / "champion.json", *sorted((run_dir / "bests").glob("*.json"))]:
        doc = json.loads(path.read_text())
        doc["version"] = 1
        doc["experiment"]["scenario"] = scenario_v1(doc["experiment"]["scenario"])
        path.write_text(json.dumps(doc, indent=1) + "\n")


def test_an_old_run_directory_resumes_twice_to_the_uninterrupted_history(tmp_path):
    full = evolve(EXP, tmp_path / "full")
    part = tmp_path / "part"
    assert evolve(EXP, part, should_stop=stop_after(4)).generations_done == 4
    _as_format_1(part)
    assert "team_size" in json.loads((part / "config.json").read_text())["scenario"]
    assert load_run_config(part) == EXP
    assert evolve(EXP, part, resume=True, should_stop=stop_after(2)).generations_done == 6
    _as_format_1(part, checkpoint=False)  # config.json as old again, beside the checkpoint this mav wrote
    assert evolve(EXP, part, resume=True, should_stop=stop_after(1)).generations_done == 7
    rest = evolve(EXP, part, resume=True)
    assert rest.status == "finished"
    assert _history(part) == _history(full.run_dir)
    assert rest.champion.genome == full.champion.genome
