"""A team of MAVs against one target, with implicit coordination (docs/model.md §6.3).

## Description

``team_size`` MAVs share one genome, each from its own start, against a static target that is sane
or damaged. A MAV that fires within the target radius damages a sane target; a second hit while it
is damaged is a success. A damaged target is sane again ``damage_duration_steps`` steps later.

## Inputs

Per MAV, the four sensors of §3, then *damaged* (the target is damaged) and *teammate near*
(another MAV still flying within ``teammate_radius_gu``).

## Outputs

Per MAV, the architecture's rotations and the end unit.

## Starting state

Target and every MAV drawn as in §5 (an epoch whose MAVs start too close to the target is drawn
again); the target starts sane. Speed 1 GU per step, energy 15,000 steps, rotation 3 degrees per
step (the paper's "wider rotation angles").

## Episode end

A MAV's flight ends as in the static target; the epoch ends on success or when no MAV is flying.

## Fitness

Equation 2: the mean over epochs and MAVs of the distance gained, plus ``half_success_bonus`` per
half-successful epoch (damaged at least once, no success) and ``success_bonus`` per success.

## Version history

- v1: mav 0.1, one Scenario class for every kind, its defaults filled in by a validator.
- v2: its own config class and defaults; the individual file's scenario block holds its fields only.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from mav.shared.scenarios.base import MAX_ENERGY_STEPS, MAX_SIZE_GU, Scenario, ScenarioSpec

KERNEL_CODE = 2


class TeamScenario(Scenario):
    """A team against one target (docs/model.md §6.3)."""

    kind: Literal["team"] = "team"
    """team."""
    speed_gu_per_step: float = Field(1.0, gt=0, le=MAX_SIZE_GU)
    """MAV speed in GU per step (§2; the team flies slower)."""
    energy_steps: int = Field(15000, gt=0, le=MAX_ENERGY_STEPS)
    """Starting energy, one unit spent per step (§2; the team flies longer)."""
    max_rotation_deg: float = Field(3.0, gt=0, le=180)
    """Largest yaw, pitch or roll per step, in degrees (§2; the team turns wider)."""
    team_size: int = Field(4, ge=1, le=64)
    """MAVs flying one shared genome per epoch."""
    damage_duration_steps: int = Field(200, ge=1, le=MAX_ENERGY_STEPS)
    """A damaged target is sane again after this many steps."""
    teammate_radius_gu: float = Field(60.0, ge=0, le=MAX_SIZE_GU)
    """The teammate input is 1 when a flying teammate is this close."""
    half_success_bonus: float = Field(50.0, ge=-1e9, le=1e9)
    """Fitness per half-successful epoch, equation 2."""


SPEC = ScenarioSpec(kind="team", config=TeamScenario, kernel_code=KERNEL_CODE, title="team of MAVs",
                    extra_inputs=("damaged", "teammate_near"),
                    extra_input_meanings=(
                        "1 while the target is damaged (a MAV hit it, and {damage_duration_steps} steps have not "
                        "passed since), else 0 (docs/model.md §6.3)",
                        "1 when another MAV still flying is within {teammate_radius_gu:g} GU, else 0 "
                        "(docs/model.md §6.3)"),
                    target_state="damaged", target_alert="damaged",
                    champion_file="evolved_team_arch1.json", report_figures=("team",))
TeamScenario.spec = SPEC
