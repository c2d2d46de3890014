"""The SIMD lane driver (``kernel.lanes``) gives the scalar driver's results bit for bit.

Every single-MAV episode in the empty box runs on lanes; the scalar driver (``simulate(...,
lanes=False)``) is the readable one that the reference tests hold to the model. Here the two meet
on every architecture, on the target's flight, on the readings, on batches smaller than the lanes
and on episodes of very different lengths, at one and two threads.
"""

from __future__ import annotations

import numba
import numpy as np
import pytest

from mav.shared.config import Architecture, Scenario
from mav.shared.kernel.lanes import LANES
from mav.shared.network import genome_length, layout
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate
from tests.helpers import OTHER_READINGS, OTHER_UNITS, pursuit_genome

FIELDS = ("ending", "d_start", "d_end", "steps", "outcome", "length", "hits", "fitness", "successes",
          "half_successes")


def _same(sc, arch, g, starts, threads=None):
    """Run both drivers; assert every output equal; return the lane result."""
    old = numba.get_num_threads()
    try:
        if threads:
            numba.set_num_threads(threads)
        lane, _ = simulate(g, sc, arch, starts)
        scalar, _ = simulate(g, sc, arch, starts, lanes=False)
    finally:
        numba.set_num_threads(old)
    for f in FIELDS:
        assert np.array_equal(getattr(lane, f), getattr(scalar, f)), f
    assert lane.best == scalar.best
    return lane


def _genomes(arch, sc, n, seed, scale=3.0):
    g = np.random.default_rng(seed).uniform(-scale, scale, (n, genome_length(arch, sc.n_inputs)))
    g[0, -1] = -30.0  # an end unit that stays quiet: a flight to the box's edge or the energy's end
    return g


@pytest.mark.parametrize("kind", ["static", "evasive", "team"])
def test_every_architecture_on_lanes_equals_the_scalar_driver(kind):
    extra = {"target_speed_fraction": 0.8} if kind == "evasive" else {}
    sc = Scenario(kind=kind, energy_steps=400, **extra)
    steps = 0
    for n in range(1, 25):
        arch = Architecture.from_number(n)
        g = _genomes(arch, sc, 6, n)
        lay = layout(arch, sc.n_inputs)
        if lay.n_hidden == 0 and lay.n_mem == 0 and lay.discrete:
            g[1] = pursuit_genome(arch, sc.n_inputs)  # flies to the target and fires
        res = _same(sc, arch, g, sample_starts(sc, arch, 7, stream(11, n)))
        steps += int(res.steps.sum())
    assert steps > 50_000  # long flights, not only first-step firings


@pytest.mark.parametrize("kind", ["evasive", "team"])
def test_pursuers_hit_the_target_on_lanes(kind):
    sc = Scenario(kind=kind, **({"target_speed_fraction": 0.5} if kind == "evasive" else {}))
    arch = Architecture.from_number(5)
    g = np.stack([pursuit_genome(arch, sc.n_inputs)] * 3)
    res = _same(sc, arch, g, sample_starts(sc, arch, 40, stream(2, 2)))
    assert res.successes.sum() + res.half_successes.sum() > 0


def test_the_readings_on_lanes_equal_the_scalar_driver():
    for kind, n, extra in (("static", 5, OTHER_READINGS), ("evasive", 6, OTHER_READINGS), ("team", 11, OTHER_READINGS),
                           ("static", 11, OTHER_UNITS), ("static", 17, OTHER_READINGS)):
        sc = Scenario(kind=kind, energy_steps=300, **extra)
        arch = Architecture.from_number(n)
        _same(sc, arch, _genomes(arch, sc, 5, 100 + n), sample_starts(sc, arch, 6, stream(5, n)))


@pytest.mark.parametrize("kind", ["static", "team"])
@pytest.mark.parametrize("n_episodes", [1, 3, LANES - 1, LANES + 1, 5 * LANES + 3])
def test_batches_smaller_or_larger_than_the_lanes(n_episodes, kind):
    sc = Scenario(kind=kind, energy_steps=600)
    arch = Architecture.from_number(23)  # hidden layer and Elman memory
    g = _genomes(arch, sc, n_episodes, n_episodes)
    _same(sc, arch, g, sample_starts(sc, arch, 1, stream(9, n_episodes)))


def test_uneven_lengths_and_two_threads():
    """Half the genomes fire at once, some fly to the energy's end: lanes refill and compact; one
    and two threads hand the episodes out differently and agree."""
    sc = Scenario(kind="static", energy_steps=2000)
    arch = Architecture.from_number(11)
    g = _genomes(arch, sc, 40, 7, scale=10.0)
    g[: 20, -1] = -50.0
    starts = sample_starts(sc, arch, 8, stream(9, 9))
    one = _same(sc, arch, g, starts, threads=1)
    two = _same(sc, arch, g, starts, threads=2)
    for f in FIELDS:
        assert np.array_equal(getattr(one, f), getattr(two, f)), f
    lengths = one.steps[:, :, 0]
    assert lengths.min() <= 1 and lengths.max() == sc.energy_steps  # the spread the refills must absorb


@pytest.mark.slow  # compiles run_single_lanes as an entry point of its own: 11 s on a fresh cache
def test_the_lane_driver_itself_runs_the_episodes():
    """``run_single_lanes`` called directly (not through ``run_batch``'s choice of driver) fills
    every episode's outputs but the last few, which ``finish_single_lanes`` completes, with the
    scalar driver's values."""
    from mav.shared.kernel import kernel_params
    from mav.shared.kernel.lanes import TAIL
    from mav.shared.kernel.lanes_single import finish_single_lanes, run_single_lanes
    from mav.shared.kernel.step import scratch_width
    from mav.shared.simulate import flee_directions

    sc = Scenario(kind="evasive", energy_steps=500, target_speed_fraction=0.7)
    arch = Architecture.from_number(9)
    g = _genomes(arch, sc, 5, 3)
    starts = sample_starts(sc, arch, 9, stream(1, 2))
    ref, _ = simulate(g, sc, arch, starts, lanes=False)
    P, E = g.shape[0], starts.n_epochs
    out = [np.full((P, E, 1), -1, np.int8), np.zeros((P, E, 1)), np.zeros((P, E, 1)), np.zeros((P, E, 1), np.int32),
           np.full((P, E), -1, np.int8), np.zeros((P, E), np.int32), np.ones((P, E), np.int32)]
    p = kernel_params(sc, arch)
    dirs = flee_directions(not arch.pitch)
    S, seed, lane_k, nl = run_single_lanes(g, p, dirs, starts.mav_pos, starts.mav_azimuth_rad, starts.target_pos,
                                           starts.target_seed, np.zeros(1, np.int64), *out, 0, None, None)
    assert 0 < nl <= TAIL and (out[4] == -1).sum() == nl  # the last episodes left to the scalar driver
    scratch = (np.zeros((1, 12)), np.zeros(scratch_width(p)), np.zeros(3))
    finish_single_lanes(S, seed, lane_k, nl, g, p, dirs, E, out[0], out[2], out[3], out[4], out[5], out[6], *scratch, None, None)
    for name, arr in zip(("ending", "d_start", "d_end", "steps", "outcome", "length", "hits"), out, strict=True):
        assert np.array_equal(arr, getattr(ref, name)), name


@pytest.mark.parametrize("kind", ["evasive", "team"])
def test_the_scalar_driver_finishes_the_last_episodes_from_where_the_lanes_are(kind):
    """Of TAIL + 2 episodes (one thread), the lanes fly all until two have ended, then leave the TAIL
    others, mid-flight, to the scalar driver (``episode.single_steps``, ``team_steps``): the target's
    detection and flight, the team's damage, hits and stopped MAVs, and the networks' memory carry
    over, so every output is the scalar driver's from the start."""
    from mav.evolver.bench import packaged_individual
    from mav.shared.kernel.lanes import TAIL

    ind = packaged_individual(kind)
    sc, arch = ind.experiment.scenario, ind.experiment.architecture
    starts = sample_starts(sc, arch, TAIL + 2, stream(5, 1))
    lane = _same(sc, arch, ind.genome_array[None, :], starts, threads=1)
    lengths = np.sort(lane.length.ravel())
    assert 0 < lengths[1] < lengths[2]  # the last TAIL were still flying when the second ended
    if kind == "team":
        assert lane.hits.sum() > 0 and (lane.ending[0] == 0).any()  # hits, and MAVs that flew to the end
