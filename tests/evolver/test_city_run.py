"""Evolution in a city (docs/model.md §11): deterministic per seed, bit-identical resume, crashes counted."""

from __future__ import annotations

import csv
from pathlib import Path

from mav.evolver.experiment_options import build_experiment
from mav.evolver.run import CITY_HISTORY_COLUMNS, evolve
from mav.shared.evaluate import evaluate, validation_starts
from mav.shared.individual import load_individual

EXP = build_experiment({"scenario": {"energy_steps": 400, "world": {"city": {"density": 0.9}}},
                        "generations": 8, "validate_every": 3, "validation_epochs": 12,
                        "checkpoint_every_generations": 2}, arch=10)


def _history(run_dir: Path) -> list[dict]:
    with (run_dir / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def _stop_after(n: int):
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= n
    return stop


def test_a_city_run_resumes_to_the_uninterrupted_history_and_counts_crashes(tmp_path):
    full = evolve(EXP, tmp_path / "full")
    again = evolve(EXP, tmp_path / "again")
    assert _history(full.run_dir) == _history(again.run_dir)
    part = evolve(EXP, tmp_path / "part", should_stop=_stop_after(3))
    assert part.status == "interrupted"
    evolve(EXP, tmp_path / "part", resume=True)
    rows = _history(tmp_path / "part")
    assert rows == _history(full.run_dir)
    assert list(rows[0])[-2:] == CITY_HISTORY_COLUMNS
    assert sum(float(r["mean_crashes"]) for r in rows) > 0  # random controllers crash in a dense city
    champ = load_individual(tmp_path / "part" / "champion.json")
    assert champ.genome == full.champion.genome
    v = evaluate(champ.genome_array, champ.experiment, validation_starts(champ.experiment))
    assert v.success_rate == champ.validation.success_rate and "crashed" in v.endings
