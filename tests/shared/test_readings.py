"""The readings (docs/model.md §10.8): each field changes the kinematics or the sensing as documented,
each default reproduces the model as it was, and the kernel follows the reference in every reading."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mav.envs.core import observation_names, observation_space
from mav.evolver.experiment_options import build_experiment
from mav.evolver.run import config_digest
from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.individual import load_individual, make_individual, save_individual
from mav.shared.kernel.params import YAW_BODY, YAW_WORLD, kernel_params
from mav.shared.kernel.step import fly_outputs, rotate_reading, rotation_at
from mav.shared.network import genome_length
from mav.shared.scenarios import READINGS, reading_of, without_default_readings
from mav.shared.simulate import simulate
from tests.helpers import constant_genome, pursuit_genome, starts
from tests.shared import golden
from tests.shared.test_reference_match import _compare

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = {k: v[0] for k, v in READINGS.items()}
ALTERNATIVES = [(k, v) for k, choices in READINGS.items() for v in choices[1:]]

# golden.digest of every case and golden.individual_digest of every shipped file, computed on the
# kernel before the readings existed (commit 60fa2dc): the defaults must give these bits.
GOLDEN = {
    "static1": "321eecfe715e3a697b53185b05a85b280005a5d331bd65e43d9e01e0b45535aa",
    "static2": "fe1bf381ba8689aa228e6cd4e2a3837db20bc174432c2d3631788001cdba4f37",
    "static3": "c31ba348b52e8bd0dcb90d5c3dc5f761eb437a476834b8ccfd2d68d56008353b",
    "static4": "ae5732cbc8c01b41a375e75cd01248c735550278e8f08839d8d4a6035aed171c",
    "static5": "ef21c42fc3a0b1adba4a6cd52e9e0c0f3460c7d2d669af7ce3123e7f9ac2aaee",
    "static6": "411fc8b20d783263d13ce079ba6e46210273f4ff4015cacea4dd251c958db7ca",
    "static7": "478aeb45d41d56446b5f58888256072248a4a69ebcd87fd9f3f0bc11acfa584b",
    "static8": "ce94888fd59a1ae7c0b8ff6dec16d3fbcadd19b0c684aa6f774db05dcd2a2c88",
    "static9": "93aefb654e8faa5f1506ccb65caa026f44cbe54baddef26eefced0f35663a97a",
    "static10": "eb62e53a67fe0ed5d59b0716e5b240081937942550e9b15a03badac9c747afd0",
    "static11": "a7aa14d3461ea059b081eb51f39f241d0271483cd30b78623ce40f768bd511d9",
    "static12": "0297775cffdebae09ac00c1b650bd9ca1ac3e4e24f1a19c8462f2bc1c9e04752",
    "static13": "5076d02331c22ba084e7cce79a8045dd261254262dfd79486e9c1a5f4a3ff8df",
    "static14": "08d382fb247d78b229aaeb894f187431c9833f9a46d01694431d537a6fcc711e",
    "static15": "acb2403611cbef4e51ccdb8f6dcb07d3f83608b13de886e1d27a3a3a557b6db0",
    "static16": "188f75a651b1056259889787b6c7a3ff1b9c6d1286b396adb20a2855c960a3cf",
    "static17": "98dd1e6b3f76d69974a0582553f802c7ea963ddbe49b0edde262475ea6301087",
    "static18": "edf65ef1f395e5fff35a37cd186b469c24e7d3f743338b91651ad58d5ef2af3f",
    "static19": "cbf65519c3f09852c574f2dd4a54e5b08acd5a23bca71e06cb2e74acba0c8c6b",
    "static20": "fb1ea0d0b85e1e930bdb09b9f59672e7f2388df7fb70f01335d5987f12a5a1cd",
    "static21": "7a75d41e936adb47a82330bd959111b3e0d61eed0b7e32956a402f48d96208ae",
    "static22": "248afb4600e2b22a8290cd6787dc5a5eebf58c7baadecdf18aa88909e50c97bd",
    "static23": "6753cdbab60624fb2c22be83202c44dc461843ce28aab0fc434609ef6f4037e6",
    "static24": "c84ee45fa98a623bd05cf887f6267c5992d5783c04b52871ee26156b30a3b42d",
    "evasive5": "ef21c42fc3a0b1adba4a6cd52e9e0c0f3460c7d2d669af7ce3123e7f9ac2aaee",
    "evasive6": "411fc8b20d783263d13ce079ba6e46210273f4ff4015cacea4dd251c958db7ca",
    "evasive11": "a7aa14d3461ea059b081eb51f39f241d0271483cd30b78623ce40f768bd511d9",
    "evasive12": "0297775cffdebae09ac00c1b650bd9ca1ac3e4e24f1a19c8462f2bc1c9e04752",
    "team1": "f2e1db3cba3eba86728c7c2e81cf1c978b98d9ad69baed418bd69dc850f4206e",
    "team5": "642ea6c196a7075189894cf412c5fac97469a3731017e90d61fa4d35cce5159e",
    "team6": "2e50436d3f7f1067ca28be4e450e9cebde4975c5663993f93cc1dc15d3738dba",
    "team12": "c0009eb6137c86f5663d23e44bba899a10febeee50a7eaa51e9a7bb9d80f87d1",
}
GOLDEN_INDIVIDUALS = {
    "saved_individuals/evasive_third_arch5.json": "b48f31dd1c43d707dcd9942268b19a78704a475940f873b63614a4748293b538",
    "saved_individuals/static_arch1.json": "7d53bc1aa503c5fada0c61e6c47bd1eee26671f13408db665fe97d1dec7c42fd",
    "saved_individuals/static_arch11.json": "54208239aa7317aa2821c93e1e9c4fb0d375b6ca9ccf6b0c6aa8c03c77401966",
    "saved_individuals/static_arch5.json": "cef995e2a4fc01ff5c5403fd950b1eafaca726f7db8bb31107d59ce33d5d8a0a",
    "saved_individuals/team_arch1.json": "b077070b5e5647273dd4b28d8b11ee75006490b315075cc83c7934c574c80f7e",
    "saved_individuals/team_arch5_cmaes.json": "790d877905ff98f8e10d68adb2e0c5734419305d264a835e012f6c97a4bdad26",
    "src/mav/shared/data/evolved_evasive_arch5.json": "b48f31dd1c43d707dcd9942268b19a78704a475940f873b63614a4748293b538",
    "src/mav/shared/data/evolved_static_arch5.json": "cef995e2a4fc01ff5c5403fd950b1eafaca726f7db8bb31107d59ce33d5d8a0a",
    "src/mav/shared/data/evolved_team_arch1.json": "b077070b5e5647273dd4b28d8b11ee75006490b315075cc83c7934c574c80f7e",
    "src/mav/shared/data/evolved_team_arch5.json": "790d877905ff98f8e10d68adb2e0c5734419305d264a835e012f6c97a4bdad26",
}


# ----------------------------------------------------------------------------- the defaults


def test_the_defaults_are_the_model_as_it_was():
    assert DEFAULTS == {"roll_coupling": "added", "rotation_order": "yaw_pitch_roll", "yaw_axis": "body",
                        "discrete_roll": "sign", "angle_scale": "fraction_of_pi", "distance_scale": "diagonal"}
    for kind in ("static", "evasive", "team"):
        sc = Scenario(kind=kind)
        assert {k: getattr(sc, k) for k in READINGS} == DEFAULTS and reading_of(sc) == {}
        assert Scenario(kind=kind, **DEFAULTS) == sc


@pytest.mark.parametrize("case", list(golden.CASES))
def test_default_readings_reproduce_the_recorded_results_bit_for_bit(case):
    kind, _ = golden.CASES[case]
    assert golden.digest(case) == GOLDEN[case]
    explicit = Scenario.model_validate({"kind": kind, **DEFAULTS})  # every default written out
    assert golden.digest(case, explicit) == GOLDEN[case]


def test_a_config_file_with_the_defaults_written_out_flies_the_same():
    import tomllib

    text = "[scenario]\n" + "".join(f'{k} = "{v}"\n' for k, v in DEFAULTS.items())
    exp = build_experiment(tomllib.loads(text))
    assert exp == Experiment() and golden.digest("static5", exp.scenario) == GOLDEN["static5"]


@pytest.mark.parametrize("path", golden.INDIVIDUALS)
def test_shipped_individuals_load_and_evaluate_as_before(path):
    doc = json.loads((ROOT / path).read_text())
    assert not set(READINGS) & set(doc["experiment"]["scenario"])  # written before the readings
    ind = load_individual(ROOT / path)
    assert reading_of(ind.experiment.scenario) == {}
    assert golden.individual_digest(ROOT / path) == GOLDEN_INDIVIDUALS[path]


def test_files_state_a_reading_only_when_it_is_not_the_default():
    doc = json.loads(Experiment().model_dump_json())
    assert not set(READINGS) & set(doc["scenario"])  # config.json and champions as mav wrote them before
    sc = Scenario(kind="team", yaw_axis="world", distance_scale="gu")
    block = json.loads(sc.model_dump_json())
    assert {k: block[k] for k in READINGS if k in block} == {"yaw_axis": "world", "distance_scale": "gu"}
    assert Scenario.model_validate(block) == sc


def test_config_digest_ignores_default_readings_only():
    exp = Experiment()
    doc = json.loads(exp.model_dump_json())
    explicit = {**doc, "scenario": {**doc["scenario"], **DEFAULTS}}  # a config.json stating the defaults
    assert without_default_readings(explicit["scenario"]) == doc["scenario"]
    assert config_digest(explicit) == config_digest(doc) == config_digest(exp)
    other = Experiment(scenario=Scenario(yaw_axis="world"))
    assert config_digest(other) != config_digest(exp)


def test_an_individual_file_keeps_a_non_default_reading(tmp_path):
    arch = Architecture.from_number(5)
    exp = Experiment(scenario=Scenario(rotation_order="roll_pitch_yaw", discrete_roll="levels5"), architecture=arch)
    path = save_individual(make_individual(exp, pursuit_genome(arch)), tmp_path / "ind.json")
    back = load_individual(path)
    assert reading_of(back.experiment.scenario) == {"rotation_order": "roll_pitch_yaw", "discrete_roll": "levels5"}


# ----------------------------------------------------------------------------- bad values


@pytest.mark.parametrize("field, value", [("roll_coupling", "shared"), ("rotation_order", "ypr"),
                                          ("yaw_axis", "up"), ("discrete_roll", 5), ("angle_scale", "grad"),
                                          ("distance_scale", None)])
def test_a_bad_reading_is_one_line_naming_the_choices(tmp_path, field, value):
    from typer.testing import CliRunner

    from mav.cli import app

    f = tmp_path / "exp.toml"
    f.write_text(f"[scenario]\n{field} = {json.dumps(value) if value is not None else '[]'}\n")
    r = CliRunner().invoke(app, ["evolve", "--config", str(f), "--out", str(tmp_path / "run")])
    assert r.exit_code == 2 and "Traceback" not in r.output
    lines = [x for x in r.output.splitlines() if x.strip()]
    assert len(lines) == 1 and field in lines[0], r.output
    assert all(c in lines[0] for c in READINGS[field]), lines[0]
    assert not (tmp_path / "run").exists()


# ----------------------------------------------------------------------------- one field at a time


def _fly(arch_n, rotations, pos=(500, 300, 750), az=0.0, target=(900, 300, 1400), **sc):
    arch = Architecture.from_number(arch_n)
    scen = Scenario(**sc)
    g = constant_genome(arch, scen.n_inputs, rotations, False)
    return simulate(g, scen, arch, starts([[pos]], [[az]], [target]), record=True)


def _frame(rec, t):
    f = rec.mav[0, 0, t, K.R_FWD:K.R_FWD + 3]
    u = rec.mav[0, 0, t, K.R_UP:K.R_UP + 3]
    return f, u, np.cross(f, u)


def _bank_deg(rec, t):
    f, u, r = _frame(rec, t)
    return math.degrees(math.atan2(-r[1], u[1]))


def test_roll_coupling_shared_limit_clips_the_sum_to_the_largest_rotation():
    """Yaw 0.5 and roll 0.99 of 1 degree: added, 1.49 degrees of right bank a step; shared, 1.0."""
    _, added = _fly(5, (0.5, 0.0, 0.99))
    _, shared = _fly(5, (0.5, 0.0, 0.99), roll_coupling="shared_limit")
    assert _bank_deg(added, 10) == pytest.approx(14.9, rel=0.02)
    assert _bank_deg(shared, 10) == pytest.approx(10.0, rel=0.02)
    # and a negative sum is clipped from below: yaw -0.5, roll -0.99 banks left (right wing up) at 1 degree
    _, left = _fly(5, (-0.5, 0.0, -0.99), roll_coupling="shared_limit")
    assert _bank_deg(left, 10) == pytest.approx(-10.0, rel=0.02)


def test_roll_coupling_shared_limit_leaves_a_sum_within_the_limit_alone():
    """Yaw 0.5 without commanded roll: the automatic roll (0.5 degrees, right wing down) fits the limit."""
    _, added = _fly(5, (0.5, 0.0, 0.0))
    _, shared = _fly(5, (0.5, 0.0, 0.0), roll_coupling="shared_limit")
    assert _bank_deg(shared, 10) > 0 and np.array_equal(added.mav, shared.mav)


def _one_step(order, yaw_deg, pitch_deg, roll_deg, yaw_axis=YAW_BODY, frame=None):
    f, u, r = frame if frame is not None else ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (-1.0, 0.0, 0.0))
    out = rotate_reading(*f, *u, *r, math.radians(yaw_deg), math.radians(pitch_deg), math.radians(roll_deg),
                         order, yaw_axis)
    return np.array(out[0:3]), np.array(out[3:6]), np.array(out[6:9])


def test_rotation_at_lists_each_order_of_the_readings():
    names = ("yaw", "pitch", "roll")
    for code, order in enumerate(READINGS["rotation_order"]):
        assert "_".join(names[rotation_at(code, k)] for k in range(3)) == order


def test_rotation_order_pitch_first_then_yaw_turns_about_the_pitched_up_vector():
    """Heading +Z, yaw +90 and pitch +90 in one step: yaw first points the nose right (-X) and then
    up (+Y); pitch first points it up, and the yaw about the pitched up vector (-Z) turns it to the
    right wing, -X."""
    ypr = READINGS["rotation_order"].index("yaw_pitch_roll")
    pyr = READINGS["rotation_order"].index("pitch_yaw_roll")
    f, _, _ = _one_step(ypr, 90, 90, 0)
    assert np.allclose(f, [0, 1, 0], atol=1e-12)
    f, u, _ = _one_step(pyr, 90, 90, 0)
    assert np.allclose(f, [-1, 0, 0], atol=1e-12) and np.allclose(u, [0, 0, -1], atol=1e-12)


def test_rotation_order_roll_first_makes_the_yaw_bank_the_turn_differently():
    """Roll 90 then yaw 90 (roll_yaw_pitch): the right wing now points down, so the yaw about the
    rolled up vector turns the nose down; yaw first, then roll, turns it right and keeps it level."""
    ryp = READINGS["rotation_order"].index("roll_yaw_pitch")
    ypr = READINGS["rotation_order"].index("yaw_pitch_roll")
    f, _, _ = _one_step(ypr, 90, 0, 90)
    assert np.allclose(f, [-1, 0, 0], atol=1e-12)
    f, u, _ = _one_step(ryp, 90, 0, 90)
    # roll +90 lowers the right wing: r = -X becomes -Y, u becomes -X; yaw towards r: nose down
    assert np.allclose(f, [0, -1, 0], atol=1e-12) and np.allclose(u, [-1, 0, 0], atol=1e-12)


@pytest.mark.parametrize("order", READINGS["rotation_order"])
def test_each_order_keeps_the_sign_conventions_of_single_rotations(order):
    code = READINGS["rotation_order"].index(order)
    for angles in ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0)):
        assert np.array_equal(np.array(_one_step(code, *angles)), np.array(_one_step(0, *angles)))
    f, _, _ = _one_step(code, 1.0, 0, 0)
    assert f[0] < 0  # nose right: towards the right wing, -X for heading +Z
    f, _, _ = _one_step(code, 0, 1.0, 0)
    assert f[1] > 0  # nose up
    _, _, r = _one_step(code, 0, 0, 1.0)
    assert r[1] < 0  # right wing down


def test_rotation_order_changes_a_flight_with_pitch_and_roll():
    res0, rec0 = _fly(5, (0.6, 0.4, -0.3))
    res1, rec1 = _fly(5, (0.6, 0.4, -0.3), rotation_order="roll_pitch_yaw")
    assert not np.allclose(rec0.mav[0, 0, 300, K.R_POS:K.R_POS + 3], rec1.mav[0, 0, 300, K.R_POS:K.R_POS + 3])


def test_world_yaw_turns_a_banked_mav_about_the_vertical():
    """A MAV banked 30 degrees (right wing down) yaws right by 10 degrees: about the world vertical
    its nose stays level and turns right as seen from above; about its own up vector it also drops."""
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    banked = ((0.0, 0.0, 1.0), (-s, c, 0.0), (-c, -s, 0.0))  # heading +Z, right wing -X and down
    f, u, r = _one_step(0, 10, 0, 0, YAW_WORLD, banked)
    assert f[1] == pytest.approx(0.0, abs=1e-15)  # the nose stays level
    assert f[0] < 0 and math.degrees(math.atan2(-f[0], f[2])) == pytest.approx(10.0)  # right, seen from above
    assert math.degrees(math.atan2(-r[1], u[1])) == pytest.approx(30.0)  # the bank is kept
    fb, _, _ = _one_step(0, 10, 0, 0, YAW_BODY, banked)
    assert fb[1] < -0.05  # about the body's up vector the nose drops


def test_world_yaw_is_body_yaw_for_a_level_mav():
    for yaw in (0.3, -1.0, 45.0):
        a = np.array(_one_step(0, yaw, 0, 0, YAW_WORLD))
        b = np.array(_one_step(0, yaw, 0, 0, YAW_BODY))
        assert np.allclose(a, b, atol=1e-15)


def test_world_yaw_keeps_the_altitude_of_a_rolling_mav_without_pitch_output():
    """Arch 5 with yaw and roll but no pitch command: with world yaw the nose never leaves the horizon."""
    _, body = _fly(5, (0.5, 0.0, 0.5), yaw_roll_coupling=0.0)
    _, world = _fly(5, (0.5, 0.0, 0.5), yaw_roll_coupling=0.0, yaw_axis="world")
    yb = body.mav[0, 0, :400, K.R_POS + 1]
    yw = world.mav[0, 0, :400, K.R_POS + 1]
    assert np.ptp(yw) < 1e-9 and np.ptp(yb) > 10.0


def _sense(scenario, arch_n, up, right, target=(500.0, 300.0, 900.0), fwd=(0.0, 0.0, 1.0)):
    p = kernel_params(scenario, Architecture.from_number(arch_n))
    x = np.zeros((1, 4))
    d = K.sense(np.array([[500.0, 300.0, 700.0]]), np.array([fwd]), np.array([up]), np.array([right]), 0,
                np.array(target), x, p)
    return x[0], d


def _banked(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return (-s, c, 0.0), (-c, -s, 0.0)  # up, right: right wing down by deg (heading +Z)


@pytest.mark.parametrize("bank, sign, levels", [(0.5, 0.0, 0.0), (10.0, 1.0, 0.5), (45.0, 1.0, 0.5),
                                               (60.0, 1.0, 1.0), (-10.0, -1.0, -0.5), (-120.0, -1.0, -1.0),
                                               (180.0, 1.0, 1.0)])
def test_discrete_roll_levels5_halves_a_bank_of_up_to_45_degrees(bank, sign, levels):
    x, _ = _sense(Scenario(), 5, *_banked(bank))
    assert x[2] == sign
    x5, _ = _sense(Scenario(discrete_roll="levels5"), 5, *_banked(bank))
    assert x5[2] == levels and x5[0] == x[0] and x5[1] == x[1] and x5[3] == x[3]


def test_angle_scale_gives_the_continuous_angles_in_the_chosen_unit():
    """A target 90 degrees to the right (heading +Z, target at -X), 30 degrees of right bank."""
    up, right = _banked(30.0)
    target = (400.0, 300.0, 700.0)
    x, _ = _sense(Scenario(), 6, up, right, target)
    assert x[0] == pytest.approx(0.5) and x[2] == pytest.approx(30 / 180)
    x, _ = _sense(Scenario(angle_scale="radians"), 6, up, right, target)
    assert x[0] == pytest.approx(math.pi / 2) and x[2] == pytest.approx(math.radians(30))
    x, _ = _sense(Scenario(angle_scale="degrees"), 6, up, right, target)
    assert x[0] == pytest.approx(90.0) and x[2] == pytest.approx(30.0)
    xd, _ = _sense(Scenario(angle_scale="degrees"), 5, up, right, target)  # discrete inputs: signs still
    assert list(xd[:3]) == [1.0, 0.0, 1.0]


def test_distance_scale_gives_the_continuous_distance_in_the_chosen_unit():
    sc = Scenario()
    x, d = _sense(sc, 6, (0, 1, 0), (-1, 0, 0))
    assert d == 200.0 and x[3] == 200.0 / sc.world.diagonal_gu
    x, _ = _sense(Scenario(distance_scale="gu"), 6, (0, 1, 0), (-1, 0, 0))
    assert x[3] == 200.0
    x, _ = _sense(Scenario(distance_scale="target_radius"), 6, (0, 1, 0), (-1, 0, 0))
    assert x[3] == pytest.approx(200.0 / 15.0)
    x, _ = _sense(Scenario(distance_scale="gu"), 5, (0, 1, 0), (-1, 0, 0))  # discrete: within radius or not
    assert x[3] == 0.0


def test_the_envs_name_and_bound_the_observations_by_the_readings():
    arch = Architecture.from_number(6)
    sc = Scenario(angle_scale="degrees", distance_scale="gu")
    assert observation_names(sc, arch) == ("psi_deg", "theta_deg", "phi_deg", "distance_gu")
    space = observation_space(sc, arch)
    assert list(space.low) == pytest.approx([-180.0, -180.0, -180.0, 0.0])
    assert space.high[3] == pytest.approx(sc.world.diagonal_gu)
    default = observation_space(Scenario(), arch)
    assert list(default.low) == [-1.0, -1.0, -1.0, 0.0] and list(default.high) == [1.0] * 4
    assert observation_names(Scenario(discrete_roll="levels5"), Architecture.from_number(5))[2] == "phi_level"


# ----------------------------------------------------------------------------- properties

unit = st.floats(-1.0, 1.0, allow_nan=False)
angle = st.floats(-5.0, 5.0, allow_nan=False)


def _attitude(a, b, c):
    """A random orthonormal frame (f, u, r = f x u) from three angles."""
    def rot(axis, t):
        axis = np.asarray(axis, float)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        return np.eye(3) + math.sin(t) * k + (1 - math.cos(t)) * (k @ k)
    m = rot([0, 1, 0], a) @ rot([1, 0, 0], b) @ rot([0, 0, 1], c)
    f, u = m @ [0, 0, 1.0], m @ [0, 1.0, 0]
    return f, u, np.cross(f, u)


@settings(max_examples=200, deadline=None)
@given(st.floats(-3.2, 3.2), st.floats(-1.5, 1.5), st.floats(-3.2, 3.2), angle, angle, angle,
       st.integers(0, 5), st.integers(0, 1))
def test_every_order_and_yaw_axis_keeps_the_frame_orthonormal(a, b, c, yaw, pitch, roll, order, yaw_axis):
    f, u, r = _attitude(a, b, c)
    f2, u2, r2 = _one_step(order, yaw, pitch, roll, yaw_axis, (tuple(f), tuple(u), tuple(r)))
    m = np.stack([f2, u2, r2])
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12) and np.allclose(np.cross(f2, u2), r2, atol=1e-12)
    if yaw_axis == 1 and pitch == 0 and roll == 0:  # about the vertical: elevations do not change
        assert f2[1] == pytest.approx(f[1], abs=1e-12) and u2[1] == pytest.approx(u[1], abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(-3.2, 3.2), st.floats(-1.5, 1.5), st.floats(-3.2, 3.2),
       st.tuples(st.floats(-400, 400), st.floats(-290, 290), st.floats(-600, 600)))
def test_scales_and_levels_are_the_default_inputs_rescaled(a, b, c, offset):
    f, u, r = _attitude(a, b, c)
    target = tuple(np.array([500.0, 300.0, 700.0]) + offset)
    base, d = _sense(Scenario(), 6, tuple(u), tuple(r), target, tuple(f))
    for scale, k in (("radians", math.pi), ("degrees", 180.0)):
        x, _ = _sense(Scenario(angle_scale=scale), 6, tuple(u), tuple(r), target, tuple(f))
        assert np.allclose(x[:3], base[:3] * k, rtol=1e-12, atol=1e-12) and x[3] == base[3]
    x, _ = _sense(Scenario(distance_scale="gu"), 6, tuple(u), tuple(r), target, tuple(f))
    assert x[3] == d and np.array_equal(x[:3], base[:3])
    sign, _ = _sense(Scenario(), 5, tuple(u), tuple(r), target, tuple(f))
    lev, _ = _sense(Scenario(discrete_roll="levels5"), 5, tuple(u), tuple(r), target, tuple(f))
    assert lev[2] in (-1.0, -0.5, 0.0, 0.5, 1.0) and np.sign(lev[2]) == sign[2]
    assert np.array_equal(lev[[0, 1, 3]], sign[[0, 1, 3]])
    phi = math.degrees(math.atan2(-r[1], u[1]))
    if abs(abs(phi) - 45.0) > 1e-6 and sign[2] != 0:
        assert abs(lev[2]) == (0.5 if abs(phi) < 45.0 else 1.0)


@settings(max_examples=100, deadline=None)
@given(unit, unit, unit, st.floats(0.5, 30.0), st.floats(-3.0, 3.0))
def test_shared_limit_never_rolls_beyond_the_largest_rotation(yaw_out, pitch_out, roll_out, max_deg, coupling):
    sc = Scenario(roll_coupling="shared_limit", max_rotation_deg=max_deg, yaw_roll_coupling=coupling)
    p = kernel_params(sc, Architecture.from_number(5))
    out = fly_outputs(yaw_out, pitch_out, roll_out, p, 500.0, 300.0, 700.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0,
                      -1.0, 0.0, 0.0)
    u, r = np.array(out[6:9]), np.array(out[9:12])
    # from level, yaw then pitch then roll: the bank is the roll of this step
    bank = math.degrees(math.atan2(-r[1], u[1]))
    want = max(-max_deg, min(max_deg, roll_out * max_deg + coupling * yaw_out * max_deg))
    assert bank == pytest.approx(want, abs=1e-6 * max(1.0, max_deg))


# ----------------------------------------------------------------------------- kernel == reference


# Flights are compared up to the first step whose angles come within this of a jump of an input:
# there the input is rounding's choice (e.g. a MAV pitched over the top with its wings level, under
# world yaw, reads a bank of +-180 degrees by the sign of a rounding error), not the model's.
EDGE_DEG = 1e-7


def _reading(field, value):
    """The scenario of one reading. Under shared_limit a saturated roll from level banks by exactly
    max_rotation_deg, which is the default dead band: the dead band moves off it (0.7 degrees)."""
    return Scenario(**{field: value}, **({"deadband_deg": 0.7} if field == "roll_coupling" else {}))


@pytest.mark.parametrize("field, value", ALTERNATIVES)
@pytest.mark.parametrize("n", [3, 4, 5, 6, 12])
def test_kernel_matches_reference_in_every_reading(field, value, n):
    arch = Architecture.from_number(n)
    rng = np.random.default_rng(n)
    g = rng.uniform(-3, 3, (3, genome_length(arch, 4)))
    g[:, -1] = -30.0  # the end unit stays quiet: long flights to compare
    assert _compare(_reading(field, value), arch, g, n_epochs=4, edge_deg=EDGE_DEG) >= 3 * 4 * 40


@pytest.mark.parametrize("field, value", ALTERNATIVES)
def test_kernel_matches_reference_in_every_reading_on_pursuit_and_evasion(field, value):
    arch = Architecture.from_number(5)
    assert _compare(_reading(field, value), arch, pursuit_genome(arch)[None, :], edge_deg=EDGE_DEG) >= 6 * 40
    evasive = Scenario(kind="evasive", target_speed_fraction=0.5, **{field: value})
    assert _compare(evasive, arch, pursuit_genome(arch)[None, :], edge_deg=EDGE_DEG) >= 6 * 40


def test_kernel_matches_reference_with_every_alternative_at_once():
    for n in (5, 6):
        arch = Architecture.from_number(n)
        sc = Scenario(roll_coupling="shared_limit", rotation_order="pitch_roll_yaw", yaw_axis="world",
                      discrete_roll="levels5", angle_scale="degrees", distance_scale="target_radius",
                      deadband_deg=0.7)
        g = np.random.default_rng(7).uniform(-3, 3, (3, genome_length(arch, 4)))
        g[:, -1] = -30.0
        assert _compare(sc, arch, g, n_epochs=4, edge_deg=EDGE_DEG) >= 3 * 4 * 40


# ----------------------------------------------------------------------------- the envs' stepper


@pytest.mark.parametrize("n, readings", [
    (5, {"roll_coupling": "shared_limit", "rotation_order": "roll_pitch_yaw", "yaw_axis": "world",
         "discrete_roll": "levels5"}),
    (6, {"rotation_order": "pitch_roll_yaw", "yaw_axis": "world", "angle_scale": "degrees", "distance_scale": "gu"}),
])
def test_the_vector_env_flies_a_reading_as_the_kernel_does(n, readings):
    """The per-step entry point (the Gymnasium envs) under other readings equals the batch kernel, bit for bit."""
    import gymnasium

    import mav.envs as E
    from mav.shared.evaluate import evaluation_starts

    arch = Architecture.from_number(n)
    exp = Experiment(scenario=Scenario(energy_steps=400, **readings), architecture=arch)
    g = pursuit_genome(arch, gain=2.0) if n == 5 else np.random.default_rng(3).uniform(-1, 1, genome_length(arch, 4))
    if n == 6:
        g[12:16], g[-1] = 0.0, -30.0  # the end unit (row 3 of W, its bias last) stays quiet
    ind = make_individual(exp, g)
    epochs = 12
    st = evaluation_starts(exp, epochs=epochs, seed=2)
    res, _ = simulate(g, exp.scenario, arch, st)
    env = gymnasium.make_vec("mav/Static-v0", num_envs=epochs, vectorization_mode="vector_entry_point",
                             arch=arch, scenario=exp.scenario)
    policy = E.ChampionPolicy(ind, batch=epochs)
    obs, _ = env.reset(options={"starts": st})
    first = np.zeros(epochs, dtype=bool)
    ending = np.zeros(epochs, dtype=int)
    steps = np.zeros(epochs, dtype=int)
    while not first.all():
        assert all(env.single_observation_space.contains(o) for o in obs[~first])
        obs, _, terminated, _, info = env.step(policy(obs))
        new = terminated & ~first
        ending[new] = info["ending"][new]
        steps[new] = info["steps"][new]
        first |= terminated
    np.testing.assert_array_equal(ending, res.ending[0, :, 0])
    np.testing.assert_array_equal(steps, res.steps[0, :, 0])
    assert steps.sum() > epochs * 50
