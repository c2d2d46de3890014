"""Incremental evolution: stages switch when their rule says, resume across a switch exactly,
bad stage rules are one-line errors (docs/model.md §7.4, §8)."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest

from mav.evolver.experiment_options import build_experiment, read_config_file
from mav.evolver.run import evolve
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.errors import MavError
from mav.shared.evaluate import evaluate_individual
from mav.shared.individual import load_individual

# an easy first stage (a large target), then a rate rule, then the experiment's own scenario
EXP = Experiment(
    scenario=Scenario(energy_steps=800), architecture=Architecture.from_number(1), generations=14,
    validate_every=3, validation_epochs=20, checkpoint_every_generations=100,
    stages=[{"scenario": {"target_radius_gu": 150.0}, "generations": 4, "label": "large target"},
            {"scenario": {"target_radius_gu": 30.0}, "success_rate": 1.0, "held": 2, "generations": 8}],
)


def rows(run_dir: Path) -> list[dict]:
    with (Path(run_dir) / "history.csv").open() as f:
        out = list(csv.DictReader(f))
    for r in out:
        r.pop("wall_time_s")
    return out


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    return evolve(EXP, tmp_path_factory.mktemp("staged") / "full")


def _switches(history: list[dict]) -> list[int]:
    return [int(r["generation"]) for a, r in zip(history, history[1:], strict=False) if r["stage"] != a["stage"]]


def test_a_staged_run_switches_when_its_rule_says_and_the_history_names_stage_and_optimizer(full):
    h = rows(full.run_dir)
    assert [r["optimizer"] for r in h] == ["cma-es"] * 14
    stages = [int(r["stage"]) for r in h]
    assert stages[:4] == [0, 0, 0, 0] and stages[4] == 1  # stage 0: 4 generations
    s2 = _switches(h)[1]
    # stage 1 ends after two validations in a row at 100%, or after 8 generations
    held, expected = 0, 4 + 8
    for r in h[4:]:
        if r["validation_success_rate"]:
            held = held + 1 if float(r["validation_success_rate"]) >= 1.0 else 0
        if held >= 2:
            expected = int(r["generation"]) + 1
            break
    assert s2 == expected
    assert stages[s2:] == [2] * (14 - s2)
    # every stage validates at its first generation, so each has a champion at once
    assert all(h[g]["validation_success_rate"] != "" for g in (0, 4, s2))
    ck = json.loads((full.run_dir / "checkpoint.json").read_text())
    assert ck["version"] == 5 and ck["stage"] == {"index": 2, "held": 0, "start_generation": s2,
                                                   "starts": [0, 4, s2]}


def test_the_champion_is_the_best_of_the_current_stage_and_bests_keep_their_stage_scenario(full):
    champ = load_individual(full.champion_path)
    assert champ.generation >= _switches(rows(full.run_dir))[1]
    assert champ.experiment == EXP.stage_experiment(2) and champ.experiment.stages == ()
    assert evaluate_individual(champ).success_rate == champ.validation.success_rate  # mav evaluate agrees
    radii = {int(p.stem[4:]): load_individual(p).experiment.scenario.target_radius_gu
             for p in (full.run_dir / "bests").glob("gen_*.json")}
    assert radii[0] == 150.0 and radii[4] == 30.0 and radii[13] == 15.0


@pytest.mark.parametrize("offset", [-1, 0, 1], ids=["before", "at", "after"])
def test_a_run_interrupted_around_a_stage_switch_resumes_to_the_uninterrupted_run(full, tmp_path, offset):
    """Stopped one generation before the second switch, right on it, and one after it."""
    stop_at = _switches(rows(full.run_dir))[1] + offset
    n = {"calls": 0}

    def stop():
        n["calls"] += 1
        return n["calls"] >= stop_at

    part = evolve(EXP, tmp_path / "cut", should_stop=stop)
    assert part.status == "interrupted" and part.generations_done == stop_at
    evolve(EXP, tmp_path / "cut", resume=True)
    assert rows(tmp_path / "cut") == rows(full.run_dir)
    assert (tmp_path / "cut" / "champion.json").read_text() == full.champion_path.read_text()
    assert sorted(p.name for p in (tmp_path / "cut" / "bests").iterdir()) == sorted(
        p.name for p in (full.run_dir / "bests").iterdir())


def test_a_version_3_checkpoint_with_the_old_history_header_resumes_exactly(tmp_path):
    exp = Experiment(scenario=Scenario(energy_steps=800), architecture=Architecture.from_number(1),
                     generations=6, validate_every=2, validation_epochs=20)
    full = evolve(exp, tmp_path / "full")
    n = {"calls": 0}
    evolve(exp, tmp_path / "old", should_stop=lambda: (n.__setitem__("calls", n["calls"] + 1) or n["calls"] >= 3))
    ck_path, hist_path = tmp_path / "old" / "checkpoint.json", tmp_path / "old" / "history.csv"
    ck = json.loads(ck_path.read_text())
    ck["version"] = 3
    del ck["stage"]
    ck_path.write_text(json.dumps(ck))
    lines = hist_path.read_text().splitlines()
    hist_path.write_text("".join(",".join(line.split(",")[:-2]) + "\n" for line in lines))  # mav 0.1's columns
    evolve(exp, tmp_path / "old", resume=True)
    assert rows(tmp_path / "old") == rows(full.run_dir)


BAD = [
    ({"stages": [{"scenario": {"target_radius_gu": 30.0}}]}, "needs a rule for moving on"),
    ({"stages": [{"generations": 3, "rule": "x"}]}, "stages.0.rule: Extra inputs"),
    ({"stages": [{"generations": 3, "scenario": {"radius": 3}}]}, "stages.0.scenario.radius: Extra inputs"),
    ({"stages": [{"success_rate": 0.0}]}, "stages.0.success_rate: Input should be greater than 0"),
    ({"stages": [{"success_rate": 1.2}]}, "stages.0.success_rate: Input should be less than or equal to 1"),
    ({"stages": [{"success_rate": 0.5, "held": 0}]}, "stages.0.held: Input should be greater than or equal to 1"),
    ({"stages": [{"generations": 3, "scenario": {"kind": "team"}}]}, "cannot change the scenario's kind"),
    ({"stages": [{"generations": 3, "scenario": {"target_speed_fraction": 0.1}}]}, "only to the evasive"),
    ({"stages": [{"generations": 3, "held": 2}]}, "give success_rate too"),
    ({"stages": {"generations": 3}}, "expected a list of tables"),
]


@pytest.mark.parametrize(("doc", "needle"), BAD, ids=[n for _, n in BAD])
def test_bad_stage_rules_are_one_line_errors(doc, needle):
    with pytest.raises(MavError) as e:
        build_experiment(doc)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_stages_come_from_toml_and_a_config_without_stages_is_written_as_before(tmp_path):
    f = tmp_path / "exp.toml"
    f.write_text('[scenario]\nkind = "evasive"\ntarget_speed_fraction = 1.0\n\n'
                 '[[stages]]\ngenerations = 50\nscenario = {target_speed_fraction = 0.5}\n\n'
                 '[[stages]]\nsuccess_rate = 0.8\nheld = 2\n[stages.scenario]\ntarget_speed_fraction = 0.8\n')
    exp = build_experiment(read_config_file(f))
    assert [s.scenario["target_speed_fraction"] for s in exp.stages] == [0.5, 0.8]
    assert exp.stage_experiment(1).scenario.target_speed_fraction == 0.8
    assert exp.stage_experiment(2).scenario.target_speed_fraction == 1.0
    assert Experiment.model_validate_json(exp.model_dump_json()) == exp
    assert "stages" not in Experiment().model_dump_json()


def test_the_viewer_lists_the_generation_bests_by_stage(full):
    from mav.viewer.replay import open_source

    labels = list(open_source(full.run_dir).choices)
    assert labels[:3] == ["champion", "generation 0 (stage 0)", "generation 3 (stage 0)"]
    assert "generation 4 (stage 1)" in labels and labels[-1] == "generation 13 (stage 2)"


@pytest.mark.parametrize("impossible", [1, None], ids=["stage1", "final"])
def test_a_stage_whose_starts_cannot_be_drawn_is_an_error_before_anything_is_written(tmp_path, impossible):
    """Audit defect 6: every stage's start and validation draws, and the final scenario's, are
    checked before the run directory exists (the run used to fail when it reached the stage)."""
    far, near = {"min_start_distance_gu": 1e6}, {"min_start_distance_gu": 100.0}
    exp = Experiment(generations=6, epochs=1, validation_epochs=2, scenario=Scenario(**(
        far if impossible is None else near)), stages=[
        {"scenario": far if impossible == i else near, "generations": 2} for i in range(2)])
    where = "scenario (the final stage)" if impossible is None else f"stages.{impossible}"
    with pytest.raises(MavError, match=rf"^{re.escape(where)}: min_start_distance_gu 1000000.0 cannot be met"):
        evolve(exp, tmp_path / "run")
    assert not (tmp_path / "run").exists()
