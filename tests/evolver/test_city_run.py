"""Evolution in a city (docs/model.md §11): deterministic per seed, bit-identical resume, crashes counted."""

from __future__ import annotations

from mav.evolver.experiment_options import build_experiment
from mav.evolver.run import CITY_HISTORY_COLUMNS, evolve
from mav.shared.evaluate import evaluate, validation_starts
from mav.shared.individual import load_individual
from tests.helpers import history_rows, stop_after

EXP = build_experiment({"scenario": {"energy_steps": 400, "world": {"city": {"density": 0.9}}},
                        "generations": 8, "validate_every": 3, "validation_epochs": 12,
                        "checkpoint_every_generations": 2}, arch=10)


def test_a_city_run_resumes_to_the_uninterrupted_history_and_counts_crashes(tmp_path):
    full = evolve(EXP, tmp_path / "full")
    again = evolve(EXP, tmp_path / "again")
    assert history_rows(full.run_dir) == history_rows(again.run_dir)
    part = evolve(EXP, tmp_path / "part", should_stop=stop_after(3))
    assert part.status == "interrupted"
    evolve(EXP, tmp_path / "part", resume=True)
    rows = history_rows(tmp_path / "part")
    assert rows == history_rows(full.run_dir)
    assert list(rows[0])[-2:] == CITY_HISTORY_COLUMNS
    assert sum(float(r["mean_crashes"]) for r in rows) > 0  # random controllers crash in a dense city
    champ = load_individual(tmp_path / "part" / "champion.json")
    assert champ.genome == full.champion.genome
    v = evaluate(champ.genome_array, champ.experiment, validation_starts(champ.experiment))
    assert v.success_rate == champ.validation.success_rate and "crashed" in v.endings
