"""The kernel against the readable reference (tests/shared/reference.py), step by step."""

from __future__ import annotations

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.config import Architecture, Scenario
from mav.shared.network import genome_length
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate
from tests.helpers import pursuit_genome
from tests.shared.reference import reference_epoch

# Long enough for real flights; short enough that rounding differences (1e-13) have not been
# amplified by a discontinuous input (a target crossing +-180 degrees behind the MAV).
STEPS = 200


def _compare(sc, arch, genomes, n_epochs=6, edge_deg=0.0):
    """The kernel's flights against the reference's; with ``edge_deg`` > 0, each only up to the
    first step whose sensed angles come within ``edge_deg`` of a jump of an input (there rounding,
    not the model, picks the input). Returns the steps compared."""
    st = sample_starts(sc, arch, n_epochs, stream(11, 2))
    res, rec = simulate(genomes, sc, arch, st, record=True)
    E = st.n_epochs
    compared = 0
    for p in range(genomes.shape[0]):
        for e in range(E):
            margins: list[float] = []
            ref_pos, ref_tgt, ref_end = reference_epoch(genomes[p], sc, arch, st.mav_pos[e, 0], st.mav_azimuth_rad[e, 0],
                                                        st.target_pos[e], st.target_seed[e], STEPS, margins)
            n = len(ref_pos)
            near = [t for t, m in enumerate(margins) if m < edge_deg]
            if near:
                n, ref_end = near[0] + 1, "still_flying"  # positions up to the step that sensed it
            k = rec.pos_world[p * E + e, 0, :n]
            assert np.allclose(k, ref_pos[:n], atol=1e-6), (p, e)
            compared += n - 1
            if ref_end != "still_flying":
                assert K.ENDING_NAMES[res.ending[p, e, 0]] == ref_end
            if sc.kind == "evasive":
                assert np.allclose(rec.target_pos_world[p * E + e, : min(n, len(ref_tgt))], ref_tgt[:n], atol=1e-6)
    return compared


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6, 11, 14, 17, 23])
def test_kernel_matches_reference_on_random_genomes(n):
    arch = Architecture.from_number(n)
    sc = Scenario()
    rng = np.random.default_rng(n)
    g = rng.uniform(-3, 3, (4, genome_length(arch, 4)))
    g[:, -1] = -30.0  # keep the end unit quiet so the epochs are long enough to compare
    _compare(sc, arch, g)


@pytest.mark.parametrize("kind", ["static", "evasive"])
@pytest.mark.parametrize("n", [1, 3, 5])
def test_kernel_matches_reference_on_pursuit(kind, n):
    arch = Architecture.from_number(n)
    sc = Scenario(kind=kind, **({"target_speed_fraction": 0.5} if kind == "evasive" else {}))
    _compare(sc, arch, pursuit_genome(arch)[None, :])


OUTCOMES = {"fail": K.FAIL, "half_success": K.HALF_SUCCESS, "success": K.SUCCESS}


def _compare_team(sc, arch, genomes, n_epochs=5, seed=3):
    """The kernel's team flights (recorded, and on the lanes without recording) against the
    reference's: every flying MAV's position at every step, the endings, the outcome, the hits and
    the epoch's length. Returns the MAV-steps compared and the hits."""
    from tests.shared.reference import reference_team_epoch

    st = sample_starts(sc, arch, n_epochs, stream(seed, 4))
    res, rec = simulate(genomes, sc, arch, st, record=True)
    lanes, _ = simulate(genomes, sc, arch, st)
    for f in ("ending", "d_end", "steps", "outcome", "length", "hits", "fitness"):
        assert np.array_equal(getattr(res, f), getattr(lanes, f)), f
    E, compared, hits = st.n_epochs, 0, 0
    for p in range(genomes.shape[0]):
        for e in range(E):
            track, alive, endings, outcome, ref_hits, length = reference_team_epoch(
                genomes[p], sc, arch, st.mav_pos[e], st.mav_azimuth_rad[e], st.target_pos[e], sc.energy_steps)
            k = p * E + e
            assert res.length[p, e] == length, (p, e)
            for m in range(sc.team_size):
                rows = np.flatnonzero(alive[m])
                assert np.allclose(rec.pos_world[k, m, rows], track[m, rows], atol=1e-6), (p, e, m)
                assert np.allclose(rec.pos_world[k, m, length], track[m, length], atol=1e-6), (p, e, m)
                compared += rows.size
            assert [K.ENDING_NAMES[c] for c in res.ending[p, e]] == endings, (p, e)
            assert res.outcome[p, e] == OUTCOMES[outcome] and res.hits[p, e] == ref_hits, (p, e)
            hits += ref_hits
    return compared, hits


@pytest.mark.parametrize("n", [1, 5, 11, 17])
def test_team_kernel_matches_the_team_reference(n):
    """The team (docs/model.md §6.3) against its own reference: random genomes that fly long, and
    pursuers that hit, so the damage window, second hits and stopped teammates are all met."""
    arch = Architecture.from_number(n)
    sc = Scenario(kind="team", energy_steps=150)
    g = np.random.default_rng(n).uniform(-3, 3, (3, genome_length(arch, sc.n_inputs)))
    g[:2, -1] = -30.0  # two whose end unit stays quiet: flights to the box's edge or the energy's end
    compared, _ = _compare_team(sc, arch, g)
    assert compared > 1000


@pytest.mark.parametrize("n", [1, pytest.param(5, marks=pytest.mark.slow)])
def test_team_pursuers_match_the_team_reference(n):
    arch = Architecture.from_number(n)
    sc = Scenario(kind="team", energy_steps=400, damage_duration_steps=30)
    g = pursuit_genome(arch, sc.n_inputs)[None, :]
    _, hits = _compare_team(sc, arch, g, n_epochs=12)
    assert hits > 0
