"""The evasive target (docs/model.md §6.2).

## Description

As the static target (``static.py``), but the target flees a MAV it has detected: each step it moves
by ``target_speed_fraction`` times the MAV speed towards whichever of its 26 candidate points (8 for
an architecture without pitch) lies farthest from the MAV.

## Inputs

The four sensors of every MAV (§3); the MAV does not sense whether it has been detected.

## Outputs

As the static target: the architecture's rotations and the end unit.

## Starting state

As the static target (§5); the target starts undetected. Speed 2 GU per step, energy 5,000 steps,
rotation 1 degree per step.

## Episode end

As the static target. Each step, before the MAV moves, a detected target flees; then a MAV farther
than ``detection_radius_gu`` is forgotten, and a nearer one not yet detected is detected with
probability ``detection_probability`` (a draw from the epoch's own stream, so a replay repeats it).

## Fitness

Equation 1, as the static target.

## Version history

- v1: mav 0.1, one Scenario class for every kind.
- v2: its own config class with the target's fields; the individual file's scenario block holds its
  fields only.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from mav.shared.scenarios.base import MAX_SIZE_GU, ScenarioSpec, SingleMavScenario

KERNEL_CODE = 1


class EvasiveScenario(SingleMavScenario):
    """The evasive target (docs/model.md §6.2)."""

    kind: Literal["evasive"] = "evasive"
    """evasive."""
    target_speed_fraction: float = Field(0.2, ge=0, le=100)
    """Target speed as a fraction of the MAV speed (0.2: the paper's Ms/5)."""
    detection_radius_gu: float = Field(35.0, ge=0, le=MAX_SIZE_GU)
    """The target can detect a MAV within this distance."""
    detection_probability: float = Field(0.5, ge=0, le=1)
    """Chance per step that an undetected MAV within the radius is detected."""

    @property
    def target_speed_gu_per_step(self) -> float:
        """Target speed in GU per step."""
        return self.target_speed_fraction * self.speed_gu_per_step


SPEC = ScenarioSpec(kind="evasive", config=EvasiveScenario, kernel_code=KERNEL_CODE, title="evasive target",
                    target_state="detected", target_alert="detected the MAV",
                    champion_file="evolved_evasive_arch5.json", report_figures=("success_vs_speed",))
EvasiveScenario.spec = SPEC
