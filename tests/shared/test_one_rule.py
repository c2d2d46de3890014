"""One rule, one place: every driver flies the same episodes (``kernel.rules``).

The rules of an episode (the endings and their codes, energy, hits and the team's damage window,
the episode's end, the evasive target's detection) are functions of ``kernel.rules`` that the
lanes, the scalar drivers and the envs' per-step entry point all call. Here, on random genomes,
architectures, scenarios, readings and cities, the four meet: the lanes equal the scalar driver
bit for bit, the per-step entry point driven by the same networks ends every MAV the same way on
the same step, and the readable references (``tests/shared/reference.py``, one MAV and the team)
agree on the endings, the outcome and the hits. A rule edited in one place and not in another
(or a new ending code one driver does not know) fails here.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mav.shared import kernel as K
from mav.shared.config import Architecture, Scenario
from mav.shared.kernel import stepper as S
from mav.shared.kernel.params import kernel_params
from mav.shared.kernel.step import scratch_width
from mav.shared.network import genome_length
from mav.shared.scenarios.base import World
from mav.shared.scenarios.city import City
from mav.shared.seeding import stream
from mav.shared.simulate import flee_directions, sample_starts, simulate
from tests.helpers import OTHER_READINGS
from tests.shared.reference import reference_epoch, reference_team_epoch

FIELDS = ("ending", "d_start", "d_end", "steps", "outcome", "length", "hits", "fitness", "successes",
          "half_successes")
OUTCOMES = {"fail": K.FAIL, "half_success": K.HALF_SUCCESS, "success": K.SUCCESS}
READINGS = ({}, OTHER_READINGS)  # the default, and every other reading at once


def _stepper(g, sc, arch, starts):
    """The envs' per-step entry point (``kernel.stepper``) driven by the genome's network
    (``stepper.run_networks``, as ``mav.envs.ChampionPolicy``): each MAV's ending and steps and
    each episode's outcome."""
    p = kernel_params(sc, arch)
    N, M = starts.n_epochs, sc.team_size
    mav = np.zeros((N, M, S.F_N))
    ep = np.zeros((N, S.E_N))
    status = np.zeros((N, S.S_N), dtype=np.int64)
    seed = np.zeros(N, dtype=np.uint64)
    obs = np.zeros((N, M, p.n_in))
    dirs = flee_directions(not arch.pitch)
    for n in range(N):
        S.begin(p, dirs, n, starts.mav_pos[n], starts.mav_azimuth_rad[n], starts.target_pos[n],
                starts.target_seed[n], mav, ep, status, seed, obs)
    w = np.zeros((N * M, scratch_width(p)))
    out = np.zeros((N * M, p.n_rot + 1))
    done = np.zeros(N, dtype=np.bool_)
    none = np.zeros((0, M, 3)), np.zeros((0, M)), np.zeros((0, 3)), np.zeros(0, dtype=np.uint64)
    for _ in range(sc.energy_steps + 1):
        if status[:, S.S_DONE].all():
            break
        S.run_networks(g, p, obs.reshape(N * M, p.n_in), w, out)
        S.step_envs(p, dirs, out.reshape(N, M, p.n_rot + 1), False, *none, np.zeros(1, np.int64), mav, ep,
                    status, seed, obs, done)
    assert status[:, S.S_DONE].all()
    return mav[:, :, S.F_ENDING].astype(int), mav[:, :, S.F_STEPS].astype(int), status[:, S.S_OUTCOME]


def _check(kind, n, gseed, energy, reading, city, genomes=3, epochs=8):
    sc = Scenario(kind=kind, energy_steps=energy, **reading,
                  **({"target_speed_fraction": 0.6} if kind == "evasive" else {}),
                  **({"world": World(city=City(seed=gseed % 3)), "start_margin_gu": 30.0} if city else {}))
    arch = Architecture.from_number(n)
    g = np.random.default_rng(gseed).uniform(-3, 3, (genomes, genome_length(arch, sc.n_inputs)))
    g[:2, -1] = -30.0  # two whose end unit stays quiet: flights to the box's edge, a crash or the energy's end
    # (24 episodes on 16 lanes: most long flights end on the lanes, the last TAIL on the scalar driver)
    starts = sample_starts(sc, arch, epochs, stream(gseed, 7))
    lanes, _ = simulate(g, sc, arch, starts)
    scalar, _ = simulate(g, sc, arch, starts, lanes=False)
    for f in FIELDS:
        assert np.array_equal(getattr(lanes, f), getattr(scalar, f)), f
    for i in range(genomes):
        if not city:  # the envs fly the empty box
            ending, steps, outcome = _stepper(g[i], sc, arch, starts)
            assert np.array_equal(ending, lanes.ending[i]) and np.array_equal(steps, lanes.steps[i])
            assert np.array_equal(outcome, lanes.outcome[i])
        for e in range(epochs):
            if kind == "team":
                _, _, endings, outcome, hits, length = reference_team_epoch(
                    g[i], sc, arch, starts.mav_pos[e], starts.mav_azimuth_rad[e], starts.target_pos[e], energy)
                assert [K.ENDING_NAMES[c] for c in lanes.ending[i, e]] == endings, (i, e)
                assert lanes.outcome[i, e] == OUTCOMES[outcome] and lanes.hits[i, e] == hits
                assert lanes.length[i, e] == length
            else:
                pos, _, end = reference_epoch(g[i], sc, arch, starts.mav_pos[e, 0], starts.mav_azimuth_rad[e, 0],
                                              starts.target_pos[e], starts.target_seed[e], energy)
                assert K.ENDING_NAMES[lanes.ending[i, e, 0]] == end, (i, e)
                assert lanes.steps[i, e, 0] == len(pos) - 1, (i, e)  # the moves made
    return lanes


@pytest.mark.slow
@settings(max_examples=14, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(kind=st.sampled_from(["static", "evasive", "team"]), n=st.integers(1, 24), gseed=st.integers(0, 10**6),
       energy=st.integers(1, 120), reading=st.sampled_from(READINGS), city=st.booleans())
def test_every_driver_follows_the_same_rules(kind, n, gseed, energy, reading, city):
    """Lanes == scalar == per-step entry point == reference, on random cases (short episodes: the
    references' arithmetic order differs, so long flights may part where an input jumps)."""
    _check(kind, n, gseed, energy, reading, city)


@pytest.mark.parametrize("kind", ["static", "evasive", pytest.param("team", marks=pytest.mark.slow)])
def test_every_ending_is_met_by_every_driver(kind):
    """Fixed cases that meet every ending code (a hit, a shot fired away, leaving the box, energy
    spent, a crash) and, for the team, a half success and a success."""
    from tests.helpers import pursuit_genome

    seen = set()
    for n, city, energy in ((5, False, 60), (5, True, 150), (1, False, 300), (3, True, 300)):
        res = _check(kind, n, 17 + n, energy, {}, city)
        seen |= set(res.ending.ravel().tolist())
        arch = Architecture.from_number(n)
        sc = Scenario(kind=kind, energy_steps=energy, **({"target_speed_fraction": 0.3} if kind == "evasive" else {}))
        g = np.stack([pursuit_genome(arch, sc.n_inputs)] * 2)
        st_ = sample_starts(sc, arch, 8, stream(n, 3))
        a, _ = simulate(g, sc, arch, st_)
        b, _ = simulate(g, sc, arch, st_, lanes=False)
        assert np.array_equal(a.ending, b.ending) and np.array_equal(a.outcome, b.outcome)
        seen |= set(a.ending.ravel().tolist())
    assert {K.HIT, K.FIRED_AWAY, K.LEFT_BOX, K.OUT_OF_ENERGY, K.CRASHED} <= seen
