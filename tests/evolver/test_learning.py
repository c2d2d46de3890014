"""Learning on small budgets (thresholds from real runs; see the issue notes)."""

from __future__ import annotations

import csv

import pytest

from mav.evolver.run import evolve
from mav.shared.config import Architecture, Experiment, Scenario

ARCH1 = Architecture.from_number(1)


def _run(tmp_path, kind, generations, seed=0):
    speed = {"target_speed_fraction": 0.2} if kind == "evasive" else {}
    exp = Experiment(scenario=Scenario(kind=kind, **speed), architecture=ARCH1,
                     generations=generations, seed=seed, validation_epochs=100, validate_every=20)
    res = evolve(exp, tmp_path / kind)
    rows = list(csv.DictReader((tmp_path / kind / "history.csv").open()))
    return res, rows


def test_yaw_only_discrete_learns_the_static_task(tmp_path):
    """Arch 1, 60 generations: measured 0.94, 0.94, 0.92, 0.96 validation success for seeds 0-3."""
    res, rows = _run(tmp_path, "static", 60)
    assert res.champion.validation.success_rate >= 0.8
    assert float(rows[-1]["best_fitness"]) > float(rows[0]["best_fitness"])


def test_evasive_target_at_one_fifth_speed_is_caught(tmp_path):
    """Arch 1, 60 generations: measured 0.94, 0.77, 0.92, 0.94 for seeds 0-3."""
    res, _ = _run(tmp_path, "evasive", 60)
    assert res.champion.validation.successes > 0
    assert res.champion.validation.success_rate >= 0.6


@pytest.mark.slow
def test_team_with_architecture_1_reaches_half_successes(tmp_path):
    """Arch 1, 60 generations: every seed 0-3 shows half-successes in its history (at most 2-4 of 4
    epochs); validation success 0.98, 0.72, 0.00 (but 96% half-successes), 0.68."""
    res, rows = _run(tmp_path, "team", 60)
    assert max(int(r["best_half_successes"]) for r in rows) >= 1
    v = res.champion.validation
    assert (v.successes + v.half_successes) / v.epochs >= 0.5
