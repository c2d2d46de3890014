"""From configuration to kernel call: start conditions, parameters, results, fitness (docs/model.md §5, §6).

The data flow: ``sample_starts`` draws the epochs once per generation (common random numbers for
the whole population), ``simulate`` makes one batch-kernel call over (P individuals x E epochs x M
MAVs), ``fitness`` applies equations 1 and 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba
import numpy as np

from mav.shared import kernel as K
from mav.shared.config import Architecture, Scenario
from mav.shared.errors import MavError
from mav.shared.kernel import Recording, kernel_params
from mav.shared.kernel.city import city_arrays
from mav.shared.network import layout
from mav.shared.scenarios.city import clear_points

__all__ = ["BatchResult", "Recording", "Starts", "alpha", "fitness", "flee_directions", "kernel_params",
           "sample_starts", "simulate"]


@dataclass(frozen=True)
class Starts:
    """Start conditions of E epochs (docs/model.md §5): the same for every individual of a generation.

    mav_pos (E, M, 3) GU; mav_azimuth_rad (E, M), heading f = (sin a, 0, cos a);
    target_pos (E, 3) GU; target_seed (E,) uint64, the seed of each epoch's own target stream.
    """

    mav_pos: np.ndarray
    mav_azimuth_rad: np.ndarray
    target_pos: np.ndarray
    target_seed: np.ndarray

    @property
    def n_epochs(self) -> int:
        return self.mav_pos.shape[0]

    def subset(self, idx) -> Starts:
        """The epochs at ``idx`` (an index array or slice)."""
        return Starts(self.mav_pos[idx], self.mav_azimuth_rad[idx], self.target_pos[idx], self.target_seed[idx])


def sample_starts(scenario: Scenario, arch: Architecture, n_epochs: int, rng: np.random.Generator) -> Starts:
    """Draw ``n_epochs`` start conditions (docs/model.md §5; docs/model.md §6.3 for teams).

    Per epoch, one row of uniforms: the target centre (3), every MAV's position (3 M) and heading
    azimuth (M); an epoch whose MAVs start too close to the target, or, in a city, a MAV or the
    target too close to a building (docs/model.md §11), is drawn again.
    """
    w = scenario.world
    size = np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu])
    m_lo = np.full(3, scenario.start_margin_gu)
    m_span = size - 2 * scenario.start_margin_gu
    t_pad = scenario.target_radius_gu + scenario.target_margin_gu
    t_span = size - 2 * t_pad
    M = scenario.team_size
    E = n_epochs
    min_d2 = scenario.min_start_distance_gu**2
    city = w.city
    buildings = w.buildings()
    todo = None  # None: every epoch (the first draw); then the indices of epochs drawn again
    for _ in range(10_000):
        n = E if todo is None else todo.size
        u = rng.random((n, 3 + 4 * M))
        t = t_pad + u[:, :3] * t_span
        p = m_lo + u[:, 3 : 3 + 3 * M].reshape(n, M, 3) * m_span
        if not arch.pitch:
            # planar task: the target and every MAV share one altitude (docs/model.md §5, §6.3)
            p[:, :, 1] = p[:, :1, 1]
            t[:, 1] = p[:, 0, 1]
        a = (2.0 * math.pi) * u[:, 3 + 3 * M :]
        bad = (((p - t[:, None, :]) ** 2).sum(axis=2) < min_d2).any(axis=1)
        if city is not None:  # starts and targets clear of the buildings (docs/model.md §11)
            bad |= ~clear_points(t, buildings, city.target_clearance_gu, scenario.target_radius_gu)
            bad |= ~clear_points(p.reshape(-1, 3), buildings, city.start_clearance_gu).reshape(n, M).all(axis=1)
        if todo is None:
            tgt, mav, az = t, p, a
            todo = np.flatnonzero(bad)
        else:
            tgt[todo], mav[todo], az[todo] = t, p, a
            todo = todo[bad]
        if todo.size == 0:
            break
    else:
        city_note = " and the city's clearances (docs/model.md §11)" if city is not None else ""
        raise MavError(f"min_start_distance_gu {scenario.min_start_distance_gu}{city_note} cannot be met in this box")
    seeds = rng.integers(0, 2**63, size=E, dtype=np.int64).astype(np.uint64)
    return Starts(mav, az, tgt, seeds)


def flee_directions(planar: bool) -> np.ndarray:
    """The 26 flee candidates of docs/model.md §6.2 as unit vectors (K, 3); the 8 horizontal ones if planar.

    Order: straight up, straight down, then for elevations -45, 0, +45 degrees the azimuths
    0, 45, ..., 315 degrees (x = cos(el) sin(az), y = sin(el), z = cos(el) cos(az)).
    """
    dirs = []
    if not planar:
        dirs += [(0.0, 1.0, 0.0), (0.0, -1.0, 0.0)]
    for el_deg in ((0,) if planar else (-45, 0, 45)):
        el = math.radians(el_deg)
        for k in range(8):
            a = math.radians(45 * k)
            dirs.append((math.cos(el) * math.sin(a), math.sin(el), math.cos(el) * math.cos(a)))
    return np.array(dirs, dtype=np.float64)


@lru_cache(maxsize=2)
def _flee_dirs(planar: bool) -> np.ndarray:
    dirs = flee_directions(planar)
    dirs.setflags(write=False)
    return dirs


@dataclass(frozen=True)
class BatchResult:
    """What one kernel call measured.

    ending, d_start, d_end, steps: (P, E, M); outcome (FAIL / HALF_SUCCESS / SUCCESS), length
    (steps the episode ran) and hits: (P, E); fitness (equation 1 or 2), successes and
    half_successes: (P,).
    """

    ending: np.ndarray
    d_start: np.ndarray
    d_end: np.ndarray
    steps: np.ndarray
    outcome: np.ndarray
    length: np.ndarray
    hits: np.ndarray
    fitness: np.ndarray
    successes: np.ndarray
    half_successes: np.ndarray
    best: int = 0
    # index of the best individual (highest fitness, NaN the worst, ties the lower index)

    @property
    def agent_steps(self) -> int:
        """MAV-steps simulated: one MAV advancing one step is one agent-step."""
        return int(self.steps.sum())


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a C-contiguous, writable array of ``dtype``, copied only when it is not one already.

    numba types a read-only array (what ``np.asarray`` of a JAX array, ``np.frombuffer`` or a
    read-only memmap give) and every other dtype or layout apart: each would compile a second
    specialisation of the kernel, minutes on a cold cache, for the same results.
    """
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def check_batch_memory(P: int, G: int, E: int, M: int) -> None:
    """Refuse, before anything is allocated, a batch of P genomes of G genes on E epochs of M MAVs
    whose arrays (two copies of the genomes, the per-episode outputs) need more memory than the
    machine can give: one line, not numpy's MemoryError."""
    from mav.shared.config import available_memory_bytes

    need = P * (2 * G * 8 + E * (M * 21 + 9) + 16)
    if need <= 1 << 28:  # a generation's batch: no read of /proc/meminfo in the per-generation loop
        return
    have = available_memory_bytes()
    if have is not None and need > have:
        raise MavError(f"a batch of {P:,} genomes x {E:,} epochs needs about {need / 2**30:.1f} GiB; "
                       f"{have / 2**30:.1f} GiB is available")


def _check_genomes(genomes: np.ndarray, scenario: Scenario, arch: Architecture) -> np.ndarray:
    g = kernel_array(genomes)
    if g.ndim == 1:
        g = g[None, :]
    need = layout(arch, scenario.n_inputs).genome_length
    if g.ndim != 2 or g.shape[1] != need:
        raise MavError(f"genome has {g.shape[-1]} genes, {arch.describe()} needs {need}")
    return g


def simulate(genomes: np.ndarray, scenario: Scenario, arch: Architecture, starts: Starts, *,
             record: bool = False, lanes: bool = True) -> tuple[BatchResult, Recording | None]:
    """One batch-kernel call: every genome (P, G) on every epoch of ``starts``.

    ``lanes``: let the kernel run single-MAV episodes on its SIMD lanes where it can (``kernel.lanes``;
    the same results bit for bit). False keeps it on the scalar drivers, for tests and benchmarks.
    """
    if len(np.shape(genomes)) == 2:
        check_batch_memory(np.shape(genomes)[0], np.shape(genomes)[1], starts.n_epochs, scenario.team_size)
    g = _check_genomes(genomes, scenario, arch)
    p = kernel_params(scenario, arch)
    dirs = _flee_dirs(not arch.pitch)
    P, E, M = g.shape[0], starts.n_epochs, scenario.team_size
    if starts.mav_pos.shape[1] != M:
        raise MavError(f"start conditions are for {starts.mav_pos.shape[1]} MAVs, the scenario has {M}")
    ending = np.zeros((P, E, M), dtype=np.int8)
    d_start = np.zeros((P, E, M))
    d_end = np.zeros((P, E, M))
    steps = np.zeros((P, E, M), dtype=np.int32)
    outcome = np.zeros((P, E), dtype=np.int8)
    length = np.zeros((P, E), dtype=np.int32)
    hits = np.zeros((P, E), dtype=np.int32)
    fit = np.zeros(P)
    succ = np.zeros(P, dtype=np.int32)
    half = np.zeros(P, dtype=np.int32)
    best = np.zeros(1, dtype=np.int64)
    rec = None
    if record:
        T1 = scenario.energy_steps + 1
        rec = (np.zeros((P * E, M, T1, K.N_REC_MAV)), np.zeros((P * E, M, T1, p.n_in + p.n_rot + 1)),
               np.zeros((P * E, T1, K.N_REC_TARGET)))
    # workers: numba's thread count; episodes are handed out to them dynamically
    K.run_batch(g, p, dirs, numba.get_num_threads(), kernel_array(starts.mav_pos), kernel_array(starts.mav_azimuth_rad),
                kernel_array(starts.target_pos), kernel_array(starts.target_seed, np.uint64), ending, d_start, d_end, steps, outcome, length, hits,
                fit, succ, half, best, rec, city_arrays(scenario.world, scenario.speed_gu_per_step), lanes)
    result = BatchResult(ending, d_start, d_end, steps, outcome, length, hits, fit, succ, half, int(best[0]))
    return result, (Recording(*rec) if rec is not None else None)


def alpha(result: BatchResult) -> np.ndarray:
    """d_start - d_end per MAV (P, E, M); 0 for a MAV that left the box, crashed or ran out of energy."""
    lost = (result.ending == K.LEFT_BOX) | (result.ending == K.OUT_OF_ENERGY) | (result.ending == K.CRASHED)
    return np.where(lost, 0.0, result.d_start - result.d_end)


def fitness(result: BatchResult, scenario: Scenario) -> np.ndarray:
    """Equation 1 (docs/model.md §6.1, §6.2) or equation 2 (docs/model.md §6.3) per individual (P,), as numpy code.

    The kernel scores every batch itself (``BatchResult.fitness``, the figure evolution uses);
    this readable version is the reference tests hold it to. <alpha> is the mean over epochs (and
    team members); beta and gamma are counts of successful and half-successful epochs (gamma is
    always 0 outside the team scenario).
    """
    a = alpha(result).mean(axis=(1, 2))
    beta = (result.outcome == K.SUCCESS).sum(axis=1)
    gamma = (result.outcome == K.HALF_SUCCESS).sum(axis=1)
    return a + scenario.success_bonus * beta + scenario.half_success_bonus * gamma
