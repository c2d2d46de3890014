"""The city (docs/model.md §11): exact rays and crashes, starts clear of buildings, kernel = reference."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.errors import MavError
from mav.shared.kernel.city import NO_HIT, cast_many, city_arrays
from mav.shared.network import genome_length
from mav.shared.scenarios.base import World
from mav.shared.scenarios.city import City, clear_points
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate
from tests.helpers import starts
from tests.shared.reference import reference_cast, reference_epoch


def _random_layout(rng: np.random.Generator, n: int, size=(1000.0, 600.0, 1500.0)) -> tuple:
    """Up to ``n`` non-overlapping boxes anywhere (not aligned to any grid), some touching."""
    out: list[tuple] = []
    for _ in range(4 * n):
        if len(out) >= n:
            break
        sx, sz = rng.uniform(3, 120, 2)
        x, z = rng.uniform(0, size[0] - sx), rng.uniform(0, size[2] - sz)
        if out and rng.random() < 0.2:  # touch the previous box's +x face exactly
            px, pz, psx, psz, _ = out[-1]
            x, z = px + psx, pz
            if x + sx > size[0] or z + sz > size[2]:
                continue
        cand = (x, z, sx, sz, rng.uniform(5, size[1]))
        if all(not (x < b[0] + b[2] and b[0] < x + sx and z < b[1] + b[3] and b[1] < z + sz) for b in out):
            out.append(cand)
    return tuple(out)


def _world(buildings, cell=25.0, ray_range=200.0) -> World:
    return World(city=City(buildings=buildings, cell_gu=cell, ray_range_gu=ray_range))


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _check_rays(world: World, origins, dirs, tmax):
    got = cast_many(origins, dirs, tmax, city_arrays(world, 2.0))
    b = world.buildings()
    for o, d, t in zip(origins, dirs, got, strict=True):
        ref = reference_cast(o, d, tmax, b)
        if ref is None:
            assert t == NO_HIT, (o, d, t)
        else:
            assert t == pytest.approx(ref, abs=1e-9), (o, d, t, ref)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(0, 60), cell=st.sampled_from([7.0, 25.0, 60.0, 333.0]),
       tmax=st.sampled_from([2.0, 50.0, 200.0, 900.0]))
def test_rays_match_brute_force_on_random_cities_and_poses(seed, n, cell, tmax):
    rng = np.random.default_rng(seed)
    world = _world(_random_layout(rng, n), cell=cell, ray_range=max(tmax, 1.0))
    m = 300
    origins = rng.uniform([0, 0, 0], [1000, 600, 1500], (m, 3))
    dirs = _unit(rng.normal(size=(m, 3)))
    # axis-aligned, horizontal and vertical rays, and origins on cell edges and box faces
    dirs[:40] = np.eye(3)[rng.integers(0, 3, 40)] * rng.choice([-1.0, 1.0], (40, 1))
    dirs[40:80, 1] = 0.0
    dirs[40:80] = _unit(dirs[40:80])
    origins[80:120, 0] = np.round(origins[80:120, 0] / cell) * cell
    b = world.buildings()
    if len(b):
        k = rng.integers(0, len(b), 40)
        origins[120:160, 0] = b[k, 0] + b[k, 2]  # on a +x face's plane
    _check_rays(world, origins, dirs, tmax)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), density=st.floats(0.0, 1.0), street=st.floats(0.0, 80.0))
def test_rays_match_brute_force_in_generated_cities(seed, density, street):
    world = World(city=City(seed=seed, density=density, street_width_gu=street, plaza_fraction=0.0))
    rng = np.random.default_rng(seed)
    origins = rng.uniform([0, 0, 0], [1000, 300, 1500], (300, 3))
    dirs = _unit(rng.normal(size=(300, 3)) * [1.0, 0.2, 1.0])
    _check_rays(world, origins, dirs, 200.0)


def test_a_face_met_exactly_at_the_end_of_a_ray_or_a_move_is_a_hit():
    world = _world(((500.0, 500.0, 100.0, 100.0, 300.0),))
    arrays = city_arrays(world, 2.0)
    o = np.array([[499.0, 100.0, 550.0], [498.0, 100.0, 550.0]])
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(cast_many(o, d, 1.0, arrays), [1.0, NO_HIT])
    np.testing.assert_array_equal(cast_many(o, d, 2.0, arrays), [1.0, 2.0])


def test_a_move_clipping_a_corner_between_two_steps_is_a_crash_on_that_step():
    # a building whose (x_min, z_min) corner the MAV cuts: both ends of the move are outside it
    world = _world(((100.0, 100.0, 10.0, 10.0, 50.0),))
    sc = Scenario(world=world)
    arch = Architecture.from_number(3)
    f = _unit([1.0, 0.0, -1.0])  # azimuth 135 degrees
    before = np.array([99.5, 20.0, 101.2])
    after = before + 2 * f
    assert before[0] < 100 and after[2] < 100  # neither end of the move is in the building
    assert reference_cast(before, f, 2.0, world.buildings()) is not None
    # a straight flight that makes that move as its 31st
    p0 = before - 30 * 2 * f
    g = np.zeros(genome_length(arch, sc.n_inputs))
    g[-1] = -1.0  # the end unit stays off; every rotation output is 0
    res, rec = simulate(g, sc, arch, starts([[p0]], [[135.0]], [[800.0, 300.0, 1200.0]]), record=True)
    assert K.ENDING_NAMES[res.ending[0, 0, 0]] == "crashed"
    assert res.steps[0, 0, 0] == 31
    assert np.allclose(rec.pos_world[0, 0, 30], before)
    hit = rec.pos_world[0, 0, 31]  # the MAV stops where it met the building
    assert 100 <= hit[0] <= 110 and 100 <= hit[2] <= 110
    assert np.linalg.norm(hit - before) < 2.0


@pytest.mark.parametrize("city", [True, False])
def test_reaching_the_ground_is_a_crash_in_a_city_and_leaving_the_box_without_one(city):
    arch = Architecture.from_number(3)
    sc = Scenario(world=World(city=City(buildings=())) if city else World())
    g = np.zeros(genome_length(arch, sc.n_inputs))
    g[-2] = -30.0  # pitch bias: the nose goes down a degree a step, a loop that reaches Y = 0
    g[-1] = -1.0
    res, rec = simulate(g, sc, arch, starts([[[500.0, 150.0, 700.0]]], [[0.0]], [[500.0, 300.0, 100.0]]), record=True)
    assert K.ENDING_NAMES[res.ending[0, 0, 0]] == ("crashed" if city else "left_box")
    last = rec.pos_world[0, 0, res.steps[0, 0, 0]]
    assert (last[1] == pytest.approx(0.0, abs=1e-9)) if city else last[1] < 0


# the quick loop: the simplest network (1) and one with memory (15); CI adds 4, 9 and 10
@pytest.mark.parametrize("n", [1, *(pytest.param(n, marks=pytest.mark.slow) for n in (4, 9, 10)), 15])
def test_kernel_matches_reference_in_a_city(n):
    arch = Architecture.from_number(n)
    sc = Scenario(world=World(city=City(seed=3, density=0.9, height_max_gu=500.0)), start_margin_gu=30.0)
    st_ = sample_starts(sc, arch, 6, stream(5, 2))
    rng = np.random.default_rng(n)
    P = 3
    g = rng.uniform(-3, 3, (P, genome_length(arch, sc.n_inputs)))
    g[:, -1] = -30.0
    res, rec = simulate(g, sc, arch, st_, record=True)
    E = st_.n_epochs
    crashes = 0
    for p in range(P):
        for e in range(E):
            ref_pos, _, ref_end = reference_epoch(g[p], sc, arch, st_.mav_pos[e, 0], st_.mav_azimuth_rad[e, 0],
                                                  st_.target_pos[e], st_.target_seed[e], 400)
            k = rec.pos_world[p * E + e, 0, : len(ref_pos)]
            assert np.allclose(k, ref_pos, atol=1e-6), (p, e)
            if ref_end != "still_flying":
                assert K.ENDING_NAMES[res.ending[p, e, 0]] == ref_end
            crashes += ref_end == "crashed"
    assert crashes > 0  # the comparison covered crashes


def test_starts_and_targets_keep_their_clearance():
    sc = Scenario(world=World(city=City(seed=1, density=1.0, plaza_fraction=0.0)))
    for arch in (Architecture.from_number(1), Architecture.from_number(10)):
        s = sample_starts(sc, arch, 400, stream(1, 2))
        b, city = sc.world.buildings(), sc.world.city
        assert clear_points(s.mav_pos.reshape(-1, 3), b, city.start_clearance_gu).all()
        assert clear_points(s.target_pos, b, city.target_clearance_gu, sc.target_radius_gu).all()
        assert not clear_points(s.mav_pos.reshape(-1, 3), b, city.start_clearance_gu + 200).all()


def test_generated_city_is_a_pure_function_of_its_seed():
    a = World(city=City(seed=4)).buildings()
    assert np.array_equal(a, World(city=City(seed=4)).buildings())
    assert not np.array_equal(a, World(city=City(seed=5)).buildings())
    assert 40 <= len(a) <= 140  # the default quarter: 5 x 7 blocks of up to 4 buildings


def test_no_city_passes_none_and_the_inputs_stay_four():
    sc = Scenario()
    assert sc.n_inputs == 4 and sc.n_rays == 0
    assert city_arrays(sc.world, 2.0) is None  # the kernel's city code is compiled only for a city
    assert Scenario(world=World(city=City())).n_inputs == 9


def _exp(city: dict) -> Experiment:
    from mav.evolver.experiment_options import build_experiment

    return build_experiment({"scenario": {"world": {"city": city}}})


@pytest.mark.parametrize("buildings, words", [
    ([[0, 0, 50, 50, 80], [40, 40, 50, 50, 80]], "buildings 0 and 1 overlap"),
    ([[0, 0, -5, 50, 80]], "size_x_gu -5 is not above 0"),
    ([[0, 0, 5, 50, 0]], "height_gu 0 is not above 0"),
    ([[990, 0, 50, 50, 80]], "is not inside the box"),
    ([[0, 0, 50, 50, 800]], "is not inside the box"),
])
def test_bad_buildings_are_one_line_errors(buildings, words, tmp_path):
    with pytest.raises(MavError) as e:
        _exp({"buildings": buildings})
    assert words in str(e.value) and "\n" not in str(e.value)
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"format": "mav-city", "buildings": buildings}))
    with pytest.raises(MavError) as e:
        _exp({"file": str(path)})
    assert words in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize("text, words", [
    ("{", "not valid JSON"),
    ('{"buildings": []}', "not a city layout"),
    ('{"format": "mav-city", "buildings": [[1, 2, 3]]}', "buildings.0"),
    ('{"format": "mav-city", "buildings": [[1, 2, 3, 4, "x"]]}', "buildings.0.4"),
])
def test_malformed_city_files_are_one_line_errors(text, words, tmp_path):
    path = tmp_path / "c.json"
    path.write_text(text)
    with pytest.raises(MavError) as e:
        _exp({"file": str(path)})
    assert words in str(e.value) and str(path) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(MavError, match="no such file"):
        _exp({"file": str(tmp_path / "missing.json")})


@pytest.mark.parametrize("world, city", [
    ({"size_x_gu": 1e6, "size_z_gu": 1e6}, {"seed": 1}),  # 25 M blocks: validation used to hang
    ({}, {"block_size_gu": 1.0, "street_width_gu": 0.0}),  # 6 M lots: used to ask for 18.6 GiB
    ({}, {"block_size_gu": 5e-324, "street_width_gu": 0.0}),  # more blocks than a float counts
    ({}, {"block_size_gu": 30.0, "street_width_gu": 0.0, "lots_per_side": 4}),  # 33 x 50 x 16 lots
])
def test_a_generated_city_too_big_to_bound_is_one_line_before_anything_is_generated(world, city, monkeypatch):
    """docs/model.md §11.1: a grid whose lots could hold more than 5,000 buildings is refused from
    its fields alone, naming them, without generating a single block."""
    import mav.shared.scenarios.city as C

    def never(*a, **k):
        raise AssertionError("generated")

    monkeypatch.setattr(C, "generate_buildings", never)
    from mav.evolver.experiment_options import build_experiment

    with pytest.raises(MavError) as e:
        build_experiment({"scenario": {"world": {**world, "city": city}}})
    text = str(e.value)
    assert "\n" not in text and "at most 5000" in text and "block_size_gu" in text and "lots_per_side" in text


def test_the_largest_generated_city_within_the_bound_still_loads():
    """5,000 lots exactly (50 x 25 blocks of 2 x 2) is allowed: the bound is on lots, not below it."""
    from mav.evolver.experiment_options import build_experiment
    from mav.shared.scenarios.city import check_grid

    city = {"block_size_gu": 20.0, "street_width_gu": 0.0, "density": 0.0}
    exp = build_experiment({"scenario": {"world": {"size_z_gu": 500.0, "city": city}}})
    assert check_grid(exp.scenario.world.city, 1000.0, 500.0) == (50, 25)
    with pytest.raises(MavError, match="could hold 5200 buildings"):  # one row of blocks more
        build_experiment({"scenario": {"world": {"size_z_gu": 520.0, "city": city}}})


def test_a_shared_champion_with_a_huge_generated_city_is_one_line_in_evaluate(tmp_path):
    """The same bound holds for the city of an individual file (mav evaluate, mav view)."""
    from mav.shared.individual import load_individual

    d = json.loads((Path(__file__).resolve().parents[2] / "saved_individuals" / "city_arch5.json").read_text())
    d["experiment"]["scenario"]["world"]["city"].update(block_size_gu=1.0, street_width_gu=0.0)
    path = tmp_path / "ind.json"
    path.write_text(json.dumps(d))
    with pytest.raises(MavError, match=r"ind.json: .*could hold 6e\+06 buildings, at most 5000"):
        load_individual(path)


def test_a_city_without_room_for_starts_is_a_one_line_error():
    with pytest.raises(MavError, match="no room for starts"):
        _exp({"buildings": [[0, 0, 1000, 1500, 590]]})


def test_the_shipped_quarter_loads_and_is_embedded_in_the_resolved_config():
    exp = _exp({"file": "business_quarter"})
    b = exp.scenario.world.city.buildings
    assert b is not None and len(b) >= 20
    again = Experiment.model_validate_json(exp.model_dump_json())
    assert again == exp and again.scenario.world.city.buildings == b


def test_a_city_champion_file_replays_without_its_layout_file(tmp_path):
    from mav.shared.evaluate import evaluate_individual
    from mav.shared.individual import load_individual, make_individual, save_individual

    lay = tmp_path / "lay.json"
    lay.write_text(json.dumps({"format": "mav-city", "buildings": [[300, 300, 80, 80, 200], [500, 700, 60, 90, 150]]}))
    exp = _exp({"file": str(lay)}).model_copy(update={"validation_epochs": 20})
    g = np.random.default_rng(0).uniform(-1, 1, exp.genome_length)
    path = save_individual(make_individual(exp, g), tmp_path / "ind.json")
    before = evaluate_individual(load_individual(path), epochs=20, seed=3)
    lay.unlink()
    after = evaluate_individual(load_individual(path), epochs=20, seed=3)
    assert before == after and "crashed" in after.endings


def test_ray_inputs_read_distance_over_range_and_one_when_clear():
    world = _world(((400.0, 600.0, 300.0, 100.0, 300.0),), ray_range=200.0)
    sc = Scenario(world=world)
    g = np.zeros(genome_length(Architecture.from_number(4), sc.n_inputs))
    g[-1] = -1.0
    # nose along +z at x = 550, 100 GU before the building's z_min face: the nose ray and the two
    # at 30 degrees meet that face, the two at 60 degrees pass beside the building
    st_ = starts([[[550.0, 150.0, 500.0]]], [[0.0]], [[100.0, 300.0, 1300.0]])
    for n, expect in ((4, [1.0, 100 / math.cos(math.radians(30)) / 200, 0.5, 100 / math.cos(math.radians(30)) / 200, 1.0]),
                      (3, [0.0, 1.0, 1.0, 1.0, 0.0])):
        _, rec = simulate(g, sc, Architecture.from_number(n), st_, record=True)
        assert np.allclose(rec.net[0, 0, 0, 4:9], expect)


def test_a_team_of_one_in_a_city_flies_as_the_static_target_does():
    """The team driver senses and crashes as the single-MAV driver: one MAV, the same fields, the
    team's two inputs (0 for a lone MAV before any hit) given zero weights."""
    city = City(seed=2, density=0.9)
    common = dict(world=World(city=city), speed_gu_per_step=2.0, energy_steps=1500, max_rotation_deg=1.0)
    static = Scenario(**common)
    team = Scenario(kind="team", team_size=1, **common)
    arch = Architecture.from_number(3)
    rng = np.random.default_rng(4)
    n_out = 3
    W = rng.uniform(-3, 3, (6, n_out, static.n_inputs))
    W[:, 2, :] = 0.0  # the end unit ...
    b = rng.uniform(-1, 1, (6, n_out))
    b[:, 2] = -1.0  # ... stays off: every epoch ends by crashing, leaving the box or energy
    g_static = np.concatenate([W.reshape(6, -1), b], axis=1)
    W_team = np.concatenate([W[:, :, :4], np.zeros((6, n_out, 2)), W[:, :, 4:]], axis=2)
    g_team = np.concatenate([W_team.reshape(6, -1), b], axis=1)
    st_ = sample_starts(static, arch, 8, stream(6, 2))
    a, _ = simulate(g_static, static, arch, st_)
    t, _ = simulate(g_team, team, arch, st_)
    np.testing.assert_array_equal(a.ending, t.ending)
    np.testing.assert_array_equal(a.steps, t.steps)
    np.testing.assert_array_equal(a.d_end, t.d_end)
    assert (a.ending == K.CRASHED).any()


def test_an_evasive_target_never_flees_into_a_building():
    from mav.shared.kernel.params import kernel_params
    from mav.shared.simulate import flee_directions

    world = _world(((500.0, 500.0, 100.0, 100.0, 300.0),))
    sc = Scenario(kind="evasive", world=world, target_speed_fraction=1.0)
    arch = Architecture.from_number(5)
    mav = np.array([[480.0, 100.0, 550.0]])
    moved = {}
    for label, city in (("empty", None), ("city", city_arrays(world, sc.speed_gu_per_step))):
        t = np.array([499.0, 100.0, 550.0])  # 1 GU from the building's x_min face; the MAV on the far side
        args = (t, mav, 0, flee_directions(False), kernel_params(sc, arch))
        K.flee(*args) if city is None else K.flee(*args, city)
        moved[label] = t
    assert moved["empty"][0] > 500.0  # straight away from the MAV: into the building ...
    assert clear_points(moved["city"][None], world.buildings(), 0.0).all()  # ... which the city's target avoids
    assert np.linalg.norm(moved["city"] - [499.0, 100.0, 550.0]) == pytest.approx(2.0)


def test_kernel_matches_reference_for_an_evasive_target_in_a_city():
    from tests.helpers import pursuit_genome

    arch = Architecture.from_number(5)
    sc = Scenario(kind="evasive", target_speed_fraction=0.5, start_margin_gu=30.0,
                  world=World(city=City(seed=3, density=0.9)))
    st_ = sample_starts(sc, arch, 8, stream(8, 2))
    g = pursuit_genome(arch, sc.n_inputs, fire=False)
    res, rec = simulate(g, sc, arch, st_, record=True)
    for e in range(st_.n_epochs):
        ref_pos, ref_tgt, ref_end = reference_epoch(g, sc, arch, st_.mav_pos[e, 0], st_.mav_azimuth_rad[e, 0],
                                                    st_.target_pos[e], st_.target_seed[e], 400)
        assert np.allclose(rec.pos_world[e, 0, : len(ref_pos)], ref_pos, atol=1e-6), e
        assert np.allclose(rec.target_pos_world[e, : len(ref_tgt)], ref_tgt, atol=1e-6), e
        if ref_end != "still_flying":
            assert K.ENDING_NAMES[res.ending[0, e, 0]] == ref_end
    moved = np.abs(np.diff(rec.target_pos_world[:, :400], axis=1)).sum() > 0
    assert moved  # the targets did flee


def test_a_scenario_describes_its_world_a_generated_city_a_shipped_layout_a_file_or_given_buildings(tmp_path):
    """One description for every command's header and the viewer's title: the kind, and the city
    it is flown in (how it was made, and the MAV's range sensors)."""
    assert Scenario().describe() == "static scenario"
    gen = Scenario(world=World(city=City(seed=3, density=0.45)))
    assert gen.describe() == "static scenario in a city (generated, seed 3, density 0.45; 5 rays)"
    quarter = Scenario(kind="team", world=World(city=City(file="business_quarter")))
    assert quarter.describe() == "team scenario in the business quarter (5 rays)"
    layout = tmp_path / "blocks.json"
    layout.write_text(json.dumps({"format": "mav-city", "buildings": [[100, 100, 50, 50, 80], [300, 300, 40, 40, 60]]}))
    from_file = Scenario(kind="evasive", world=World(city=City(file=str(layout), rays=((0.0, 0.0),))))
    assert from_file.describe() == "evasive scenario in a city from blocks.json (2 buildings; 1 ray)"
    given_b = Scenario(world=World(city=City(buildings=((100.0, 100.0, 50.0, 50.0, 80.0),))))
    assert given_b.describe() == "static scenario in a city of 1 building (5 rays)"


def _layout(path, buildings=((300.0, 300.0, 80.0, 80.0, 200.0),)):
    path.write_text(json.dumps({"format": "mav-city", "buildings": [list(b) for b in buildings]}))
    return path


def test_a_layout_file_is_named_from_the_config_files_folder_and_config_json_replays(tmp_path, monkeypatch):
    """Audit defect 14: ``file = "city.json"`` beside ``sub/exp.toml`` was read from the working
    directory; now from the config's folder, stored absolute, so config.json loads from anywhere."""
    from mav.evolver.experiment_options import build_experiment, read_config_file

    sub = tmp_path / "sub"
    sub.mkdir()
    _layout(sub / "city.json")
    (sub / "exp.toml").write_text('[scenario.world.city]\nfile = "city.json"\n')
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    exp = build_experiment(read_config_file(Path("../sub/exp.toml")))
    assert exp.scenario.world.city.file == str(sub / "city.json")
    assert exp.scenario.world.city.buildings == ((300.0, 300.0, 80.0, 80.0, 200.0),)
    (tmp_path / "run").mkdir()
    cfg = tmp_path / "run" / "config.json"
    cfg.write_text(exp.model_dump_json())
    assert build_experiment(read_config_file(cfg)) == exp  # file and buildings agree: a replay


def test_city_file_on_the_command_line_is_named_from_the_working_directory(tmp_path, monkeypatch):
    from mav.evolver.experiment_options import build_experiment

    _layout(tmp_path / "mine.json")
    monkeypatch.chdir(tmp_path)
    exp = build_experiment(None, city={"on": True, "file": "mine.json"})
    assert exp.scenario.world.city.file == str(tmp_path / "mine.json")


@pytest.mark.parametrize("file, words", [("no-such-layout.json", "no such file"),
                                         ("other.json", "the file holds other buildings")])
def test_a_layout_file_beside_other_buildings_is_an_error_not_ignored(tmp_path, file, words):
    """Audit defect 14: a ``file`` beside ``buildings`` was ignored and kept its name in config.json."""
    from mav.evolver.experiment_options import build_experiment, read_config_file

    _layout(tmp_path / "other.json", ((500.0, 700.0, 60.0, 90.0, 150.0),))
    (tmp_path / "exp.toml").write_text(f'[scenario.world.city]\nfile = "{file}"\n'
                                       'buildings = [[300, 300, 80, 80, 200]]\n')
    with pytest.raises(MavError) as e:
        build_experiment(read_config_file(tmp_path / "exp.toml"))
    assert words in str(e.value) and "name one or the other" in str(e.value) and "\n" not in str(e.value)
