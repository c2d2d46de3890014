"""One static epoch in the 6-DoF flight model (docs/model.md §13.5): the endings, and the shipped
static champions flown on epochs where they hit kinematically. Cost: the endings under a second;
each champion test 7 to 10 s on an idle core (marked slow: 10 kinematic epochs in the tests'
readable reference and 10 to 20 JSBSim epochs of 20 to 190 simulated seconds)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.individual import load_individual
from mav.shared.network import genome_length
from mav.shared.simulate import kernel_params, sample_starts
from mav.transfer.config import Endings
from mav.transfer.epoch import fly_epoch, sense, start_forward
from mav.transfer.fdm import Flight
from tests.shared.reference import _inputs as reference_inputs
from tests.shared.reference import reference_epoch

SAVED = Path(__file__).resolve().parents[2] / "saved_individuals"
ARCH3 = Architecture.from_number(3)  # yaw and pitch, discrete, no hidden layer
STATIC = Experiment().scenario


def arch3_genome(yaw_bias: float, pitch_bias: float) -> np.ndarray:
    """Constant outputs: every weight 0, the biases (yaw, pitch, end) give the outputs; the end never fires."""
    g = np.zeros(genome_length(ARCH3, 4))
    g[-3:] = [yaw_bias, pitch_bias, -10.0]
    return g


def test_a_network_that_always_pitches_down_ends_on_the_ground():
    r = fly_epoch(arch3_genome(0.0, -10.0), STATIC, ARCH3, (500.0, 60.0, 700.0), 0.0, (500.0, 300.0, 200.0))
    assert r.ending == "ground"
    # the autopilot dives at its flight-path limit (20 degrees): 60 m at 10 m/s * sin 20 = 3.4 m/s
    assert r.time_s == pytest.approx(60.0 / 3.42, rel=0.2)


def test_a_network_that_flies_straight_leaves_the_box_where_the_kinematic_one_does():
    start, target = (500.0, 300.0, 900.0), (500.0, 300.0, 300.0)
    r = fly_epoch(arch3_genome(0.0, 0.0), STATIC, ARCH3, start, 0.0, target)  # azimuth 0: +Z
    assert r.ending == "left_box"
    assert r.steps == pytest.approx(300, abs=3)  # 600 GU at 2 GU a step
    assert r.d_start == pytest.approx(600.0, abs=1e-6)


def test_stall_and_loss_of_control_end_an_epoch():
    start, target = (500.0, 300.0, 700.0), (500.0, 300.0, 200.0)
    r = fly_epoch(arch3_genome(0.0, 0.0), STATIC, ARCH3, start, 0.0, target, endings=Endings(stall_alpha_deg=5.0))
    assert (r.ending, r.steps) == ("stall", 1)  # mav_wing's trim is at 6 degrees of angle of attack
    roller = Architecture.from_number(5)
    g = np.zeros(genome_length(roller, 4))
    g[-4:] = [0.0, 0.0, 10.0, -10.0]  # full roll right, no yaw or pitch, never fire
    r = fly_epoch(g, STATIC, roller, start, 0.0, target, mapping="rates")
    assert r.ending == "loss_of_control"


def kinematic_hits(name: str, n: int, seed: int = 1):
    ind = load_individual(SAVED / name)
    sc, arch, g = ind.experiment.scenario, ind.experiment.architecture, ind.genome_array
    st = sample_starts(sc, arch, 3 * n, np.random.default_rng(seed))
    hits = []
    for e in range(st.n_epochs):
        start, az, target = st.mav_pos[e, 0], st.mav_azimuth_rad[e, 0], st.target_pos[e]
        if reference_epoch(g, sc, arch, start, az, target, st.target_seed[e], sc.energy_steps)[2] == "success":
            hits.append((start, az, target))
        if len(hits) == n:
            break
    return g, sc, arch, hits


@pytest.mark.slow
def test_the_yaw_only_static_champion_fires_at_the_first_bank_it_reads():
    """static_arch1 never saw a roll input other than 0 (an architecture without roll never rolls):
    the coordinated-turn bank of its first 6-DoF turn makes it fire at once, far from the target,
    on half the epochs it hits kinematically (measured: of its first 10 kinematic hits with seed 1,
    5 hit in 6-DoF and 5 fire after one tick). Read with the bank taken out of its sensors, it hits
    on all 10."""
    g, sc, arch, hits = kinematic_hits("static_arch1.json", 10)
    banked = [fly_epoch(g, sc, arch, *h, frame="level", sense_frame="banked") for h in hits]
    fired_at_once = [r for r in banked if r.ending == "fired_away" and r.steps <= 2]
    assert len(fired_at_once) >= 4
    assert [r.ending for r in banked].count("success") >= 4
    level = [fly_epoch(g, sc, arch, *h, frame="level", sense_frame="level").ending for h in hits]
    assert level.count("success") >= 9
    network = [fly_epoch(g, sc, arch, *h).ending for h in hits]  # the defaults: its bank is its own, 0
    assert network == level


@pytest.mark.slow
def test_the_static_arch5_champion_hits_in_6dof_on_most_of_its_kinematic_hits():
    """static_arch5 (yaw, pitch and roll): measured on its first 10 kinematic hits (seed 1), it hits
    in the 6-DoF model on 8; the 2 misses leave the box. It turns as an aircraft does, rolling into
    a bank and pitching up in it (at the start it yaws away from the target and rolls hard): with
    the bank its rolls built up kept across ticks, in the mapping and on its roll input (``frame``
    and ``sense_frame`` "network"), it hits on 9."""
    g, sc, arch, hits = kinematic_hits("static_arch5.json", 10)
    endings = [fly_epoch(g, sc, arch, *h, frame="level", sense_frame="banked").ending for h in hits]
    assert endings.count("success") >= 7
    assert set(endings) <= {"success", "left_box"}
    network = [fly_epoch(g, sc, arch, *h).ending for h in hits]  # the defaults
    assert network.count("success") >= 9


def test_the_same_epoch_twice_gives_the_same_result():
    args = (arch3_genome(0.3, 0.2), STATIC, ARCH3, (500.0, 200.0, 700.0), 1.0, (300.0, 250.0, 400.0))
    a, b = fly_epoch(*args, record=True), fly_epoch(*args, record=True)
    assert (a.ending, a.steps, a.d_end) == (b.ending, b.steps, b.d_end)
    np.testing.assert_array_equal(a.path_gu, b.path_gu)


@pytest.mark.parametrize("number", [4, 5, 12])
def test_the_6dof_sensors_read_a_start_as_the_kinematic_ones_do(number):
    """At the start (wings level, on the start heading) every input equals the kinematic model's
    (docs/model.md §3), for discrete and continuous inputs (the bank's sign: test_fdm.py)."""
    arch = Architecture.from_number(number)
    p = kernel_params(STATIC, arch)
    rng = np.random.default_rng(3)
    for _ in range(5):
        start, target, az = rng.uniform(100, 500, 3), rng.uniform(100, 500, 3), rng.uniform(0, 2 * np.pi)
        flight = Flight(start, start_forward(az))
        x, d = sense(flight, target, p)
        f = start_forward(az)
        u = np.array([0.0, 1.0, 0.0])
        want, want_d, _ = reference_inputs(start, f, u, np.cross(f, u), target, STATIC, arch.input == "discrete")
        np.testing.assert_allclose(x, want, atol=1e-9)
        assert d == pytest.approx(want_d, abs=1e-9)


def test_an_evasive_target_that_never_detects_the_mav_stays_where_the_static_one_is():
    """A MAV that flies away from the target and never comes within its detection radius: the
    evasive epoch is the static one, tick for tick; one that starts within the radius, at
    detection probability 1, is fled from at the target's speed from the second step on."""
    ev = Scenario(kind="evasive")
    st = STATIC.model_copy(update={"energy_steps": ev.energy_steps})
    start, target = (500.0, 300.0, 300.0), (500.0, 300.0, 200.0)  # heading +Z, away from the target
    a = fly_epoch(arch3_genome(0.0, 0.0), ev, ARCH3, start, 0.0, target, target_seed=7, record=True)
    b = fly_epoch(arch3_genome(0.0, 0.0), st, ARCH3, start, 0.0, target, record=True)
    assert (a.ending, a.steps) == (b.ending, b.steps) and a.ending == "left_box"
    np.testing.assert_array_equal(a.path_gu, b.path_gu)
    near = ev.model_copy(update={"detection_probability": 1.0, "energy_steps": 3})
    start = (500.0, 300.0, 230.0)  # 30 GU from the target, inside its 35 GU radius
    r = fly_epoch(arch3_genome(0.0, 0.0), near, ARCH3, start, 0.0, target, target_seed=7)
    still = fly_epoch(arch3_genome(0.0, 0.0), st.model_copy(update={"energy_steps": 3}), ARCH3, start, 0.0, target)
    # detected at step 0, fled at steps 1 and 2 straight away from the MAV (one of the 26 candidates)
    assert r.d_end - still.d_end == pytest.approx(2 * near.target_speed_gu_per_step, abs=0.05)
    with pytest.raises(ValueError, match="target_seed"):
        fly_epoch(arch3_genome(0.0, 0.0), ev, ARCH3, start, 0.0, target)
