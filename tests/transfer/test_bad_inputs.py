"""Bad input to the 6-DoF flight model is one clear error (issue 25): a missing or malformed
aircraft file, an airframe that cannot trim at the requested speed, non-finite or impossible unit
and gain fields. Cost: well under a second."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from mav.shared.errors import MavError
from mav.transfer.config import AutopilotConfig, FdmConfig, Units
from mav.transfer.fdm import Flight, TransferError

START = (500.0, 100.0, 500.0)


def one_line_error(config: FdmConfig, start=START) -> str:
    with pytest.raises(TransferError) as info:
        Flight(start, (1.0, 0.0, 0.0), config=config)
    assert isinstance(info.value, MavError)  # the CLI prints MavError as one line
    text = str(info.value)
    assert "\n" not in text
    return text


def test_a_missing_aircraft_file_names_the_path(tmp_path):
    text = one_line_error(FdmConfig(aircraft=str(tmp_path), model="nowing"))
    assert "aircraft file not found" in text and "nowing/nowing.xml" in text


def test_a_malformed_aircraft_file_says_so(tmp_path):
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "broken.xml").write_text("<fdm_config name='broken'><metrics></fdm_config>")
    text = one_line_error(FdmConfig(aircraft=str(tmp_path), model="broken"))
    assert "not well-formed XML" in text and "broken.xml" in text


def test_an_xml_file_that_is_not_a_jsbsim_model_says_so(tmp_path):
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "other.xml").write_text("<plane/>")
    assert "not a JSBSim model" in one_line_error(FdmConfig(aircraft=str(tmp_path), model="other"))


def test_a_jsbsim_model_that_jsbsim_refuses_says_so(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "empty.xml").write_text("<fdm_config name='empty' version='2.0'></fdm_config>")
    assert "could not load" in one_line_error(FdmConfig(aircraft=str(tmp_path), model="empty"))


@pytest.mark.parametrize(("speed", "why"), [(60.0, "throttle"), (3.0, "no level flight")])
def test_mav_wing_cannot_trim_far_outside_its_envelope(speed, why):
    text = one_line_error(FdmConfig(cruise_mps=speed))
    assert f"cannot trim at {speed:g} m/s" in text and why in text


def test_a_start_on_the_ground_is_refused():
    assert "not above the ground" in one_line_error(FdmConfig(), start=(500.0, 0.0, 500.0))


@pytest.mark.parametrize("field", ["gu_m", "dt_s"])
@pytest.mark.parametrize("value", [math.nan, math.inf, 0.0, -1.0])
def test_units_must_be_finite_and_positive(field, value):
    with pytest.raises(ValidationError) as info:
        Units(**{field: value})
    assert field in str(info.value)


@pytest.mark.parametrize(("field", "value"), [
    ("bank_limit_deg", math.nan), ("bank_limit_deg", 0.0), ("bank_limit_deg", 90.0),
    ("pitch_limit_deg", math.inf), ("roll_rate_limit_deg_s", -5.0), ("bank_kp", math.nan),
    ("gamma_ki", -0.1), ("airspeed_kp", math.inf), ("turn_rate_limit_deg_s", 0.0),
])
def test_autopilot_gains_and_limits_must_be_finite_and_possible(field, value):
    with pytest.raises(ValidationError) as info:
        AutopilotConfig(**{field: value})
    assert field in str(info.value)


def test_a_climb_limit_beyond_the_pitch_limit_is_refused():
    with pytest.raises(ValidationError, match="gamma_limit_deg 30.0 exceeds pitch_limit_deg 20.0"):
        AutopilotConfig(gamma_limit_deg=30.0, pitch_limit_deg=20.0)


@pytest.mark.parametrize(("field", "value"), [("cruise_mps", math.nan), ("cruise_mps", 0.0),
                                              ("fdm_dt_s", 0.0), ("fdm_dt_s", math.inf), ("model", "")])
def test_fdm_fields_must_be_finite_and_possible(field, value):
    with pytest.raises(ValidationError):
        FdmConfig(**{field: value})


@pytest.mark.parametrize(("pos", "forward"), [((500.0, 100.0, 500.0), (0.0, 0.0, 0.0)),
                                              ((500.0, 100.0, 500.0), (math.nan, 0.0, 1.0)),
                                              ((500.0, math.inf, 500.0), (1.0, 0.0, 0.0)),
                                              ((500.0, 100.0), (1.0, 0.0, 0.0))])
def test_a_start_that_is_not_a_finite_position_and_direction_is_refused(pos, forward):
    with pytest.raises(TransferError, match="must be three finite numbers"):
        Flight(pos, forward)


def test_jsbsims_own_trim_failing_is_one_line():
    from pathlib import Path

    import jsbsim

    config = FdmConfig(aircraft=str(Path(jsbsim.get_default_root_dir()) / "aircraft"), model="c172p",
                       cruise_mps=150.0, trim="jsbsim")
    assert "cannot trim at 150 m/s (JSBSim's trim failed)" in one_line_error(config)
