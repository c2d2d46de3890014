"""The single MAV's episodes on the SIMD lanes (the static and the evasive target): ``run_single_lanes``.

The lanes' layout, the phases both drivers share and the conventions that keep them bit-identical
to the scalar driver are ``kernel.lanes``'s; this module is the single MAV's step order
(``episode.single_steps``'s): the target's turn, sensing, the network, the end unit or the
flight and its checks, then the ended lanes' results and their next episodes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mav.shared.kernel.city import NO_HIT, cast
from mav.shared.kernel.episode import single_steps
from mav.shared.kernel.fmath import sincos
from mav.shared.kernel.intrinsics import atomic_fetch_add
from mav.shared.kernel.lanes import (
    BEST,
    BX,
    BY,
    BZ,
    DD,
    DET,
    END,
    F0,
    F1,
    F2,
    FIRE,
    GX,
    GY,
    GZ,
    KT,
    LANES,
    LP,
    LR,
    LY,
    OPX,
    OPY,
    OPZ,
    PITCH,
    PX,
    PY,
    PZ,
    R0,
    R1,
    R2,
    ROLL,
    SWX,
    SWZ,
    TAIL,
    TOP,
    TT,
    TX,
    TY,
    TZ,
    U0,
    U1,
    U2,
    VS,
    XO,
    YAW,
    _any_set,
    _crash,
    _dist,
    _fly_kin,
    _idle_frame,
    _lanes_to_run,
    _move_lane,
    _net_layout,
    _outputs,
    _row,
    _sense_all,
    _sense_noisy,
    _sense_rays_lane,
    _think,
    kin_roll,
)
from mav.shared.kernel.params import KIND_EVASIVE
from mav.shared.kernel.perturb import epoch_factors, lag_outputs, move
from mav.shared.kernel.record import no_episode_recording
from mav.shared.kernel.rules import (
    CRASHED,
    detects,
    fire_ending,
    move_ending,
    out_of_energy,
    single_length,
    single_outcome,
)
from mav.shared.kernel.step import epoch_uniform, flee_candidate, outside_box, scratch_offsets


@njit(cache=True, error_model="numpy")
def run_single_lanes(genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed, counter,
                     out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits, kin, pert,
                     city):
    """Run single-MAV episodes from the shared ``counter`` until none is left (one worker).

    Arguments as ``batch.run_batch``'s (outputs (P, E, 1) and (P, E)); each episode writes only its
    own output slots. Returns (S, seed, lane_k, nl): the lanes' state and the nl episodes left
    for ``finish_single_lanes`` (``TAIL``; nl is 0 when none is). ``pert``: None, or ``p`` itself for the
    perturbed step (docs/model.md §14): two types, so that numba compiles the perturbations only into
    the specialisation that has them (a branch on an int it would type and compile, then fold).
    """
    P, G = genomes.shape
    E = mav_pos0.shape[0]
    n_ep = P * E
    n_mem, cols, MO, HO, AO, b1, w2, b2, n_rows = _net_layout(p)
    S = np.zeros(n_rows * LANES)
    for ln in range(LANES):
        _idle_frame(S, ln, 0)
    Wt = np.zeros(G * LANES)  # lane ln's genome in column ln
    seed = np.zeros(LANES, dtype=np.uint64)
    lane_k = np.zeros(LANES, dtype=np.int64)
    radius = p.target_radius_gu
    max_steps = float(p.energy_steps)
    nl = 0  # busy lanes: 0 .. nl - 1
    left = True  # episodes may be left in the batch
    while nl < LANES and left:
        left = _take(S, Wt, seed, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0,
                     target_seed, out_d_start, n_rows, G, E, pert)
        nl += 1 if left else 0
    while nl > 0:
        nrun = _lanes_to_run(nl)
        if p.kind == KIND_EVASIVE:  # the target's turn (docs/model.md §6.2)
            _target_turn(S, seed, nl, nrun, flee_dirs, p, city)
        if pert is not None:  # the sensor noise (docs/model.md §14.1)
            _sense_noisy_all(S, seed, nrun, p, radius, kin)
        else:
            _sense_all(S, nrun, 0, p.discrete, p.tan_deadband, radius, p.distance_divisor, p.angle_divisor,
                       kin)  # (docs/model.md §3)
        if city is not None:  # the range sensors after the four inputs (docs/model.md §11)
            for ln in range(nl):
                _sense_rays_lane(S, ln, 0, XO + 4, p.discrete, city)
        _think(S, Wt, nrun, p.n_in, p.n_rot, p.n_hidden, p.memory, n_mem, cols, MO, HO, AO, b1, w2,
               b2)  # (docs/model.md §4.2-§4.3)
        # --- the end unit, or rotate, move, spend energy and check (docs/model.md §2, §5) ---
        _outputs(S, nrun, AO, p.n_rot, YAW)
        # the branches on the degrees of freedom outside the loops, and the loops here, where the
        # readings ``kin`` are a constant (``fly_default`` folds before the loops vectorise)
        if p.roll:
            for ln in range(nrun):
                _fly(S, seed, ln, p, True, True, radius, max_steps, kin, pert, city)
        elif p.pitch:
            for ln in range(nrun):
                _fly(S, seed, ln, p, True, False, radius, max_steps, kin, pert, city)
        else:
            for ln in range(nrun):
                _fly(S, seed, ln, p, False, False, radius, max_steps, kin, pert, city)
        if city is not None:  # the whole move against the buildings and the ground (docs/model.md §11)
            for ln in range(nl):
                if S[_row(FIRE, ln)] <= 0.0 and _crash(S, ln, p.speed_gu_per_step, S[_row(TOP, ln)], city):
                    S[_row(END, ln)] = float(CRASHED)
        # --- ended lanes: write their results, take the next episode or close the gap ---
        nl, more = _close_ended(S, Wt, seed, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0,
                                target_seed, out_d_start, n_rows, G, E, out_ending, out_d_end, out_steps,
                                out_outcome, out_length, out_hits, pert)
        left = left and more
        if not left and nl <= TAIL:  # the last few episodes: the caller hands them to the scalar driver
            break
    return S, seed, lane_k, nl


@njit(cache=True, forceinline=True, error_model="numpy")
def _take(S, Wt, seed, lane_k, ln, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed,
          out_d_start, n_rows, G, E, pert):
    """Lane ln takes the batch's next episode (``_start``); False when none is left. (The arrays go
    one by one, not in a tuple: a tuple of arrays costs reference counting on every call.)"""
    k = atomic_fetch_add(counter, 0, 1)
    if k >= n_ep:
        return False
    _start(S, Wt, seed, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed, out_d_start,
           n_rows, G, E, pert)
    return True


@njit(cache=True, forceinline=True, error_model="numpy")
def _target_turn(S, seed, nl, nrun, flee_dirs, p, city):
    """The evasive target's turn on lanes 0 .. nrun - 1 (docs/model.md §6.2): flee along the best
    candidate if it has detected its MAV (the candidates only if a busy lane's target has), then
    detect, as ``episode.single_steps`` does."""
    ts = p.target_speed_gu_per_step
    if _any_set(S, DET, nl):
        for ln in range(nrun):
            S[_row(BEST, ln)] = -1.0
            S[_row(BX, ln)] = S[_row(TX, ln)]
            S[_row(BY, ln)] = S[_row(TY, ln)]
            S[_row(BZ, ln)] = S[_row(TZ, ln)]
        for c in range(flee_dirs.shape[0]):
            d0 = flee_dirs[c, 0]
            d1 = flee_dirs[c, 1]
            d2 = flee_dirs[c, 2]
            for ln in range(nrun):
                _flee_candidate(S, ln, d0, d1, d2, ts, p, city)
    for ln in range(nrun):
        det = S[_row(DET, ln)] != 0.0
        tx = S[_row(BX, ln)] if det else S[_row(TX, ln)]
        ty = S[_row(BY, ln)] if det else S[_row(TY, ln)]
        tz = S[_row(BZ, ln)] if det else S[_row(TZ, ln)]
        S[_row(TX, ln)] = tx
        S[_row(TY, ln)] = ty
        S[_row(TZ, ln)] = tz
        d = _dist(S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], tx, ty, tz)
        u = epoch_uniform(seed[ln], np.uint64(S[_row(TT, ln)]))
        S[_row(DET, ln)] = 1.0 if detects(d, p.detection_radius_gu, det, u, p.detection_probability) else 0.0


@njit(cache=True, forceinline=True, error_model="numpy")
def _flee_candidate(S, ln, d0, d1, d2, ts, p, city):
    """Lane ln's flee candidate along (d0, d1, d2) into rows BEST ... BZ if it is the best so far
    (``step.flee_candidate``; in a city, not a move that meets a building or the ground)."""
    cx, cy, cz, q2, inside = flee_candidate(S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)], d0, d1, d2, ts,
                                            S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], p)
    take = inside and q2 > S[_row(BEST, ln)]
    if city is not None:  # (docs/model.md §11)
        take = take and cast(S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)], d0, d1, d2, ts, city) == NO_HIT
    S[_row(BEST, ln)] = q2 if take else S[_row(BEST, ln)]
    S[_row(BX, ln)] = cx if take else S[_row(BX, ln)]
    S[_row(BY, ln)] = cy if take else S[_row(BY, ln)]
    S[_row(BZ, ln)] = cz if take else S[_row(BZ, ln)]


@njit(cache=True, forceinline=True, error_model="numpy")
def _close_ended(S, Wt, seed, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                 out_d_start, n_rows, G, E, out_ending, out_d_end, out_steps, out_outcome, out_length, out_hits, pert):
    """The lanes whose episode ended this step write their results and take the next episode; once
    none is left, the last busy lane moves into the gap. Returns (nl, whether episodes are left)."""
    more = True
    ln = 0
    while ln < nl:
        end = S[_row(END, ln)]
        if end == 0.0:
            ln += 1
            continue
        k = lane_k[ln]
        i = k // E
        e = k % E
        n_moves = int(S[_row(TT, ln)])
        code = int(end)
        out_d_end[i, e, 0] = _dist(S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(TX, ln)],
                                   S[_row(TY, ln)], S[_row(TZ, ln)])
        out_ending[i, e, 0] = code
        out_steps[i, e, 0] = n_moves
        out_outcome[i, e] = single_outcome(code)
        out_length[i, e] = single_length(n_moves, code)
        out_hits[i, e] = 0
        if _take(S, Wt, seed, lane_k, ln, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                 out_d_start, n_rows, G, E, pert):
            ln += 1
        else:
            more = False
            nl -= 1
            if ln < nl:  # the last busy lane moves here (its END row too), and is looked at next
                _move_lane(S, Wt, seed, lane_k, nl, ln, n_rows, G)
    return nl, more


@njit(cache=True, forceinline=True, error_model="numpy")
def _sense_noisy_all(S, seed, nrun, p, radius, kin):
    """``lanes._sense_noisy`` on lanes 0 .. nrun - 1, the encoding's branch outside the loop."""
    roll_code = kin_roll(kin)
    if p.discrete:
        for ln in range(nrun):
            _sense_noisy(S, ln, seed[ln], True, p.tan_deadband, radius, p, roll_code)
    else:
        for ln in range(nrun):
            _sense_noisy(S, ln, seed[ln], False, p.tan_deadband, radius, p, roll_code)


@njit(cache=True, forceinline=True, error_model="numpy")
def _lag_outputs(S, ln, p, has_pitch, has_roll):
    """The perturbed step's rotation outputs (docs/model.md §14.2, §14.3): rows YAW ... ROLL become the
    lagged outputs (state in LY ... LR) times the epoch's rotation factor KT."""
    k = S[_row(KT, ln)]
    ly, lp, lr = lag_outputs(S[_row(LY, ln)], S[_row(LP, ln)], S[_row(LR, ln)], S[_row(YAW, ln)],
                             S[_row(PITCH, ln)], S[_row(ROLL, ln)], p.lag_alpha, has_pitch, has_roll)
    S[_row(LY, ln)] = ly
    S[_row(LP, ln)] = lp
    S[_row(LR, ln)] = lr
    S[_row(YAW, ln)] = ly * k
    S[_row(PITCH, ln)] = lp * k
    S[_row(ROLL, ln)] = lr * k


@njit(cache=True, forceinline=True, error_model="numpy")
def _fly(S, seed, ln, p, has_pitch, has_roll, radius, max_steps, kin, pert, city):
    """Lane ln's end unit, or its rotation, move, energy and checks (``run_single_episode``'s order)
    from the outputs in rows YAW ... FIRE: the ending code into END; a lane that fired keeps its
    position. (Every row it reads or writes is a constant one: the vectoriser needs no run-time
    aliasing checks.)"""
    ox = S[_row(PX, ln)]
    oy = S[_row(PY, ln)]
    oz = S[_row(PZ, ln)]
    if pert is not None:  # (None or not: numba prunes the branch before typing it)
        _lag_outputs(S, ln, p, has_pitch, has_roll)
    px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = _fly_kin(S, ln, p, ox, oy, oz, has_pitch, has_roll, kin)
    if pert is not None:  # the epoch's speed and the wind (docs/model.md §14.3, §14.4)
        px, py, pz, gx, gy, gz = move(seed[ln], np.int64(S[_row(TT, ln)]), ox, oy, oz, f0, f1, f2, S[_row(VS, ln)],
                                      S[_row(SWX, ln)], S[_row(SWZ, ln)], S[_row(GX, ln)], S[_row(GY, ln)],
                                      S[_row(GZ, ln)], p)
        S[_row(GX, ln)] = gx
        S[_row(GY, ln)] = gy
        S[_row(GZ, ln)] = gz
    fired = S[_row(FIRE, ln)] > 0.0
    t1 = S[_row(TT, ln)] + 1.0
    end = fire_ending(S[_row(DD, ln)], radius) if fired else move_ending(False, outside_box(px, py, pz, p),
                                                                         out_of_energy(t1, max_steps))
    S[_row(END, ln)] = float(end)
    if city is not None:  # where the move started, for its crash test (pruned in the empty box)
        S[_row(OPX, ln)] = ox
        S[_row(OPY, ln)] = oy
        S[_row(OPZ, ln)] = oz
    S[_row(PX, ln)] = ox if fired else px
    S[_row(PY, ln)] = oy if fired else py
    S[_row(PZ, ln)] = oz if fired else pz
    S[_row(F0, ln)] = f0
    S[_row(F1, ln)] = f1
    S[_row(F2, ln)] = f2
    S[_row(U0, ln)] = u0
    S[_row(U1, ln)] = u1
    S[_row(U2, ln)] = u2
    S[_row(R0, ln)] = r0
    S[_row(R1, ln)] = r1
    S[_row(R2, ln)] = r2
    S[_row(TT, ln)] = S[_row(TT, ln)] if fired else t1


@njit(cache=True, forceinline=True, error_model="numpy")
def _start(S, Wt, seed, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed, out_d_start,
           n_rows, G, E, pert):
    """Lane ln takes episode k: (individual k // E, epoch k % E), as ``run_single_episode`` starts it."""
    i = k // E
    e = k % E
    lane_k[ln] = k
    seed[ln] = target_seed[e]
    for q in range(G):
        Wt[_row(q, ln)] = genomes[i, q]
    for q in range(n_rows):
        S[_row(q, ln)] = 0.0  # memory starts at 0 every epoch (docs/model.md §4.3)
    px = mav_pos0[e, 0, 0]
    py = mav_pos0[e, 0, 1]
    pz = mav_pos0[e, 0, 2]
    tx = target_pos0[e, 0]
    ty = target_pos0[e, 1]
    tz = target_pos0[e, 2]
    s, c = sincos(mav_azimuth0[e, 0])
    S[_row(PX, ln)] = px
    S[_row(PY, ln)] = py
    S[_row(PZ, ln)] = pz
    S[_row(F0, ln)] = s
    S[_row(F2, ln)] = c
    S[_row(U1, ln)] = 1.0
    S[_row(R0, ln)] = -c  # right = f x up
    S[_row(R2, ln)] = s
    S[_row(TX, ln)] = tx
    S[_row(TY, ln)] = ty
    S[_row(TZ, ln)] = tz
    if pert is not None:  # the epoch's own factors and steady wind (docs/model.md §14.3, §14.4)
        kt, vs, swx, swz = epoch_factors(seed[ln], pert)
        S[_row(KT, ln)] = kt
        S[_row(VS, ln)] = vs
        S[_row(SWX, ln)] = swx
        S[_row(SWZ, ln)] = swz
    out_d_start[i, e, 0] = _dist(px, py, pz, tx, ty, tz)


@njit(cache=True, forceinline=True, error_model="numpy")
def finish_single_lanes(S, seed, lane_k, nl, genomes, p, flee_dirs, E, out_ending, out_d_end, out_steps, out_outcome,
                        out_length, out_hits, state, w, target, city, pert):
    """The scalar driver (``episode.single_steps``) finishes the episodes of lanes 0 .. nl - 1 that
    ``run_single_lanes`` left (``TAIL``), each from the start of its next step: ``run_batch`` calls
    it with ``run_single_episode``'s scratch, so that the scalar steps are compiled code only once."""
    n_mem, _, MO, _, _, _, _, _, _ = _net_layout(p)
    mo, _, _ = scratch_offsets(p, 0)
    norec = no_episode_recording(1)
    for ln in range(nl):
        k = lane_k[ln]
        i = k // E
        e = k % E
        for q in range(n_mem):
            w[mo + q] = S[_row(MO + q, ln)]
        outcome, length, hits = single_steps(
            genomes[i], p, flee_dirs, seed[ln], out_ending[i, e], out_d_end[i, e], out_steps[i, e], norec,
            state, w, target, city, pert, int(S[_row(TT, ln)]), S[_row(PX, ln)],
            S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(F0, ln)], S[_row(F1, ln)], S[_row(F2, ln)],
            S[_row(U0, ln)], S[_row(U1, ln)], S[_row(U2, ln)], S[_row(R0, ln)], S[_row(R1, ln)],
            S[_row(R2, ln)], S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)], S[_row(DET, ln)] != 0.0,
            S[_row(LY, ln)], S[_row(LP, ln)], S[_row(LR, ln)], S[_row(GX, ln)], S[_row(GY, ln)], S[_row(GZ, ln)])
        out_outcome[i, e] = outcome
        out_length[i, e] = length
        out_hits[i, e] = hits
