"""One team epoch in the 6-DoF flight model (docs/model.md §13.6): the kernel's rules on four
aircraft, and the shipped team champion flown where it succeeds kinematically. Cost: the rules
tests about a second; the champion's about 4 s (slow with its kinematic side on a fresh cache)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mav.shared.config import Architecture, Scenario
from mav.shared.individual import load_individual
from mav.shared.network import genome_length
from mav.shared.simulate import sample_starts, simulate
from mav.transfer.team import fly_team_epoch, matched_units

SAVED = Path(__file__).resolve().parents[2] / "saved_individuals"
TEAM = Scenario(kind="team")
ARCH1 = Architecture.from_number(1)  # yaw only, discrete


def _genome(yaw_bias: float, fire_bias: float) -> np.ndarray:
    g = np.zeros(genome_length(ARCH1, TEAM.n_inputs))
    g[-2:] = [yaw_bias, fire_bias]
    return g


def _kinematic(genome, sc, starts):
    res = simulate(genome[None], sc, ARCH1, starts, lanes=False)
    return res[0] if isinstance(res, tuple) else res


def test_matched_units_make_each_scenario_fly_at_cruise():
    assert matched_units(TEAM).gu_m == pytest.approx(2.0)  # 1 GU a step at 0.2 s and 10 m/s
    assert matched_units(Scenario()).gu_m == pytest.approx(1.0)  # the static target's 2 GU a step


def test_a_team_that_fires_at_once_ends_as_the_kinematic_team_does():
    """Every MAV fires on step 0 (no flight at all): the endings, steps, hits and outcome are the
    kernel's, MAV by MAV, on starts where some MAV starts within the target's radius or none does."""
    g = _genome(0.0, 10.0)
    starts = sample_starts(TEAM, ARCH1, 3, np.random.default_rng(4))
    kin = _kinematic(g, TEAM, starts)
    names = {1: "success", 2: "fired_away"}
    for e in range(3):
        r = fly_team_epoch(g, TEAM, ARCH1, starts.mav_pos[e], starts.mav_azimuth_rad[e], starts.target_pos[e],
                           units=matched_units(TEAM))
        assert r.endings == [names[int(k)] for k in kin.ending[0, e]]
        assert r.steps == [0, 0, 0, 0] and r.length == int(kin.length[0, e]) == 1
        assert r.outcome == ("fail", "half_success", "success")[int(kin.outcome[0, e])]


def test_a_team_that_never_fires_runs_out_of_energy_or_leaves_the_box():
    sc = TEAM.model_copy(update={"energy_steps": 40})
    g = _genome(0.2, -10.0)
    starts = sample_starts(sc, ARCH1, 1, np.random.default_rng(5))
    r = fly_team_epoch(g, sc, ARCH1, starts.mav_pos[0], starts.mav_azimuth_rad[0], starts.target_pos[0],
                       units=matched_units(sc), record=True)
    assert r.outcome == "fail" and r.hits == 0 and r.length == 40
    assert set(r.endings) <= {"out_of_energy", "left_box"} and max(r.steps) == 40
    assert r.paths_gu.shape == (4, 41, 3) and r.bank_deg.shape == (4, 41)
    # 40 ticks of 0.2 s at 10 m/s, 2 m a GU: about 40 GU from each start
    flown = np.linalg.norm(r.paths_gu[:, -1] - r.paths_gu[:, 0], axis=1)
    assert np.all(np.abs(flown - 40.0) < 4.0)


def test_the_team_scenario_only():
    with pytest.raises(ValueError, match="team scenario"):
        fly_team_epoch(_genome(0, 0), Scenario(), ARCH1, np.zeros((4, 3)), np.zeros(4), np.zeros(3))


@pytest.mark.slow
def test_the_team_champion_succeeds_in_6dof_where_it_does_kinematically():
    """team_arch1.json on its first 3 epochs of seed 1 (measured on 6: all succeed in both models,
    the 6-DoF lengths within 5 steps of the kinematic ones)."""
    ind = load_individual(SAVED / "team_arch1.json")
    sc, arch, g = ind.experiment.scenario, ind.experiment.architecture, ind.genome_array
    starts = sample_starts(sc, arch, 3, np.random.default_rng(1))
    kin = _kinematic(g, sc, starts)
    for e in range(3):
        r = fly_team_epoch(g, sc, arch, starts.mav_pos[e], starts.mav_azimuth_rad[e], starts.target_pos[e],
                           units=matched_units(sc))
        assert int(kin.outcome[0, e]) == 2 and r.outcome == "success"
        assert abs(r.length - int(kin.length[0, e])) <= 10
