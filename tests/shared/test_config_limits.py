"""Non-finite numbers, nulls, strict types and upper bounds in experiment files and individuals."""

from __future__ import annotations

import json
import math

import pytest

from mav.evolver.experiment_options import build_experiment, read_config_file
from mav.shared.config import Architecture, Experiment, check_memory
from mav.shared.errors import MavError
from mav.shared.individual import make_individual, parse_individual


def _load_toml(tmp_path, text):
    p = tmp_path / "exp.toml"
    p.write_text(text)
    return build_experiment(read_config_file(p))


@pytest.mark.parametrize("line", [
    "[scenario]\nyaw_roll_coupling = nan", "[scenario]\nyaw_roll_coupling = inf",
    "[scenario]\nsuccess_bonus = nan", "[scenario]\nkind = 'team'\nhalf_success_bonus = -inf",
    "[scenario]\nkind = 'evasive'\ntarget_speed_fraction = inf", "[scenario.world]\nsize_x_gu = inf",
    "[scenario]\nkind = 'evasive'\ndetection_radius_gu = inf", "[ga]\nmutation_range = inf", "[ga]\ninit_range = nan",
    "checkpoint_every_seconds = nan", "[scenario]\nspeed_gu_per_step = inf",
])
def test_non_finite_numbers_are_one_line_errors_where_they_make_no_sense(tmp_path, line):
    with pytest.raises(MavError) as e:
        _load_toml(tmp_path, line + "\n")
    text = str(e.value)
    assert "\n" not in text and ("finite" in text or "nan" in text), text


@pytest.mark.parametrize("never", ["inf", "'never'"])
def test_never_checkpoint_by_time_is_written_as_never_and_reads_back_identically(tmp_path, never):
    exp = _load_toml(tmp_path, f"checkpoint_every_seconds = {never}\n")
    assert math.isinf(exp.checkpoint_every_seconds)
    text = exp.model_dump_json()
    assert json.loads(text)["checkpoint_every_seconds"] == "never"
    assert Experiment.model_validate_json(text) == exp
    p = tmp_path / "config.json"
    p.write_text(text)
    assert build_experiment(read_config_file(p)) == exp


def test_a_null_scenario_field_is_an_error_not_the_default(tmp_path):
    p = tmp_path / "exp.json"
    p.write_text(json.dumps({"scenario": {"kind": "evasive", "target_speed_fraction": None}}))
    with pytest.raises(MavError, match="target_speed_fraction"):
        build_experiment(read_config_file(p))
    doc = json.loads(make_individual(Experiment(), [0.0] * Experiment().genome_length).model_dump_json())
    doc["experiment"]["scenario"]["target_radius_gu"] = None
    with pytest.raises(MavError, match="target_radius_gu"):
        parse_individual(json.dumps(doc))


@pytest.mark.parametrize("text", [
    "generations = true", "[ga]\nelitism = 'yes'", "seed = 1.0", "generations = '30'",
    "[architecture]\nhidden = 1", "scenario = 5", "[scenario]\nkind = ['team']",
])
def test_config_types_are_strict(tmp_path, text):
    with pytest.raises(MavError):
        _load_toml(tmp_path, text + "\n")


def test_individual_types_are_strict():
    exp = Experiment(architecture=Architecture.from_number(1))
    doc = json.loads(make_individual(exp, [0.5] * exp.genome_length).model_dump_json())
    for gene in ("1.5", True, None):
        bad = json.loads(json.dumps(doc))
        bad["genome"][0] = gene
        with pytest.raises(MavError, match="genome.0"):
            parse_individual(json.dumps(bad))
    bad = dict(doc, architecture_number=17)
    with pytest.raises(MavError, match="contradicts"):
        parse_individual(json.dumps(bad))


@pytest.mark.parametrize("text,field", [
    ("validation_epochs = 1000000000", "validation_epochs"), ("epochs = 1000000000", "epochs"),
    ("[ga]\npopulation = 100000000\nparents = 1\noffspring_per_parent = 1\nimmigrants = 99999999", "population"),
    ("[scenario]\nenergy_steps = 1000000000000", "energy_steps"),
    ("[scenario]\nspeed_gu_per_step = 1e-9\nenergy_steps = 1000000000", "energy_steps"),
    ("[scenario.world]\nsize_x_gu = 1e200", "size_x_gu"), ("[ga]\ninit_range = 1e308", "init_range"),
    ("generations = 100000000000", "generations"),
])
def test_oversized_requests_are_one_line_errors_before_anything_is_allocated(tmp_path, text, field):
    with pytest.raises(MavError, match=field) as e:
        _load_toml(tmp_path, text + "\n")
    assert "\n" not in str(e.value)


def test_total_work_per_generation_is_bounded(tmp_path):
    with pytest.raises(MavError, match="agent-steps"):
        _load_toml(tmp_path, "epochs = 10000\n[scenario]\nenergy_steps = 1000000\n")
    with pytest.raises(MavError, match="agent-steps"):
        _load_toml(tmp_path, "validation_epochs = 100000\n[scenario]\nenergy_steps = 1000000\n")


def test_memory_a_run_needs_is_checked_against_the_machine():
    big = Experiment.model_validate({
        "architecture": {"hidden": True, "memory": True, "hidden_units": 256},
        "ga": {"population": 100_000, "parents": 1, "offspring_per_parent": 1, "immigrants": 99_999},
        "epochs": 1, "scenario": {"energy_steps": 10},
    })
    with pytest.raises(MavError, match="GiB of memory"):
        check_memory(big)
    check_memory(Experiment())  # the default fits anywhere


def test_a_full_covariance_too_large_for_the_machine_is_refused_and_diagonal_fits():
    big = {"architecture": {"hidden": True, "memory": True, "hidden_units": 256}}
    exp = build_experiment(big)
    assert exp.optimizer.name == "cma-es" and exp.genome_length > 60_000
    with pytest.raises(MavError, match="diagonal"):
        check_memory(exp)
    check_memory(build_experiment({**big, "optimizer": {"name": "cma-es", "diagonal": True}}))


def test_a_field_name_with_a_line_break_is_still_a_one_line_error(tmp_path):
    p = tmp_path / "exp.json"
    p.write_text(json.dumps({"architecture": {"hidden\n": True}}))
    with pytest.raises(MavError) as e:
        build_experiment(read_config_file(p))
    assert "\n" not in str(e.value) and "'hidden\\n'" in str(e.value)
    exp = Experiment()
    doc = json.loads(make_individual(exp, [0.0] * exp.genome_length).model_dump_json())
    doc["experiment"]["scenario"]["\r"] = 1
    with pytest.raises(MavError) as e:
        parse_individual(json.dumps(doc))
    assert "\n" not in str(e.value) and "\r" not in str(e.value)


@pytest.mark.parametrize("table", [{"population": 50}, {"name": [1]}, {"name": 3}])
def test_an_optimizer_table_without_a_usable_name_under_options_is_a_one_line_error(table):
    """Options over a file's optimiser table that names no optimiser: validation's one line, not a KeyError."""
    with pytest.raises(MavError, match="^optimizer: ") as e:
        build_experiment({"optimizer": table}, optimizer={"sigma0": 2.0})
    assert "\n" not in str(e.value)
