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
from tests.helpers import OTHER_READINGS, OTHER_UNITS, constant_genome, pursuit_genome, starts
from tests.shared import golden
from tests.shared.test_reference_match import _compare

ROOT = Path(__file__).resolve().parents[2]
DEFAULTS = {k: v[0] for k, v in READINGS.items()}
ALTERNATIVES = [(k, v) for k, choices in READINGS.items() for v in choices[1:]]

# golden.digest of every case and golden.individual_digest of every shipped file (``python -m
# tests.shared.golden``): the defaults must give these bits. First computed on the kernel before the
# readings existed (commit 60fa2dc); computed again when the kernel's sin/cos, tanh and atan2 became
# its own polynomials (docs/model.md §12), which moved the results by rounding.
GOLDEN = {
    "static1": "1b1125197ea9f52f8c5919f323154e290cb447a9305e9f044d9a976dad9773b1",
    "static2": "d6672e935f16b8f2b9272302a9f0441d23141d528a059e4c979313778ed836b7",
    "static3": "e8497c56e0cd7e71e58d625ae83362f9f8d25aab61bd2729209b515fc1206b8a",
    "static4": "b82ff0fa762287732954c0ec4fb4a21a12e5f43a9dbde27e57c991c8b0d1304c",
    "static5": "c1c6cd73dd572f02f7f4d00d8886942df2c548b97253f459820ffc9b78b09d89",
    "static6": "f889fde4950b11e1451b58e39e02cac5e60c9ca9480eb38fb71adaeaeb43faf4",
    "static7": "81533cf7e301a94e0c76ed5fcacd46132ad9cdd4ba9909090a25d3c13e5794b7",
    "static8": "b9e210d40abbe232b501cd77d51ef05d8a3fb12017af321fafa0188b80bbf9ee",
    "static9": "20609ad63b9167ed5affdad8e163dd5510ff33f951286c848e44ecc07e2a6461",
    "static10": "ed450d295107fa5791f0804b61964b2bdf71ad68b18e32a513e125c0004444e5",
    "static11": "7c3f0ae9d7c2c4f7044a3a7656df57c4bb37ff30a4b36de7e0811cd0f5c1f541",
    "static12": "4204c1950997cdadacdb766e1b861b6ce60d2c0c867b5e73861f8ea90da9fa6b",
    "static13": "12e02a3ad2c26bc640e49910b6b46dbcf102db253d57435fb0c31151db4e6a60",
    "static14": "56cc464687f64b7b06322fa28ea50fa07661fc5f1e241ba111aa01d2ce5d5709",
    "static15": "36c35a782928ff9f372a23ace05ff667ed7193072002a2e7c2ff04917d835041",
    "static16": "3747936d13c23202b395ce5c21bfbf386ce325d0f9fc75c036a6d03b33b4eb9c",
    "static17": "411716c15bf09b74536b135d88ef211e54d49c5d166b19dca70b08ae9e65b004",
    "static18": "6393eec418af9ba5914d8cc94ca49eda2889145d5f7e1cd6d8d0e9b97e7c4cb5",
    "static19": "4bad1cc096343ac36c37ffea9b2c7b6bd5217523c54fdf57cc161327fd628e92",
    "static20": "b0a6e27c6b2e3aafde11992c96cc53581cfd5939ce4bbb43f7daa50aad529aea",
    "static21": "88b06fb530ec8d30cbd6bb7cf5684b47a534dc354a7e0b5999049af44acf754b",
    "static22": "6f0f0b484edf0a1d23332b8989f8e7f844a5b85a3a6b3717861c9bddcc351353",
    "static23": "31dac62bd026cb3b31f06f1a072da35ecda6a381418daceb8a70c9801b8b1965",
    "static24": "5bfc8588271442e19aaef4d5fd5c0fa8201b3a673088c9a0b951ce6c791aee0f",
    "evasive5": "c1c6cd73dd572f02f7f4d00d8886942df2c548b97253f459820ffc9b78b09d89",
    "evasive6": "f889fde4950b11e1451b58e39e02cac5e60c9ca9480eb38fb71adaeaeb43faf4",
    "evasive11": "7c3f0ae9d7c2c4f7044a3a7656df57c4bb37ff30a4b36de7e0811cd0f5c1f541",
    "evasive12": "4204c1950997cdadacdb766e1b861b6ce60d2c0c867b5e73861f8ea90da9fa6b",
    "team1": "1204d2e14f4fe6e429ee560f79cd614a41ade0533b5e94d0a33c2a93136f455a",
    "team5": "b1f9d60137e0f21c762ea2bf70219316a0a765a1c23d3a30bd1ef99600c6eba4",
    "team6": "d33ae629ef480fed1c427f53953170730bc48b2079473c80b90d97cc4affaf96",
    "team12": "17fcc76f6dded1d1ef9d137f668e7f90db091b61ab9859174e92bb8ec7d13829",
}
GOLDEN_INDIVIDUALS = {
    "saved_individuals/evasive_third_arch5.json": "91f5b8d0c45478254fdaf33f10521d81a106635ba8e174b71f68ba9b2d1f360b",
    "saved_individuals/static_arch1.json": "7d53bc1aa503c5fada0c61e6c47bd1eee26671f13408db665fe97d1dec7c42fd",
    "saved_individuals/static_arch11.json": "d72424310b50208865dca922da28530cdef52733b15e869f2442a9da41d24e2d",
    "saved_individuals/static_arch5.json": "72d1839d35f102682369f7af010853274d28b51bc0de6a6a49a69fc05459f326",
    "saved_individuals/team_arch1.json": "b077070b5e5647273dd4b28d8b11ee75006490b315075cc83c7934c574c80f7e",
    "saved_individuals/team_arch5_cmaes.json": "790d877905ff98f8e10d68adb2e0c5734419305d264a835e012f6c97a4bdad26",
    "src/mav/shared/data/evolved_evasive_arch5.json": "91f5b8d0c45478254fdaf33f10521d81a106635ba8e174b71f68ba9b2d1f360b",
    "src/mav/shared/data/evolved_static_arch5.json": "72d1839d35f102682369f7af010853274d28b51bc0de6a6a49a69fc05459f326",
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
                         order, yaw_axis, True, True)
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
# the quick loop flies both input kinds with a roll (5 discrete, 6 continuous); CI adds the
# architectures without roll (3, 4) and a hidden layer (12)
@pytest.mark.parametrize("n", [pytest.param(3, marks=pytest.mark.slow), pytest.param(4, marks=pytest.mark.slow),
                               5, 6, pytest.param(12, marks=pytest.mark.slow)])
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


@pytest.mark.parametrize("n, readings", [(5, OTHER_READINGS), (6, OTHER_UNITS)])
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


@pytest.mark.parametrize("arch, reading, unused", [
    (5, {"angle_scale": "radians"}, ("angle_scale",)), (5, {"distance_scale": "gu"}, ("distance_scale",)),
    (6, {"discrete_roll": "levels5"}, ("discrete_roll",)), (6, {"angle_scale": "radians"}, ()),
    (5, {"discrete_roll": "levels5"}, ()), (5, {"roll_coupling": "shared_limit"}, ()),
])
def test_a_reading_the_architecture_does_not_read_is_named_and_mav_evolve_warns(arch, reading, unused, tmp_path):
    """Audit defect 14 (docs/model.md §10.8): the continuous scales on a discrete architecture and
    discrete_roll on a continuous one change nothing; they stay allowed (studies/readings.toml runs
    every architecture under each reading) and mav evolve says so in one warning line."""
    from typer.testing import CliRunner

    from mav.cli import app

    exp = build_experiment({"scenario": reading}, arch=arch)
    assert exp.unused_readings == unused
    staged = build_experiment({"stages": [{"scenario": reading, "generations": 1}]}, arch=arch)
    assert staged.unused_readings == unused  # a stage's reading counts too
    if not unused and reading != {"angle_scale": "radians"}:
        return  # mav evolve is run where it warns, and once where it must not (a reading of its own
        # on the lanes would compile for 8 s)
    cfg = tmp_path / "exp.toml"
    cfg.write_text("generations = 1\nepochs = 1\nvalidation_epochs = 2\n[scenario]\n"
                   + "".join(f'{k} = "{v}"\n' for k, v in reading.items()))
    r = CliRunner().invoke(app, ["evolve", "--config", str(cfg), "--arch", str(arch), "--out", str(tmp_path / "r"),
                                 "--quiet"])
    assert r.exit_code == 0, r.output
    warned = [ln for ln in r.output.splitlines() if ln.startswith("warning: ")]
    assert warned == [f"warning: {n} does not affect {exp.architecture.input} input (docs/model.md §10.8): "
                      f"this run flies as with its default" for n in unused]
