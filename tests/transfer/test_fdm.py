"""The 6-DoF flight model's sanity (docs/model.md §13, issue 25): mav_wing trimmed at cruise holds
straight and level, turns at a commanded rate, holds a commanded climb; the frame is mav's.

Cost: each flight is under 1 s of wall time (JSBSim at 120 Hz with the autopilot in Python runs
about 500 simulated seconds a wall second on one core); the file takes about 3 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mav.transfer.autopilot import Autopilot, AutopilotCommand, fly_for
from mav.transfer.config import AutopilotConfig, FdmConfig
from mav.transfer.fdm import Flight

START_GU = (500.0, 100.0, 500.0)


def trimmed(forward=(1.0, 0.0, 0.0), **config):
    flight = Flight(START_GU, forward, config=FdmConfig(**config))
    return flight, Autopilot(AutopilotConfig(), flight.trim, flight.config.cruise_mps)


def test_trim_at_cruise_is_level_flight_at_cruise_speed():
    flight, _ = trimmed()
    assert flight.airspeed_mps == pytest.approx(10.0, abs=1e-6)
    assert abs(flight.gamma_rad) < 1e-6
    assert 0.0 < flight.trim["throttle"] < 1.0
    assert 0.0 < math.degrees(flight.trim["alpha_rad"]) < 15.0


def test_straight_and_level_for_60_s_holds_altitude_within_2_m_and_speed_within_half_a_m_s():
    flight, ap = trimmed()
    h0 = flight.altitude_m
    alts, speeds = [], []
    for _ in range(600):
        fly_for(flight, ap, AutopilotCommand(), 0.1)
        alts.append(flight.altitude_m)
        speeds.append(flight.airspeed_mps)
    assert flight.time_s == pytest.approx(60.0, abs=0.01)
    assert max(abs(h - h0) for h in alts) < 2.0
    assert max(abs(v - 10.0) for v in speeds) < 0.5
    assert abs(flight.bank_deg) < 1.0
    # it flew north (mav's +X) 600 m, the heading it was given
    assert flight.pos_m[0] - START_GU[0] == pytest.approx(600.0, rel=0.01)
    assert abs(flight.pos_m[2] - START_GU[2]) < 1.0


def test_a_180_degree_turn_at_5_deg_s_takes_36_s_within_10_percent_and_loses_under_5_m():
    flight, ap = trimmed()
    h0, prev, turned, t = flight.altitude_m, flight.heading_rad, 0.0, 0.0
    cmd = AutopilotCommand(turn_rate_rad_s=math.radians(5.0))
    lowest = h0
    while turned < math.pi and t < 60.0:
        fly_for(flight, ap, cmd, flight.config.fdm_dt_s)
        t = flight.time_s
        heading = flight.heading_rad
        turned += (heading - prev + math.pi) % (2 * math.pi) - math.pi
        prev = heading
        lowest = min(lowest, flight.altitude_m)
    assert t == pytest.approx(36.0, rel=0.10)
    assert h0 - lowest < 5.0
    assert 0.0 < flight.bank_deg < 10.0  # a right turn banks right: atan(10 m/s * 5 deg/s / g) = 5.1 deg


def test_a_left_turn_banks_left_and_turns_left():
    flight, ap = trimmed()
    fly_for(flight, ap, AutopilotCommand(turn_rate_rad_s=math.radians(-5.0)), 10.0)
    assert flight.bank_deg < -3.0
    assert math.degrees(flight.heading_rad) == pytest.approx(-47.5, abs=5.0)


def test_a_commanded_2_m_s_climb_is_held_within_0_1_m_s_after_10_s():
    """Tolerance chosen: from 10 s to 40 s after the command, the climb rate stays within 0.1 m/s
    of 2 m/s and the airspeed within 0.5 m/s of cruise; the height gained is 2 m/s within 5%."""
    flight, ap = trimmed()
    cmd = AutopilotCommand(gamma_rad=ap.climb_gamma(2.0, 10.0))
    fly_for(flight, ap, cmd, 10.0)
    h10 = flight.altitude_m
    for _ in range(30):
        fly_for(flight, ap, cmd, 1.0)
        climb = -flight.fdm["velocities/v-down-fps"] * 0.3048
        assert climb == pytest.approx(2.0, abs=0.1)
        assert flight.airspeed_mps == pytest.approx(10.0, abs=0.5)
    assert flight.altitude_m - h10 == pytest.approx(60.0, rel=0.05)


def test_body_frame_is_mavs_forward_up_right_with_right_equal_to_f_cross_u():
    """mav's X is north, Y up, Z east: a start towards +Z flies east, its right wing points south (-X)."""
    flight, _ = trimmed(forward=(0.0, 0.0, 1.0))
    f, u, r = flight.path_frame
    np.testing.assert_allclose(f, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(u, [0, 1, 0], atol=1e-9)
    np.testing.assert_allclose(r, [-1, 0, 0], atol=1e-9)
    bf, bu, br = flight.body_frame
    np.testing.assert_allclose(br, np.cross(bf, bu), atol=1e-12)
    assert math.degrees(math.asin(bf[1])) == pytest.approx(math.degrees(flight.trim["alpha_rad"]), abs=1e-6)
    np.testing.assert_allclose(flight.pos_gu, START_GU, atol=1e-6)


def test_gu_m_scales_positions():
    from mav.transfer.config import Units

    flight = Flight(START_GU, (1.0, 0.0, 0.0), units=Units(gu_m=0.5))
    np.testing.assert_allclose(flight.pos_m, np.array(START_GU) * 0.5, atol=1e-6)
    np.testing.assert_allclose(flight.pos_gu, START_GU, atol=1e-6)


def test_a_right_bank_lowers_the_right_wing_and_reads_positive():
    flight, ap = trimmed()
    fly_for(flight, ap, AutopilotCommand(turn_rate_rad_s=math.radians(20.0)), 3.0)
    assert flight.bank_deg > 15.0
    f, u, r = flight.path_frame
    assert r[1] < -0.2  # the right wing points below the horizon
    np.testing.assert_allclose(r, np.cross(f, u), atol=1e-12)
    assert math.degrees(math.atan2(-r[1], u[1])) == pytest.approx(flight.bank_deg, abs=1.0)  # mav's Phi


def test_the_same_flight_twice_is_the_same_to_the_bit():
    def fly():
        flight, ap = trimmed()
        fly_for(flight, ap, AutopilotCommand(turn_rate_rad_s=0.05, gamma_rad=0.02), 20.0)
        return flight.pos_m

    np.testing.assert_array_equal(fly(), fly())


def test_any_jsbsim_model_flies_through_the_aircraft_field():
    """The wheel's Cessna 172P, trimmed by JSBSim's own trim at 50 m/s, holds level flight under mav's
    autopilot for 20 s (gains tuned for mav_wing: within 1 m and 1 m/s)."""
    import jsbsim

    config = FdmConfig(aircraft=str(Path(jsbsim.get_default_root_dir()) / "aircraft"), model="c172p",
                       cruise_mps=50.0, trim="jsbsim")
    flight = Flight((500.0, 300.0, 500.0), (1.0, 0.0, 0.0), config=config)
    ap = Autopilot(AutopilotConfig(), flight.trim, 50.0)
    fly_for(flight, ap, AutopilotCommand(), 20.0)
    assert flight.altitude_m == pytest.approx(300.0, abs=1.0)
    assert flight.airspeed_mps == pytest.approx(50.0, abs=1.0)
