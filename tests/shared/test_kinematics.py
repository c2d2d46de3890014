"""Sign conventions and frame keeping of docs/model.md §2-§3, one test per convention."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.fmath import sincos
from mav.shared.simulate import kernel_params, simulate
from tests.helpers import constant_genome, starts

SC = Scenario()
P_D = kernel_params(SC, Architecture.from_number(5))  # discrete inputs
P_C = kernel_params(SC, Architecture.from_number(6))  # continuous inputs


def level_frame(azimuth_deg: float = 0.0):
    """(fwd, up, right) as (1, 3) arrays for a level MAV heading ``azimuth_deg``."""
    s, c = sincos(math.radians(azimuth_deg))  # as the kernel starts a MAV (docs/model.md §12)
    f = np.array([[s, 0.0, c]])
    u = np.array([[0.0, 1.0, 0.0]])
    r = np.cross(f, u)
    return f, u, r


def sense(pos, frame, target, continuous=True):
    x = np.zeros((1, 4))
    f, u, r = frame
    d = K.sense(np.array([pos], dtype=float), f, u, r, 0, np.array(target, dtype=float), x,
                P_C if continuous else P_D)
    return x[0], d


def test_right_is_forward_cross_up():
    """docs/model.md §2: the frame is right-handed with Y up; heading +Z, the right wing points to -X."""
    f, u, r = level_frame(0.0)
    assert np.allclose(r[0], [-1.0, 0.0, 0.0])


def test_positive_yaw_turns_the_nose_right():
    f, u, r = level_frame(0.0)
    right_before = r[0].copy()
    K.rotate(f, u, r, 0, math.radians(1.0), 0.0, 0.0)
    assert f[0] @ right_before > 0  # the nose moved towards the right wing
    assert f[0, 1] == 0.0 and np.allclose(u[0], [0, 1, 0])  # level yaw stays level


def test_positive_pitch_raises_the_nose():
    f, u, r = level_frame(30.0)
    K.rotate(f, u, r, 0, 0.0, math.radians(1.0), 0.0)
    assert f[0, 1] > 0
    assert math.isclose(math.degrees(math.asin(f[0, 1])), 1.0, rel_tol=1e-9)


def test_positive_roll_lowers_the_right_wing():
    f, u, r = level_frame(0.0)
    K.rotate(f, u, r, 0, 0.0, 0.0, math.radians(1.0))
    assert r[0, 1] < 0
    assert np.allclose(f[0], [0, 0, 1])  # roll is about the nose


def test_a_rotation_is_applied_per_degree_of_freedom_not_per_nonzero_angle():
    """docs/model.md §12: yaw is always applied (an angle of 0 included: sincos(0) is exactly (0, 1),
    so it changes nothing); pitch and roll only for an architecture that has them."""
    for has_pitch, has_roll in ((False, False), (True, False), (True, True)):
        f, u, r = level_frame(30.0)
        K.rotate(f, u, r, 0, 0.0, math.radians(5.0), math.radians(5.0), has_pitch, has_roll)
        assert (f[0, 1] > 0) == has_pitch  # the nose rose only with pitch
        assert (abs(r[0, 1]) > 1e-3) == has_roll  # the wings banked only with roll
    f, u, r = level_frame(30.0)
    f0, u0, r0 = f.copy(), u.copy(), r.copy()
    K.rotate(f, u, r, 0, 0.0, 0.0, 0.0)
    assert np.allclose(f, f0, atol=1e-15) and np.allclose(u, u0, atol=1e-15) and np.allclose(r, r0, atol=1e-15)


def test_target_to_the_right_gives_a_positive_horizontal_angle():
    frame = level_frame(0.0)  # heading +Z, right = -X
    x, _ = sense([500, 300, 500], frame, [400, 300, 600])  # 45 degrees to the right
    assert math.isclose(x[0] * 180, 45.0, rel_tol=1e-9)
    x, _ = sense([500, 300, 500], frame, [600, 300, 600])  # 45 degrees to the left
    assert math.isclose(x[0] * 180, -45.0, rel_tol=1e-9)
    xd, _ = sense([500, 300, 500], frame, [400, 300, 600], continuous=False)
    assert xd[0] == 1.0


def test_target_behind_is_plus_180_degrees():
    """docs/model.md §3: Psi is in (-180, 180]; straight behind is +180."""
    x, _ = sense([500, 300, 500], level_frame(0.0), [500, 300, 400])
    assert x[0] == 1.0


def test_target_above_gives_a_positive_vertical_angle():
    x, _ = sense([500, 300, 500], level_frame(0.0), [500, 400, 600])
    assert math.isclose(x[1] * 180, 45.0, rel_tol=1e-9)
    x, _ = sense([500, 300, 500], level_frame(0.0), [500, 200, 600])
    assert x[1] < 0


def test_vertical_angle_subtracts_the_nose_elevation():
    f, u, r = level_frame(0.0)
    K.rotate(f, u, r, 0, 0.0, math.radians(10.0), 0.0)  # nose 10 degrees up
    x, _ = sense([500, 300, 500], (f, u, r), [500, 300, 700])  # target on the horizon ahead
    assert math.isclose(x[1] * 180, -10.0, rel_tol=1e-9)


def test_right_wing_down_gives_a_positive_roll_input():
    f, u, r = level_frame(0.0)
    K.rotate(f, u, r, 0, 0.0, 0.0, math.radians(20.0))
    x, _ = sense([500, 300, 500], (f, u, r), [500, 300, 700])
    assert math.isclose(x[2] * 180, 20.0, rel_tol=1e-9)


def test_distance_inputs():
    x, d = sense([500, 300, 500], level_frame(0.0), [500, 300, 600])
    assert d == 100.0 and math.isclose(x[3], 100.0 / SC.world.diagonal_gu)
    xd, _ = sense([500, 300, 500], level_frame(0.0), [500, 300, 515], continuous=False)
    assert xd[3] == 1.0
    xd, _ = sense([500, 300, 500], level_frame(0.0), [500, 300, 515.001], continuous=False)
    assert xd[3] == 0.0


def test_discrete_dead_band():
    """docs/model.md §3: discrete angles are 0 within the dead band (1 degree), a sign outside it."""
    ahead = [500 - 100 * math.tan(math.radians(0.9)), 300, 600]  # 0.9 degrees to the right
    x, _ = sense([500, 300, 500], level_frame(0.0), ahead, continuous=False)
    assert x[0] == 0.0
    beyond = [500 - 100 * math.tan(math.radians(1.1)), 300, 600]
    x, _ = sense([500, 300, 500], level_frame(0.0), beyond, continuous=False)
    assert x[0] == 1.0


def test_vertical_target_has_zero_horizontal_angle():
    """docs/model.md §3 degenerate case: no horizontal projection, Psi = 0."""
    x, _ = sense([500, 300, 500], level_frame(0.0), [500, 400, 500])
    assert x[0] == 0.0


def test_frame_stays_orthonormal_over_15000_steps():
    rng = np.random.default_rng(3)
    f, u, r = level_frame(10.0)
    for yaw, pitch, roll in rng.uniform(-1, 1, size=(15000, 3)):
        K.rotate(f, u, r, 0, math.radians(yaw), math.radians(pitch), math.radians(2 * roll))
    m = np.stack([f[0], u[0], r[0]])
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.allclose(np.cross(f[0], u[0]), r[0], atol=1e-12)


def _fly(arch_n, rotations, fire=False, pos=(500, 300, 200), az=0.0, target=(900, 300, 1400), **sc):
    arch = Architecture.from_number(arch_n)
    scen = Scenario(**sc)
    g = constant_genome(arch, scen.n_inputs, rotations, fire)
    res, rec = simulate(g, scen, arch, starts([[pos]], [[az]], [target]), record=True)
    return res, rec


def test_straight_flight_moves_speed_per_step_along_the_nose():
    res, rec = _fly(1, (0.0,), az=0.0)
    p = rec.mav[0, 0, :, K.R_POS : K.R_POS + 3]
    assert np.allclose(p[1] - p[0], [0, 0, 2.0])
    assert res.ending[0, 0, 0] == K.LEFT_BOX  # flew out through the far Z face
    assert res.steps[0, 0, 0] == math.floor((1500 - 200) / 2) + 1


def test_yaw_only_aircraft_keeps_its_altitude():
    """docs/model.md §2: without pitch the aircraft stays at its starting altitude."""
    res, rec = _fly(1, (0.7,), pos=(500, 333.3, 750))
    n = res.length[0, 0]
    y = rec.mav[0, 0, : n + 1, K.R_POS + 1]
    assert n == 5000 and np.all(y == 333.3)
    assert res.ending[0, 0, 0] == K.OUT_OF_ENERGY


def test_out_of_energy_after_exactly_energy_steps():
    res, _ = _fly(1, (0.99,), pos=(500, 300, 750), energy_steps=777)
    assert res.ending[0, 0, 0] == K.OUT_OF_ENERGY and res.steps[0, 0, 0] == 777


def test_yaw_roll_coupling_banks_into_the_turn():
    """docs/model.md §2: with roll, each yaw adds coupling x yaw of roll (right turn, right wing down)."""
    _, rec = _fly(5, (0.5, 0.0, 0.0), pos=(500, 300, 750))
    up = rec.mav[0, 0, 10, K.R_UP : K.R_UP + 3]
    fwd = rec.mav[0, 0, 10, K.R_FWD : K.R_FWD + 3]
    right = np.cross(fwd, up)
    assert right[1] < 0
    bank = math.degrees(math.atan2(-right[1], up[1]))
    assert bank == pytest.approx(10 * 0.5, rel=0.02)
    _, rec0 = _fly(5, (0.5, 0.0, 0.0), pos=(500, 300, 750), yaw_roll_coupling=0.0)
    assert abs(rec0.mav[0, 0, 10, K.R_UP + 1] - 1.0) < 1e-12


def test_firing_ends_the_epoch_where_the_mav_is():
    """docs/model.md §2: a MAV whose end unit fires neither rotates nor moves in that step."""
    res, rec = _fly(1, (0.3,), fire=True, pos=(500, 300, 500), target=(500, 300, 800))
    assert res.steps[0, 0, 0] == 0 and res.length[0, 0] == 1  # the firing step is the only step
    assert res.ending[0, 0, 0] == K.FIRED_AWAY
    assert res.d_end[0, 0, 0] == res.d_start[0, 0, 0] == 300.0


def test_leaving_the_box_is_checked_after_the_move():
    res, _ = _fly(1, (0.0,), pos=(500, 300, 1499), target=(500, 300, 800))
    assert res.ending[0, 0, 0] == K.LEFT_BOX and res.steps[0, 0, 0] == 1
