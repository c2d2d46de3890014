"""The batch: every (individual x epoch) episode of a generation, then scoring.

``run_batch`` picks one of four compiled entry points by what the batch needs: the single-MAV or
the team episodes, on the SIMD lanes (``kernel.lanes``) or on the scalar drivers (``episode``),
the latter with or without recording and a city. Each entry point is compiled the first time a
run uses it, and cached: the main job (the static target on the lanes) compiles its own path
only, not the team's or the city's. The city travels as None or as a tuple of arrays, two types to
numba, so the drivers' city code is compiled only into the specialisations that have one; the
recording is always a tuple of arrays, with no step rows when nothing is recorded
(``record.no_recording``), so that the scalar drivers recording and not are one specialisation
(``mav warm`` compiles every path ahead: ``kernel.warm``).

Shapes use one alphabet: P individuals, E epochs, M MAVs in a team, T steps, G genes.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from numba import njit

from mav.shared.kernel.episode import run_single_episode, run_team_episode
from mav.shared.kernel.intrinsics import atomic_fetch_add
from mav.shared.kernel.lanes import kin_code
from mav.shared.kernel.lanes_single import finish_single_lanes, run_single_lanes
from mav.shared.kernel.lanes_team import finish_team_lanes, run_team_lanes
from mav.shared.kernel.params import KIND_TEAM
from mav.shared.kernel.pool import COUNTER_SLOTS, DONE, pool_for
from mav.shared.kernel.record import episode_rec, no_recording
from mav.shared.kernel.rules import HALF_SUCCESS, SUCCESS, counts_alpha
from mav.shared.kernel.step import scratch_width

_PAD = 32  # float64 slots between per-thread scratch arrays (256 bytes)


def run_batch(genomes, p, flee_dirs, n_workers, mav_pos0, mav_azimuth0, target_pos0, target_seed,
              out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits,
              out_fitness, out_successes, out_half, out_best, rec=None, city=None, lanes=True):
    """Run every (individual, epoch) episode to its end, then score every individual.

    genomes (P, G); p the model's ``Params``; flee_dirs (K, 3); mav_pos0 (E, M, 3); mav_azimuth0
    (E, M) radians; target_pos0 (E, 3); target_seed (E,) uint64. Outputs: out_ending, out_d_start,
    out_d_end, out_steps (P, E, M); out_outcome, out_length, out_hits (P, E); out_fitness
    (equation 1 or 2), out_successes and out_half (successful and half-successful epochs) (P,);
    out_best (1,) the index of the best individual (NaN the worst, ties the lower index). ``rec``:
    None, or (rec_mav (P*E, M, T+1, N_REC_MAV), rec_net (P*E, M, T+1, n_in + n_out), rec_target
    (P*E, T+1, N_REC_TARGET)). ``city``: None, or the tuple of ``kernel.city.city_arrays``.
    ``lanes``: run episodes without recording on the SIMD lanes of ``kernel.lanes`` (the same
    results, bit for bit; False: the scalar drivers for everything).

    Scheduling is dynamic: ``n_workers`` workers (threads, each in a compiled function that
    releases the GIL) take the next episode from a shared atomic counter, so long and short
    episodes (evolved controllers fly thousands of steps, half of random ones fire at once) balance
    across threads. Each episode writes only its own slots, so the results do not depend on the
    thread count. (Threads of ``kernel.pool`` rather than numba's ``prange``: a parallel loop costs
    a compile of its own, 8 of the main job's 32 seconds.)
    """
    n_workers = max(1, min(n_workers, genomes.shape[0] * mav_pos0.shape[0]))
    single = p.kind != KIND_TEAM  # the scenario switch: one MAV in locals, or a team in rows
    pool = pool_for(n_workers) if n_workers > 1 else None  # None: one worker, this thread
    counter = pool.counter if pool is not None else np.zeros(COUNTER_SLOTS, dtype=np.int64)
    outs = (out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits)
    if single:
        args = (genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed, counter, *outs)
    else:  # the team's target does not flee: no flee directions, no target stream
        args = (genomes, p, mav_pos0, mav_azimuth0, target_pos0, counter, *outs)
    if lanes and rec is None:
        worker, args = lanes_entry(single, kin_code(p), int(p.perturbed)), (*args, city)
    else:  # recording or not, one specialisation of the scalar drivers (``record.recording``)
        rec = no_recording(p.team_size) if rec is None else rec
        worker, args = (worker_single if single else worker_team), (*args, rec, city)
        if single:  # the perturbations (docs/model.md §14): None compiles none of their code
            args = (*args, p if p.perturbed else None)
    if pool is None:
        worker(*args)
    else:
        try:
            pool.run(worker, args)
        finally:
            pool.lock.release()
    score_batch(out_ending, out_d_start, out_d_end, out_outcome, p, out_fitness, out_successes, out_half, out_best)


@njit(cache=True)
def score_batch(ending, d_start, d_end, outcome, p, out_fitness, out_successes, out_half, out_best):
    """``score``, then the best individual into out_best[0]: one call from ``run_batch``."""
    score(ending, d_start, d_end, outcome, p, out_fitness, out_successes, out_half)
    out_best[0] = best_index(out_fitness)


@njit(cache=True, forceinline=True, error_model="numpy")
def _scratch(p):
    """One worker's scratch, written every step, in one buffer padded by 256 bytes on each side so
    that two threads' scratch never shares a cache line (false sharing halved the 2-thread
    speed-up): state (M, 12), w (M * W), target (3,), energy (M,), flying (M,)."""
    M = p.team_size
    n_w = M * scratch_width(p)  # per MAV: inputs, memory, hidden, activations
    buf = np.zeros(_PAD + M * 12 + _PAD + n_w + _PAD + 3 + _PAD + 2 * M + _PAD)
    o = _PAD
    state = buf[o : o + M * 12].reshape((M, 12))
    o += M * 12 + _PAD
    w = buf[o : o + n_w]
    o += n_w + _PAD
    target = buf[o : o + 3]
    o += 3 + _PAD
    energy = buf[o : o + M]  # whole numbers of steps, kept as floats
    flying = np.zeros(M + 16 * _PAD, dtype=np.bool_)[8 * _PAD : 8 * _PAD + M]
    return state, w, target, energy, flying


@cache
def lanes_entry(single: bool, kin: int, pert: int):
    """The lanes' worker for single-MAV (``single``) or team episodes under the readings ``kin``
    (``lanes.kin_code``): a function of its own per combination, ``kin`` a constant in it (numba
    freezes a closure's values), so the readings' branches fold away in the lanes' loops and each
    reading a run uses is compiled, and cached, the first time it is used (numba keys a closure's
    cache entry by its values). One worker runs episodes from the shared ``counter`` on its lanes
    until none is left; the scalar driver finishes its last few (``lanes.TAIL``). ``pert`` (1: the
    perturbed step of docs/model.md §14, single MAV only) reaches the lanes as None or as ``p``: two
    types, so that the default worker compiles none of the perturbations' code (``lanes_single``)."""
    perturbed = bool(pert)
    if single:
        @njit(cache=True, nogil=True)
        def worker_single_lanes(genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed, counter,
                                out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits,
                                city):
            E = mav_pos0.shape[0]
            state, w, target, _, _ = _scratch(p)
            pk = p if perturbed else None  # (a constant's branch: numba keeps one side)
            S, seed, lane_k, nl = run_single_lanes(genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0,
                                                   target_seed, counter, out_ending, out_d_start, out_d_end,
                                                   out_steps, out_outcome, out_length, out_hits, kin, pk,
                                                   city)
            finish_single_lanes(S, seed, lane_k, nl, genomes, p, flee_dirs, E, out_ending, out_d_end, out_steps,
                                out_outcome, out_length, out_hits, state, w, target, city, pk)
            atomic_fetch_add(counter, DONE, 1)  # the last act: kernel.pool

        return worker_single_lanes

    @njit(cache=True, nogil=True)
    def worker_team_lanes(genomes, p, mav_pos0, mav_azimuth0, target_pos0, counter, out_ending, out_d_start,
                          out_d_end, out_steps, out_outcome, out_length, out_hits, city):
        E = mav_pos0.shape[0]
        state, w, target, energy, flying = _scratch(p)
        S, _, lane_k, nl = run_team_lanes(genomes, p, mav_pos0, mav_azimuth0, target_pos0, counter, out_ending,
                                          out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits,
                                          kin, city)
        finish_team_lanes(S, lane_k, nl, genomes, p, E, out_ending, out_d_end, out_steps, out_outcome,
                          out_length, out_hits, state, energy, flying, w, target, city)
        atomic_fetch_add(counter, DONE, 1)

    return worker_team_lanes


@njit(cache=True, nogil=True)
def worker_single(genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed, counter,
                  out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits, rec, city, pert):
    """One worker of ``run_batch``'s single-MAV episodes on the scalar driver, recorded or not
    (``rec`` of ``record.no_recording``: the same compiled code), in a city or not, perturbed or
    not (``pert`` None or ``p``, docs/model.md §14): episodes from the shared ``counter`` until none is
    left."""
    E = mav_pos0.shape[0]
    n_ep = genomes.shape[0] * E
    state, w, target, _, _ = _scratch(p)
    while True:
        k = atomic_fetch_add(counter, 0, 1)
        if k >= n_ep:
            break
        i = k // E
        e = k % E
        out_outcome[i, e], out_length[i, e], out_hits[i, e] = run_single_episode(
            genomes[i], p, flee_dirs, mav_pos0[e], mav_azimuth0[e], target_pos0[e], target_seed[e],
            out_ending[i, e], out_d_start[i, e], out_d_end[i, e], out_steps[i, e], episode_rec(rec, k), state, w,
            target, city, pert)
    atomic_fetch_add(counter, DONE, 1)


@njit(cache=True, nogil=True)
def worker_team(genomes, p, mav_pos0, mav_azimuth0, target_pos0, counter,
                out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits, rec, city):
    """One worker of ``run_batch``'s team episodes on the scalar driver (as ``worker_single``)."""
    E = mav_pos0.shape[0]
    n_ep = genomes.shape[0] * E
    state, w, target, energy, flying = _scratch(p)
    while True:
        k = atomic_fetch_add(counter, 0, 1)
        if k >= n_ep:
            break
        i = k // E
        e = k % E
        out_outcome[i, e], out_length[i, e], out_hits[i, e] = run_team_episode(
            genomes[i], p, mav_pos0[e], mav_azimuth0[e], target_pos0[e], out_ending[i, e], out_d_start[i, e],
            out_d_end[i, e], out_steps[i, e], episode_rec(rec, k), state, energy, flying, w, target, city)
    atomic_fetch_add(counter, DONE, 1)


@njit(cache=True)
def best_index(fitness):
    """The first maximum of ``fitness`` (P,); a NaN never wins."""
    best = 0
    for i in range(1, fitness.shape[0]):
        if fitness[i] > fitness[best] or (np.isnan(fitness[best]) and not np.isnan(fitness[i])):
            best = i
    return best


@njit(cache=True)
def score(ending, d_start, d_end, outcome, p, out_fitness, out_successes, out_half):
    """Equation 1 (docs/model.md §6.1, §6.2) or 2 (docs/model.md §6.3) per individual: <alpha> + 50 gamma + 100 beta.

    alpha is d_start - d_end per MAV, 0 for a MAV that left the box, crashed or ran out of energy, averaged
    over epochs and team members; beta and gamma count successful and half-successful epochs.
    """
    P, E, M = ending.shape
    for i in range(P):
        acc = 0.0
        succ = 0
        half = 0
        for e in range(E):
            for m in range(M):
                if counts_alpha(ending[i, e, m]):
                    acc += d_start[i, e, m] - d_end[i, e, m]
            if outcome[i, e] == SUCCESS:
                succ += 1
            elif outcome[i, e] == HALF_SUCCESS:
                half += 1
        out_successes[i] = succ
        out_half[i] = half
        out_fitness[i] = acc / (E * M) + p.success_bonus * succ + p.half_success_bonus * half
