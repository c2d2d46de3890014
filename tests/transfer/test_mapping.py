"""The command mapping (docs/model.md §13.4): a network's rotation outputs become the autopilot's
turn rate and climb (L2) or body rates (L1), by mav's own rotation step. Cost: about 2 s (mav's
rotation step compiled once from the numba cache, then flights under a second each)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mav.transfer.autopilot import Autopilot, AutopilotCommand
from mav.transfer.config import AutopilotConfig, Units
from mav.transfer.fdm import Flight
from mav.transfer.mapping import Rotations, command_from_outputs, fly_tick
from tests.shared.reference import _rotate as reference_rotate

DT = Units().dt_s


def start():
    flight = Flight((500.0, 100.0, 500.0), (1.0, 0.0, 0.0))
    return flight, Autopilot(AutopilotConfig(), flight.trim, flight.config.cruise_mps)


def test_default_units_make_the_static_kinematic_speed_the_cruise_speed():
    assert Units().speed_mps(2.0) == pytest.approx(10.0)
    assert math.degrees(math.radians(1.0) / DT) == pytest.approx(5.0)


def test_full_yaw_right_is_5_deg_s_to_the_right_and_full_pitch_up_is_one_degree_of_climb():
    flight, _ = start()
    cmd = command_from_outputs(flight, [1.0, 0.0, 0.0], Rotations(), DT)
    assert math.degrees(cmd.turn_rate_rad_s) == pytest.approx(5.0, abs=1e-6)
    assert abs(cmd.gamma_rad) < 1e-6
    cmd = command_from_outputs(flight, [0.0, 1.0, 0.0], Rotations(), DT)
    assert abs(cmd.turn_rate_rad_s) < 1e-9
    assert math.degrees(cmd.gamma_rad) == pytest.approx(1.0, abs=1e-6)
    cmd = command_from_outputs(flight, [-0.5, -1.0, 0.0], Rotations(), DT)
    assert math.degrees(cmd.turn_rate_rad_s) == pytest.approx(-2.5, abs=1e-3)
    assert math.degrees(cmd.gamma_rad) == pytest.approx(-1.0, abs=1e-3)


def test_an_architecture_without_pitch_is_commanded_level_flight():
    flight, _ = start()
    cmd = command_from_outputs(flight, [1.0, 1.0, 0.0], Rotations(has_pitch=False, has_roll=False), DT)
    assert cmd.gamma_rad == 0.0


def test_the_banked_frame_applies_mavs_rotation_step_to_the_aircrafts_own_frame():
    """With ``frame="banked"`` the intended forward vector is mav's rotation of the flight-path frame
    (checked against the tests' readable reference of the rotation): a yaw in a right bank also
    lowers the nose."""
    from mav.shared.config import Architecture, Experiment

    flight, ap = start()
    for _ in range(10):
        fly_tick(flight, ap, AutopilotCommand(turn_rate_rad_s=math.radians(20.0)), DT)
    assert flight.bank_deg > 10.0
    f, u, r = flight.path_frame
    yaw, pitch = math.radians(1.0), math.radians(0.3)
    sc = Experiment().scenario
    f2, _, _ = reference_rotate(f, u, r, yaw, pitch, 0.0, sc, Architecture.from_number(3))
    cmd = command_from_outputs(flight, [1.0, 0.3], Rotations(has_roll=False), DT, frame="banked")
    assert cmd.gamma_rad == pytest.approx(math.asin(f2[1]), abs=1e-9)
    psi2, psi = math.atan2(f2[2], f2[0]), math.atan2(f[2], f[0])
    assert cmd.turn_rate_rad_s == pytest.approx((psi2 - psi) / DT, abs=1e-9)
    level = command_from_outputs(flight, [1.0, 0.3], Rotations(has_roll=False), DT)
    assert cmd.gamma_rad < level.gamma_rad


def test_rates_mapping_hands_the_angles_over_dt_to_the_rate_loops():
    flight, _ = start()
    cmd = command_from_outputs(flight, [0.5, -1.0, 1.0], Rotations(yaw_roll_coupling=0.0), DT, mapping="rates")
    np.testing.assert_allclose(np.degrees(cmd.rates_rad_s), [5.0, -5.0, 2.5])


def test_a_roll_rate_command_rolls_right():
    flight, ap = start()
    for _ in range(5):  # 1 s at +5 deg/s of roll (full roll output, no coupling)
        fly_tick(flight, ap, command_from_outputs(flight, [0.0, 0.0, 1.0], Rotations(yaw_roll_coupling=0.0),
                                                  DT, mapping="rates"), DT)
    assert 2.0 < flight.bank_deg < 8.0


def test_36_s_of_full_yaw_through_the_autopilot_turns_180_degrees_and_holds_altitude():
    """The kinematic MAV turns 180 degrees in 180 steps of full yaw (docs/model.md §2); the 6-DoF one,
    through L2 and the autopilot, turns within 10% of it, within 2 m of its altitude."""
    flight, ap = start()
    rot = Rotations(has_pitch=False, has_roll=False)
    h0, turned, prev = flight.altitude_m, 0.0, flight.heading_rad
    for _ in range(180):
        fly_tick(flight, ap, command_from_outputs(flight, [1.0], rot, DT), DT)
        turned += (flight.heading_rad - prev + math.pi) % (2 * math.pi) - math.pi
        prev = flight.heading_rad
        assert abs(flight.altitude_m - h0) < 2.0
    assert math.degrees(turned) == pytest.approx(180.0, rel=0.10)


def test_the_network_frame_keeps_the_bank_the_network_rolled_into():
    """``frame="network"``: the network's rolls build up a bank across ticks, as the kinematic frame's
    (docs/model.md §2); a yaw in that bank turns by cos(bank) and lowers the nose by sin(bank)."""
    flight, _ = start()
    state = {"bank_rad": 0.0}
    rot = Rotations(yaw_roll_coupling=0.0)
    for _ in range(30):  # 30 ticks of full roll right: 30 degrees of bank
        command_from_outputs(flight, [0.0, 0.0, 1.0], rot, DT, frame="network", state=state)
    assert math.degrees(state["bank_rad"]) == pytest.approx(30.0, abs=1e-9)
    cmd = command_from_outputs(flight, [1.0, 0.0, 0.0], rot, DT, frame="network", state=state)
    assert math.degrees(cmd.turn_rate_rad_s) * DT == pytest.approx(math.cos(math.radians(30.0)), abs=1e-3)
    assert math.degrees(cmd.gamma_rad) == pytest.approx(-math.sin(math.radians(30.0)), abs=1e-3)
