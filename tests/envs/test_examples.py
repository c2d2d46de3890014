"""The examples run on a tiny budget (the RL one needs an optional extra and is only imported)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_champion_in_gymnasium_gives_mav_evaluates_success_rate(monkeypatch):
    monkeypatch.chdir(ROOT)
    out = _load("01_champion_in_gymnasium").main(["--epochs", "16"])
    assert out["env_success_rate"] == out["evaluate_success_rate"]


def test_rl_example_imports_without_its_optional_extra():
    assert callable(_load("02_train_ppo_sb3").main)


def test_pursuit_bound_catches_a_slow_target_and_reports_its_endings():
    (r,) = _load("03_pursuit_bound").main(["--epochs", "16", "--speeds", "0.5"])
    assert r["success_rate"] >= 0.75  # measured 15 of 16
    assert sum(r["endings"].values()) == 16 and set(r["endings"]) <= {"success", "left_box", "out_of_energy"}
    assert r["closest_median_gu"] <= 15.0  # it fires within the target's radius
