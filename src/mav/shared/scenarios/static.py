"""The static target (docs/model.md §6.1).

## Description

One MAV flies to a spherical target that stays where it started, and fires its end unit within the
target's radius.

## Inputs

The four sensors of every MAV (§3): the yaw, pitch and roll signs of the target direction in the
MAV's frame and "target within radius" (discrete encoding), or the three angles over pi and the
distance over the box diagonal (continuous encoding).

## Outputs

One rotation per degree of freedom of the architecture (yaw; pitch; roll), each at most
``max_rotation_deg`` per step, and the end unit: the MAV fires when it is above 0.5.

## Starting state

Target centre and MAV position uniform in the box within its margins, heading azimuth uniform,
redrawn while closer than ``min_start_distance_gu`` (§5). Speed 2 GU per step, energy 5,000 steps,
rotation 1 degree per step.

## Episode end

The MAV fires (a hit within the radius is a success, a miss ends the epoch), leaves the box, or runs
out of energy.

## Fitness

Equation 1: the mean distance gained (0 for an epoch lost by leaving the box or running out of
energy) plus ``success_bonus`` per successful epoch.

## Version history

- v1: mav 0.1, one Scenario class for every kind.
- v2: its own config class; the individual file's scenario block holds its fields only.
"""

from __future__ import annotations

from typing import Literal

from mav.shared.scenarios.base import ScenarioSpec, SingleMavScenario

KERNEL_CODE = 0


class StaticScenario(SingleMavScenario):
    """The static target (docs/model.md §6.1)."""

    kind: Literal["static"] = "static"
    """static."""


SPEC = ScenarioSpec(kind="static", config=StaticScenario, kernel_code=KERNEL_CODE, title="static target",
                    champion_file="evolved_static_arch5.json")
StaticScenario.spec = SPEC
