"""Episodes on SIMD lanes (static and evasive: ``run_single_lanes``; the team: ``run_team_lanes``):
``LANES`` episodes advance together.

Each lane holds one independent episode; every phase of a step (the target's turn, sensing, the
network, the flight and the checks) is one loop over the lanes that LLVM vectorises, because
the state lives lane-major (row q of the state is ``S[q * LANES : (q + 1) * LANES]``) and the
step has no branches that differ between lanes: each lane computes both sides and keeps one.
A lane whose episode ended takes the next waiting episode from the batch's shared counter, so
lanes stay full while episodes of very different lengths run (random genomes end at step 1 or
circle until their energy is spent); when no episode is left, the last lane moves into the freed
one, the loops run over the busy lanes only (rounded up to a vector's width), and the last
``TAIL`` episodes go on to the scalar driver from where they are (``finish_single_lanes``,
``finish_team_lanes``). A step skips what no busy lane needs: the flee's candidates while no
target has detected its MAV, a team member's steps once it has stopped in every lane.

Every lane computes its episode with the same functions as the scalar driver
(``episode.single_steps``): ``step.sense_scalar``, ``step.fly_default`` and ``step.fly_reading``
(``fly_outputs`` under the default readings and the others), ``step.flee``'s arithmetic, the
rules of ``rules`` (the endings, energy, hits, the damage window, the episode's end),
``city.cast`` and ``city.ray_input`` in a city, ``fmath``'s sin, cos and tanh (docs/model.md §12),
in the same order, and no vectoriser may reorder floating-point arithmetic (no fast-math). So an
episode comes out bit-identical whichever lane, thread or driver runs it; tests hold the drivers
equal on every architecture, reading and scenario. The readings (docs/model.md §10.8) arrive as
one constant of the entry point (``kin``, see ``batch.lanes_entry``), so their branches fold
away inside the loops; in a city (``city`` a tuple, not None) the range sensors and the crash
test of each move run lane by lane after the vectorised phases (a ray's walk through the grid
does not vectorise), and the rest of the step stays on the vectors. Replays (recording) run on
the scalar drivers.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mav.shared.kernel.city import (
    NO_HIT,
    cast,
    cast_under,
    cell_of,
    ray_input,
    reach_top,
    sense_ray,
)
from mav.shared.kernel.episode import single_steps, team_steps
from mav.shared.kernel.fmath import sincos, sqrt, tanh
from mav.shared.kernel.intrinsics import atomic_fetch_add
from mav.shared.kernel.params import KIND_EVASIVE
from mav.shared.kernel.record import no_episode_recording
from mav.shared.kernel.rules import (
    CRASHED,
    FLYING,
    HIT,
    damage_wears_off,
    detects,
    episode_goes_on,
    fire_ending,
    hit_outcome,
    move_ending,
    out_of_energy,
    single_length,
    single_outcome,
)
from mav.shared.kernel.step import (
    MEM_ELMAN,
    MEM_JORDAN,
    epoch_uniform,
    flee_candidate,
    fly_default,
    fly_reading,
    outside_box,
    scratch_offsets,
    scratch_width,
    sense_scalar,
)

LANES = 16  # episodes in flight per worker: 16 float64 (4 AVX2/AVX-512 registers) per quantity
# (LLVM vectorises loops of fewer than 16 iterations only where it needs no aliasing checks)
TAIL = 2  # once no episode is left and this many lanes or fewer are busy, the scalar driver
# finishes their episodes from where they are (``episode.single_steps``, ``team_steps``): one or
# two lanes' loops run at 0.5-0.9x the scalar driver's speed (measured), four at 1.4-2.8x

# Rows of a worker's lane state S (each LANES wide).
PX, PY, PZ, F0, F1, F2, U0, U1, U2, R0, R1, R2 = range(12)
TX, TY, TZ = 12, 13, 14  # the target
TT = 15  # moves made (the step index), a float
DD = 16  # the distance sensed this step
DET = 17  # the evasive target has detected the MAV (0 / 1)
BEST, BX, BY, BZ = 18, 19, 20, 21  # the flee's best candidate so far
END = 22  # how the episode ended this step (episode.FLYING ... ), a float
YAW, PITCH, ROLL, FIRE = 23, 24, 25, 26  # the rotation outputs (tanh) and the end unit's activation
# The team (``run_team_lanes``): per lane, as in ``run_team_episode``, the target's rows above (its
# damage in the rows the flee uses alone) and MAV m's rows in a block of its own: sensing and the
# network read and write the block in place; the flight works on the block copied into working rows
# (MFLY, MEND, ...), because a loop that writes rows at a run-time offset does not vectorise.
DAMAGED, DAMAGED_AT, HITS, OUTCOME, NFLY = 17, 18, 19, 20, 21  # the target's damage, the episode's count
MFLY, MEND, MDEND, MSTEPS = 27, 28, 29, 30  # the MAV in the working rows: flying, ending, d_end, steps
# in a MAV's block, after its state (rows 0-11): flying; the outputs YAW, PITCH, ROLL, FIRE; how, where
# (d_end) and after how many steps it stopped; its network's memory
B_FLY, B_YAW, B_END, B_DEND, B_STEPS, B_MEM = 12, 13, 17, 18, 19, 20
B_ROWS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, MFLY, YAW, PITCH, ROLL, FIRE, MEND, MDEND, MSTEPS)  # block -> rows
OPX, OPY, OPZ, MMOVED = 31, 32, 33, 34  # the position before this step's move; the team's MAV moved
TOP = 35  # in a city, the tallest reach of the MAV's cell where it sensed (``city.reach_top``; single MAV)
N_STATE = 36
XO = N_STATE  # then the network's rows: inputs, memory, hidden units, activations


@njit(cache=True, forceinline=True, error_model="numpy")
def _lanes_to_run(nl):
    """The lanes the loops run over when nl are busy: nl rounded up to a multiple of 4 (a vector of
    float64; the lanes beyond nl compute harmless garbage), because a loop's remainder runs without
    vector instructions: four lanes run 1.4-2.8x faster than three (measured)."""
    return min(LANES, (nl + 3) // 4 * 4)


@njit("uint64(int64, int64)", cache=True, forceinline=True, error_model="numpy")
def _row(q, ln):
    """Row q, lane ln of a lane-major array; unsigned, so that numba adds no wraparound for negative
    indices (which would hide the index's stride from the vectoriser)."""
    return np.uint64(q * LANES + ln)


@njit(cache=True, error_model="numpy")
def run_single_lanes(genomes, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed, counter,
                     out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits, kin, city):
    """Run single-MAV episodes from the shared ``counter`` until none is left (one worker).

    Arguments as ``batch.run_batch``'s (outputs (P, E, 1) and (P, E)); each episode writes only its
    own output slots. Returns (S, seed, lane_k, nl): the lanes' state and the nl episodes left
    for ``finish_single_lanes`` (``TAIL``; nl is 0 when none is).
    """
    P, G = genomes.shape
    E = mav_pos0.shape[0]
    n_ep = P * E
    n_in = p.n_in
    n_rot = p.n_rot
    H = p.n_hidden
    mem_kind = p.memory
    n_mem, cols, MO, HO, AO, b1, w2, b2, n_rows = _net_layout(p)
    S = np.zeros(n_rows * LANES)
    for ln in range(LANES):
        _idle_frame(S, ln, 0)
    Wt = np.zeros(G * LANES)  # lane ln's genome in column ln
    seed = np.zeros(LANES, dtype=np.uint64)
    lane_k = np.zeros(LANES, dtype=np.int64)
    evasive = p.kind == KIND_EVASIVE
    K = flee_dirs.shape[0]
    ts = p.target_speed_gu_per_step
    det_r = p.detection_radius_gu
    det_p = p.detection_probability
    radius = p.target_radius_gu
    max_steps = float(p.energy_steps)
    discrete = p.discrete
    tan_db = p.tan_deadband
    dist_div = p.distance_divisor
    angle_div = p.angle_divisor
    nl = 0  # busy lanes: 0 .. nl - 1
    left = True  # episodes may be left in the batch
    while nl < LANES:
        k = atomic_fetch_add(counter, 0, 1)
        if k >= n_ep:
            left = False
            break
        _start(S, Wt, seed, lane_k, nl, k, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed, out_d_start,
               n_rows, G, E)
        nl += 1
    while nl > 0:
        nrun = _lanes_to_run(nl)
        # --- the target's turn (docs/model.md §6.2): flee if it has detected the MAV, then detect ---
        if evasive:
            if _any_set(S, DET, nl):  # the flee's candidates, if any busy lane's target has detected its MAV
                for ln in range(nrun):
                    S[_row(BEST, ln)] = -1.0
                    S[_row(BX, ln)] = S[_row(TX, ln)]
                    S[_row(BY, ln)] = S[_row(TY, ln)]
                    S[_row(BZ, ln)] = S[_row(TZ, ln)]
                for c in range(K):
                    d0 = flee_dirs[c, 0]
                    d1 = flee_dirs[c, 1]
                    d2 = flee_dirs[c, 2]
                    for ln in range(nrun):
                        cx, cy, cz, q2, inside = flee_candidate(S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)],
                                                                d0, d1, d2, ts, S[_row(PX, ln)], S[_row(PY, ln)],
                                                                S[_row(PZ, ln)], p)
                        take = inside and q2 > S[_row(BEST, ln)]
                        if city is not None:  # nor a move that meets a building or the ground (docs/model.md §11)
                            take = take and cast(S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)], d0, d1, d2, ts,
                                                 city) == NO_HIT
                        S[_row(BEST, ln)] = q2 if take else S[_row(BEST, ln)]
                        S[_row(BX, ln)] = cx if take else S[_row(BX, ln)]
                        S[_row(BY, ln)] = cy if take else S[_row(BY, ln)]
                        S[_row(BZ, ln)] = cz if take else S[_row(BZ, ln)]
            for ln in range(nrun):
                det = S[_row(DET, ln)] != 0.0
                tx = S[_row(BX, ln)] if det else S[_row(TX, ln)]
                ty = S[_row(BY, ln)] if det else S[_row(TY, ln)]
                tz = S[_row(BZ, ln)] if det else S[_row(TZ, ln)]
                S[_row(TX, ln)] = tx
                S[_row(TY, ln)] = ty
                S[_row(TZ, ln)] = tz
                px = S[_row(PX, ln)]
                py = S[_row(PY, ln)]
                pz = S[_row(PZ, ln)]
                u = epoch_uniform(seed[ln], np.uint64(S[_row(TT, ln)]))
                S[_row(DET, ln)] = 1.0 if detects(_dist(px, py, pz, tx, ty, tz), det_r, det, u, det_p) else 0.0
        _sense_all(S, nrun, 0, discrete, tan_db, radius, dist_div, angle_div, kin)  # (docs/model.md §3)
        if city is not None:  # the range sensors after the four inputs (docs/model.md §11)
            for ln in range(nl):
                _sense_rays_lane(S, ln, 0, XO + 4, discrete, city)
        _think(S, Wt, nrun, n_in, n_rot, H, mem_kind, n_mem, cols, MO, HO, AO, b1, w2, b2)  # (docs/model.md §4.2-§4.3)
        # --- the end unit, or rotate, move, spend energy and check (docs/model.md §2, §5) ---
        _outputs(S, nrun, AO, n_rot, YAW)
        # the branches on the readings and on the degrees of freedom outside the loops, as constants
        # (``fly_default`` folds): a call on one side of a branch keeps a loop from vectorising
        if p.roll:
            for ln in range(nrun):
                _fly(S, ln, p, True, True, radius, max_steps, kin, city)
        elif p.pitch:
            for ln in range(nrun):
                _fly(S, ln, p, True, False, radius, max_steps, kin, city)
        else:
            for ln in range(nrun):
                _fly(S, ln, p, False, False, radius, max_steps, kin, city)
        if city is not None:  # the whole move against the buildings and the ground (docs/model.md §11)
            for ln in range(nl):
                if S[_row(FIRE, ln)] <= 0.0 and _crash(S, ln, p.speed_gu_per_step, S[_row(TOP, ln)], city):
                    S[_row(END, ln)] = float(CRASHED)
        # --- ended lanes: write their results, take the next episode or close the gap ---
        ln = 0
        while ln < nl:
            end = S[_row(END, ln)]
            if end == 0.0:
                ln += 1
                continue
            k = lane_k[ln]
            i = k // E
            e = k % E
            px = S[_row(PX, ln)]
            py = S[_row(PY, ln)]
            pz = S[_row(PZ, ln)]
            tx = S[_row(TX, ln)]
            ty = S[_row(TY, ln)]
            tz = S[_row(TZ, ln)]
            n_moves = int(S[_row(TT, ln)])
            code = int(end)
            out_d_end[i, e, 0] = _dist(px, py, pz, tx, ty, tz)
            out_ending[i, e, 0] = code
            out_steps[i, e, 0] = n_moves
            out_outcome[i, e] = single_outcome(code)
            out_length[i, e] = single_length(n_moves, code)
            out_hits[i, e] = 0
            k = atomic_fetch_add(counter, 0, 1)
            if k < n_ep:
                _start(S, Wt, seed, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                       out_d_start, n_rows, G, E)
                ln += 1
            else:
                left = False
                nl -= 1
                if ln < nl:  # the last busy lane moves here (its END row too), and is looked at next
                    _move_lane(S, Wt, seed, lane_k, nl, ln, n_rows, G)
        if not left and nl <= TAIL:  # the last few episodes: the caller hands them to the scalar driver
            break
    return S, seed, lane_k, nl


@njit(cache=True, forceinline=True, error_model="numpy")
def _net_layout(p):
    """The network's rows after XO and where its genes start (docs/model.md §4.4): (n_mem, cols, MO,
    HO, AO, b1, w2, b2, n_rows), n_rows the rows up to the last activation."""
    n_in = p.n_in
    n_rot = p.n_rot
    n_out = n_rot + 1
    H = p.n_hidden
    mem_kind = p.memory
    n_mem = H if (H > 0 and mem_kind == MEM_ELMAN) else (n_rot if (H == 0 and mem_kind == MEM_JORDAN) else 0)
    cols = n_in + n_mem
    MO = XO + n_in
    HO = MO + n_mem
    AO = HO + H
    if H > 0:
        b1 = H * cols
        w2 = b1 + H
        b2 = w2 + n_out * H
    else:
        b1 = 0
        w2 = 0
        b2 = n_out * cols
    return n_mem, cols, MO, HO, AO, b1, w2, b2, AO + n_out


@njit(cache=True, forceinline=True, error_model="numpy")
def _sense_all(S, nrun, b, discrete, tan_db, radius, dist_div, angle_div, kin):
    """``sense_scalar`` on lanes 0 .. nrun - 1 (the MAV's rows b + PX ... b + R2, the target's TX ...
    TZ) into the rows at XO and DD: the encoding's branches taken outside the loop, and the discrete
    roll reading a constant of the entry point (``kin``), so that the inlined ``sense_scalar``
    folds to one branch-free body."""
    roll_code = kin_roll(kin)
    if discrete:
        for ln in range(nrun):
            _sense(S, ln, b, True, tan_db, radius, dist_div, angle_div, roll_code)
    else:
        for ln in range(nrun):
            _sense(S, ln, b, False, tan_db, radius, dist_div, angle_div, roll_code)


@njit(cache=True, forceinline=True, error_model="numpy")
def _think(S, Wt, nrun, n_in, n_rot, H, mem_kind, n_mem, cols, MO, HO, AO, b1, w2, b2):
    """The network (docs/model.md §4.2-§4.3) on lanes 0 .. nrun - 1, in the scalar driver's order of
    terms: inputs at XO, memory at MO (updated), hidden units at HO, activations at AO."""
    n_out = n_rot + 1
    if H > 0:
        for j in range(H):
            for ln in range(nrun):
                S[_row(HO + j, ln)] = Wt[_row(b1 + j, ln)]
            for i in range(n_in):
                for ln in range(nrun):
                    S[_row(HO + j, ln)] += Wt[_row(j * cols + i, ln)] * S[_row(XO + i, ln)]
            for i in range(n_mem):
                for ln in range(nrun):
                    S[_row(HO + j, ln)] += Wt[_row(j * cols + n_in + i, ln)] * S[_row(MO + i, ln)]
            for ln in range(nrun):
                S[_row(HO + j, ln)] = tanh(S[_row(HO + j, ln)])
        if mem_kind == MEM_ELMAN:
            for j in range(H):
                for ln in range(nrun):
                    S[_row(MO + j, ln)] = S[_row(HO + j, ln)]
        for k in range(n_out):
            for ln in range(nrun):
                S[_row(AO + k, ln)] = Wt[_row(b2 + k, ln)]
            for j in range(H):
                for ln in range(nrun):
                    S[_row(AO + k, ln)] += Wt[_row(w2 + k * H + j, ln)] * S[_row(HO + j, ln)]
    else:
        for k in range(n_out):
            for ln in range(nrun):
                S[_row(AO + k, ln)] = Wt[_row(b2 + k, ln)]
            for i in range(n_in):
                for ln in range(nrun):
                    S[_row(AO + k, ln)] += Wt[_row(k * cols + i, ln)] * S[_row(XO + i, ln)]
            for i in range(n_mem):
                for ln in range(nrun):
                    S[_row(AO + k, ln)] += Wt[_row(k * cols + n_in + i, ln)] * S[_row(MO + i, ln)]
        if mem_kind == MEM_JORDAN:
            for k in range(n_rot):
                for ln in range(nrun):
                    S[_row(MO + k, ln)] = tanh(S[_row(AO + k, ln)])


@njit(cache=True, forceinline=True, error_model="numpy")
def _outputs(S, nrun, AO, n_rot, yo):
    """The rotation outputs (tanh) into rows yo, yo + 1, yo + 2 (yaw, pitch, roll) and the end unit's
    activation into row yo + 3 (rows YAW ... FIRE of the single driver, a MAV's block's in the team).

    Only the outputs the architecture has, in one loop per architecture's count (a tanh on one
    side of a branch inside the loop would keep it from vectorising; three loops instead of one
    ran the 3-output architectures 25% slower); ``fly_default`` reads PITCH and ROLL only for an
    architecture that has them."""
    if n_rot == 3:
        for ln in range(nrun):
            S[_row(yo, ln)] = tanh(S[_row(AO, ln)])
            S[_row(yo + 1, ln)] = tanh(S[_row(AO + 1, ln)])
            S[_row(yo + 2, ln)] = tanh(S[_row(AO + 2, ln)])
            S[_row(yo + 3, ln)] = S[_row(AO + 3, ln)]
    elif n_rot == 2:
        for ln in range(nrun):
            S[_row(yo, ln)] = tanh(S[_row(AO, ln)])
            S[_row(yo + 1, ln)] = tanh(S[_row(AO + 1, ln)])
            S[_row(yo + 3, ln)] = S[_row(AO + 2, ln)]
    else:
        for ln in range(nrun):
            S[_row(yo, ln)] = tanh(S[_row(AO, ln)])
            S[_row(yo + 3, ln)] = S[_row(AO + 1, ln)]


@njit(cache=True, forceinline=True, error_model="numpy")
def _move_lane(S, Wt, seed, lane_k, src, dst, n_rows, G):
    """Lane src's episode moves to lane dst (every row, its genome, seed and episode index)."""
    for q in range(n_rows):
        S[_row(q, dst)] = S[_row(q, src)]
    for q in range(G):
        Wt[_row(q, dst)] = Wt[_row(q, src)]
    seed[dst] = seed[src]
    lane_k[dst] = lane_k[src]


@njit(cache=True, forceinline=True, error_model="numpy")
def _dist(px, py, pz, tx, ty, tz):
    """The scalar driver's sqrt((px - tx) ** 2 + ...), its squares written as products (the same
    bits: numba computes x ** 2 as x * x) so that the loop holds no call."""
    dx = px - tx
    dy = py - ty
    dz = pz - tz
    return sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, forceinline=True, error_model="numpy")
def _sense(S, ln, b, discrete, tan_db, radius, dist_div, angle_div, roll_code):
    """``sense_scalar`` for lane ln, the MAV in rows b + PX ... b + R2: the inputs into the rows at XO,
    the distance into DD."""
    x0, x1, x2, x3, d = sense_scalar(
        S[_row(b + PX, ln)], S[_row(b + PY, ln)], S[_row(b + PZ, ln)], S[_row(b + F0, ln)], S[_row(b + F1, ln)],
        S[_row(b + F2, ln)], S[_row(b + R1, ln)], S[_row(b + U1, ln)], S[_row(TX, ln)], S[_row(TY, ln)],
        S[_row(TZ, ln)], discrete, tan_db, radius, dist_div, angle_div, roll_code)
    S[_row(XO, ln)] = x0
    S[_row(XO + 1, ln)] = x1
    S[_row(XO + 2, ln)] = x2
    S[_row(XO + 3, ln)] = x3
    S[_row(DD, ln)] = d


@njit(cache=True, forceinline=True, error_model="numpy")
def _fly(S, ln, p, has_pitch, has_roll, radius, max_steps, kin, city):
    """Lane ln's end unit, or its rotation, move, energy and checks (``run_single_episode``'s order)
    from the outputs in rows YAW ... FIRE: the ending code into END; a lane that fired keeps its
    position. (Every row it reads or writes is a constant one: the vectoriser needs no run-time
    aliasing checks.)"""
    ox = S[_row(PX, ln)]
    oy = S[_row(PY, ln)]
    oz = S[_row(PZ, ln)]
    px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = _fly_kin(S, ln, p, ox, oy, oz, has_pitch, has_roll, kin)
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
def _sense_rays_lane(S, ln, b, ro, discrete, city):
    """``city.sense_rays`` for lane ln, the MAV in rows b + PX ... b + R2: the range inputs into rows
    ro, ro + 1, ... (a ray's walk through the grid does not vectorise: lane by lane)."""
    rays = city[1]
    rng = city[0][3]
    px = S[_row(b + PX, ln)]
    py = S[_row(b + PY, ln)]
    pz = S[_row(b + PZ, ln)]
    f0 = S[_row(b + F0, ln)]
    f1 = S[_row(b + F1, ln)]
    f2 = S[_row(b + F2, ln)]
    u0 = S[_row(b + U0, ln)]
    u1 = S[_row(b + U1, ln)]
    u2 = S[_row(b + U2, ln)]
    r0 = S[_row(b + R0, ln)]
    r1 = S[_row(b + R1, ln)]
    r2 = S[_row(b + R2, ln)]
    i, j = cell_of(px, pz, city)
    top = reach_top(i, j, city)
    S[_row(TOP, ln)] = top  # for the single MAV's crash test from this point (``_crash``)
    for k in range(rays.shape[0]):
        a = rays[k, 0]
        c = rays[k, 1]
        e = rays[k, 2]
        t = sense_ray(px, py, pz, i, j, top, a * f0 + c * r0 + e * u0, a * f1 + c * r1 + e * u1,
                      a * f2 + c * r2 + e * u2, rng, city)
        S[_row(ro + k, ln)] = ray_input(t, rng, discrete)


@njit(cache=True, forceinline=True, error_model="numpy")
def _crash(S, ln, speed, top, city):
    """Whether lane ln's move, from rows OPX ... OPZ along its new forward (rows F0 ... F2), met a
    building or the ground (docs/model.md §11); if so the MAV stops where it met it (rows PX ... PZ).
    ``top``: ``city.reach_top`` of the move's start (``city.cast_under``), or inf when not known."""
    ox = S[_row(OPX, ln)]
    oy = S[_row(OPY, ln)]
    oz = S[_row(OPZ, ln)]
    f0 = S[_row(F0, ln)]
    f1 = S[_row(F1, ln)]
    f2 = S[_row(F2, ln)]
    th = cast_under(ox, oy, oz, top, f0, f1, f2, speed, city)
    if th == NO_HIT:
        return False
    S[_row(PX, ln)] = ox + th * f0
    S[_row(PY, ln)] = oy + th * f1
    S[_row(PZ, ln)] = oz + th * f2
    return True


@njit(cache=True, forceinline=True, error_model="numpy")
def kin_roll(kin):
    """The discrete roll reading of the code ``kin`` (``batch.lanes_entry``)."""
    return kin % 2


@njit(cache=True, forceinline=True, error_model="numpy")
def kin_kinematics(kin):
    """The rotation order, yaw axis and roll coupling of the code ``kin``: (order, yaw, coupling)."""
    k = kin // 2
    return k // 4, (k // 2) % 2, k % 2


def kin_code(p) -> int:
    """The readings the lanes take as constants (docs/model.md §10.8), in one int: the rotation order,
    the yaw axis, the roll coupling and the discrete roll, 0 for the defaults."""
    return ((p.rotation_order * 2 + p.yaw_axis) * 2 + p.roll_coupling) * 2 + p.discrete_roll


@njit(cache=True, forceinline=True, error_model="numpy")
def _fly_kin(S, ln, p, ox, oy, oz, has_pitch, has_roll, kin):
    """``step.fly_outputs`` for lane ln from the outputs in rows YAW, PITCH, ROLL and its frame, the
    kinematic readings from the constant ``kin``: the branch between the default and the others
    folds away in the lanes' loops."""
    if kin < 2:  # the default kinematics (on ``kin`` itself: numba prunes the other branch for a literal)
        return fly_default(
            S[_row(YAW, ln)], S[_row(PITCH, ln)], S[_row(ROLL, ln)], p, ox, oy, oz, S[_row(F0, ln)], S[_row(F1, ln)],
            S[_row(F2, ln)], S[_row(U0, ln)], S[_row(U1, ln)], S[_row(U2, ln)], S[_row(R0, ln)], S[_row(R1, ln)],
            S[_row(R2, ln)], has_pitch, has_roll)
    return fly_reading(
        S[_row(YAW, ln)], S[_row(PITCH, ln)], S[_row(ROLL, ln)], p, ox, oy, oz, S[_row(F0, ln)], S[_row(F1, ln)],
        S[_row(F2, ln)], S[_row(U0, ln)], S[_row(U1, ln)], S[_row(U2, ln)], S[_row(R0, ln)], S[_row(R1, ln)],
        S[_row(R2, ln)], has_pitch, has_roll, *kin_kinematics(kin))


@njit(cache=True, forceinline=True, error_model="numpy")
def _start(S, Wt, seed, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, target_seed, out_d_start,
           n_rows, G, E):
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
    out_d_start[i, e, 0] = _dist(px, py, pz, tx, ty, tz)


@njit(cache=True, error_model="numpy")
def run_team_lanes(genomes, p, mav_pos0, mav_azimuth0, target_pos0, counter,
                   out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits, kin, city):
    """Run team episodes (docs/model.md §6.3) from the shared ``counter`` until none is left (one worker).

    ``run_team_episode``'s steps in its order: the target's damage wears off; every flying MAV
    senses (its four inputs, the damage, a teammate near) and thinks on the state at the start of
    the step; then, MAV by MAV, the end unit (a hit damages the target, a second hit within the
    damage window succeeds) or a rotation, a move and the checks. The MAVs' loops run over MAV m
    outside and the lanes inside: sensing and the network on m's block of rows, the flight on the
    block copied into the working rows. Arguments as ``batch.run_batch``'s; returns as
    ``run_single_lanes``, for ``finish_team_lanes``.
    """
    P, G = genomes.shape
    E = mav_pos0.shape[0]
    M = p.team_size
    n_ep = P * E
    n_in = p.n_in
    n_rot = p.n_rot
    H = p.n_hidden
    mem_kind = p.memory
    n_mem, cols, MO, HO, AO, b1, w2, b2, n_rows = _net_layout(p)
    MB = n_rows  # the MAVs' blocks
    MW = B_MEM + n_mem
    n_rows = MB + M * MW
    S = np.zeros(n_rows * LANES)
    for ln in range(LANES):
        _idle_frame(S, ln, 0)
        for m in range(M):
            _idle_frame(S, ln, MB + m * MW)
    Wt = np.zeros(G * LANES)
    seed = np.zeros(LANES, dtype=np.uint64)  # the team's target does not flee: its seed is unused
    lane_k = np.zeros(LANES, dtype=np.int64)
    radius = p.target_radius_gu
    team_r = p.teammate_radius_gu
    damage_steps = float(p.damage_duration_steps)
    max_steps = float(p.energy_steps)
    discrete = p.discrete
    tan_db = p.tan_deadband
    dist_div = p.distance_divisor
    angle_div = p.angle_divisor
    active = np.zeros(M, dtype=np.bool_)  # this step: MAV m flies in some busy lane
    nl = 0
    left = True
    while nl < LANES:
        k = atomic_fetch_add(counter, 0, 1)
        if k >= n_ep:
            left = False
            break
        _start_team(S, Wt, lane_k, nl, k, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start, n_rows, G, E,
                    M, MB, MW)
        nl += 1
    while nl > 0:
        nrun = _lanes_to_run(nl)
        for ln in range(nrun):  # the target's turn: the damage wears off (docs/model.md §6.3)
            dmg = S[_row(DAMAGED, ln)]
            off = damage_wears_off(dmg != 0.0, S[_row(TT, ln)], S[_row(DAMAGED_AT, ln)], damage_steps)
            S[_row(DAMAGED, ln)] = 0.0 if off else dmg
        # --- 1. sense and 2. think, every MAV on the state at the start of the step ---
        for m in range(M):
            b = MB + m * MW
            active[m] = _any_set(S, b + B_FLY, nl)  # (only m's own flight below changes its row)
            if not active[m]:  # no busy lane has this MAV flying: its outputs go unused
                continue
            _sense_all(S, nrun, b, discrete, tan_db, radius, dist_div, angle_div, kin)
            if M == 4:  # the paper's team: the damage and the three teammates in one loop
                o1 = MB + ((m + 1) % 4) * MW
                o2 = MB + ((m + 2) % 4) * MW
                o3 = MB + ((m + 3) % 4) * MW
                for ln in range(nrun):
                    S[_row(XO + 4, ln)] = 1.0 if S[_row(DAMAGED, ln)] != 0.0 else 0.0
                    near = (_near(S, ln, b, o1, team_r) | _near(S, ln, b, o2, team_r)) | _near(S, ln, b, o3, team_r)
                    S[_row(XO + 5, ln)] = 1.0 if near else 0.0
            else:
                for ln in range(nrun):
                    S[_row(XO + 4, ln)] = 1.0 if S[_row(DAMAGED, ln)] != 0.0 else 0.0
                    S[_row(XO + 5, ln)] = 0.0
                for q in range(M):
                    if q == m:
                        continue
                    bq = MB + q * MW
                    for ln in range(nrun):
                        near = _near(S, ln, b, bq, team_r)
                        S[_row(XO + 5, ln)] = 1.0 if near else S[_row(XO + 5, ln)]
            if city is not None:  # the range sensors after the team's two inputs (docs/model.md §11)
                for ln in range(nl):
                    _sense_rays_lane(S, ln, b, XO + 6, discrete, city)
            _think(S, Wt, nrun, n_in, n_rot, H, mem_kind, n_mem, cols, b + B_MEM, HO, AO, b1, w2, b2)
            _outputs(S, nrun, AO, n_rot, b + B_YAW)
        # --- the end unit, in MAV order; then 3. rotate, 4. move, 5. energy, 6. checks ---
        for m in range(M):
            b = MB + m * MW
            if not active[m]:
                continue
            for q in range(B_MEM):
                _copy_row(S, b + q, B_ROWS[q], nrun)
            if p.roll:
                for ln in range(nrun):
                    _team_act(S, ln, p, True, True, radius, max_steps, kin, city)
            elif p.pitch:
                for ln in range(nrun):
                    _team_act(S, ln, p, True, False, radius, max_steps, kin, city)
            else:
                for ln in range(nrun):
                    _team_act(S, ln, p, False, False, radius, max_steps, kin, city)
            if city is not None:  # the whole move against the buildings and the ground (docs/model.md §11)
                for ln in range(nl):
                    if S[_row(MMOVED, ln)] != 0.0 and _crash(S, ln, p.speed_gu_per_step, np.inf, city):
                        if S[_row(MFLY, ln)] != 0.0:  # the move ended its flight only now
                            S[_row(MFLY, ln)] = 0.0
                            S[_row(NFLY, ln)] = S[_row(NFLY, ln)] - 1.0
                            S[_row(MSTEPS, ln)] = S[_row(TT, ln)] + 1.0
                        S[_row(MEND, ln)] = float(CRASHED)
                        S[_row(MDEND, ln)] = _dist(S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(TX, ln)],
                                                   S[_row(TY, ln)], S[_row(TZ, ln)])
            for q in range(B_MEM):
                if q < B_YAW or q > B_YAW + 3:  # the flight leaves the outputs as they are
                    _copy_row(S, B_ROWS[q], b + q, nrun)
        for ln in range(nrun):  # the episode goes on while a MAV flies, energy is left, no success
            t1 = S[_row(TT, ln)] + 1.0
            S[_row(TT, ln)] = t1
            on = episode_goes_on(t1, max_steps, S[_row(NFLY, ln)], S[_row(OUTCOME, ln)])
            S[_row(END, ln)] = 0.0 if on else 1.0
        ln = 0
        while ln < nl:
            if S[_row(END, ln)] == 0.0:
                ln += 1
                continue
            k = lane_k[ln]
            i = k // E
            e = k % E
            t = S[_row(TT, ln)]
            for m in range(M):
                b = MB + m * MW
                if S[_row(b + B_FLY, ln)] != 0.0:  # still flying: it moved on every step (docs/model.md §6.3)
                    out_ending[i, e, m] = 0
                    out_steps[i, e, m] = int(t)
                    out_d_end[i, e, m] = _dist(S[_row(b, ln)], S[_row(b + 1, ln)], S[_row(b + 2, ln)],
                                               S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)])
                else:
                    out_ending[i, e, m] = int(S[_row(b + B_END, ln)])
                    out_steps[i, e, m] = int(S[_row(b + B_STEPS, ln)])
                    out_d_end[i, e, m] = S[_row(b + B_DEND, ln)]
            out_outcome[i, e] = int(S[_row(OUTCOME, ln)])
            out_length[i, e] = int(t)
            out_hits[i, e] = int(S[_row(HITS, ln)])
            k = atomic_fetch_add(counter, 0, 1)
            if k < n_ep:
                _start_team(S, Wt, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start, n_rows,
                            G, E, M, MB, MW)
                ln += 1
            else:
                left = False
                nl -= 1
                if ln < nl:
                    _move_lane(S, Wt, seed, lane_k, nl, ln, n_rows, G)
        if not left and nl <= TAIL:  # the last few episodes: the caller hands them to the scalar driver
            break
    return S, seed, lane_k, nl


@njit(cache=True, forceinline=True, error_model="numpy")
def _idle_frame(S, ln, b):
    """A level frame in rows b + F0 ... b + R2 of lane ln, for a lane that never gets an episode: it
    computes along with the others, and a frame of zeros would divide 0 by 0 (harmless compiled,
    a warning interpreted)."""
    S[_row(b + F2, ln)] = 1.0
    S[_row(b + U1, ln)] = 1.0
    S[_row(b + R0, ln)] = -1.0


@njit(cache=True, forceinline=True, error_model="numpy")
def _copy_row(S, src, dst, nrun):
    for ln in range(nrun):
        S[_row(dst, ln)] = S[_row(src, ln)]


@njit(cache=True, forceinline=True, error_model="numpy")
def _near(S, ln, b, bq, team_r):
    """Whether lane ln's MAV in block b has the one in block bq, flying, within ``team_r``
    (``run_team_episode``'s teammate input: the distance from b to bq)."""
    d = _dist(S[_row(b, ln)], S[_row(b + 1, ln)], S[_row(b + 2, ln)], S[_row(bq, ln)], S[_row(bq + 1, ln)],
              S[_row(bq + 2, ln)])
    return (S[_row(bq + B_FLY, ln)] != 0.0) & (d <= team_r)


@njit(cache=True, forceinline=True, error_model="numpy")
def _any_set(S, q, nl):
    """Whether row q is non-zero in any of lanes 0 .. nl - 1."""
    for ln in range(nl):
        if S[_row(q, ln)] != 0.0:
            return True
    return False


@njit(cache=True, forceinline=True, error_model="numpy")
def _team_act(S, ln, p, has_pitch, has_roll, radius, max_steps, kin, city):
    """One MAV of lane ln's team, in the working rows, as ``run_team_episode``'s second loop: the end
    unit (a hit damages the target or, damaged, succeeds) or a rotation, a move and the checks."""
    flying = S[_row(MFLY, ln)] != 0.0
    fired = flying and S[_row(FIRE, ln)] > 0.0
    ox = S[_row(PX, ln)]
    oy = S[_row(PY, ln)]
    oz = S[_row(PZ, ln)]
    tx = S[_row(TX, ln)]
    ty = S[_row(TY, ln)]
    tz = S[_row(TZ, ln)]
    d = _dist(ox, oy, oz, tx, ty, tz)
    hit = fired and fire_ending(d, radius) == HIT
    damaged = S[_row(DAMAGED, ln)] != 0.0
    S[_row(OUTCOME, ln)] = float(hit_outcome(True, damaged)) if hit else S[_row(OUTCOME, ln)]
    S[_row(DAMAGED_AT, ln)] = S[_row(TT, ln)] if (hit and not damaged) else S[_row(DAMAGED_AT, ln)]
    S[_row(DAMAGED, ln)] = 1.0 if hit else S[_row(DAMAGED, ln)]
    S[_row(HITS, ln)] = S[_row(HITS, ln)] + 1.0 if hit else S[_row(HITS, ln)]
    px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = _fly_kin(S, ln, p, ox, oy, oz, has_pitch, has_roll, kin)
    moved = flying and not fired
    if city is not None:  # whether and from where it moved, for the crash test (pruned in the empty box)
        S[_row(MMOVED, ln)] = 1.0 if moved else 0.0
        S[_row(OPX, ln)] = ox
        S[_row(OPY, ln)] = oy
        S[_row(OPZ, ln)] = oz
    t1 = S[_row(TT, ln)] + 1.0
    # a unit of energy per move, and a flying MAV moved on every step since the start
    code = fire_ending(d, radius) if fired else move_ending(False, outside_box(px, py, pz, p),
                                                            out_of_energy(t1, max_steps))
    stop = flying and code != FLYING
    d_new = _dist(px, py, pz, tx, ty, tz)
    S[_row(MEND, ln)] = float(code) if stop else S[_row(MEND, ln)]
    S[_row(MDEND, ln)] = (d if fired else d_new) if stop else S[_row(MDEND, ln)]
    S[_row(MSTEPS, ln)] = (S[_row(TT, ln)] if fired else t1) if stop else S[_row(MSTEPS, ln)]
    S[_row(MFLY, ln)] = 0.0 if stop else S[_row(MFLY, ln)]
    S[_row(NFLY, ln)] = S[_row(NFLY, ln)] - 1.0 if stop else S[_row(NFLY, ln)]
    S[_row(PX, ln)] = px if moved else ox
    S[_row(PY, ln)] = py if moved else oy
    S[_row(PZ, ln)] = pz if moved else oz
    S[_row(F0, ln)] = f0 if moved else S[_row(F0, ln)]
    S[_row(F1, ln)] = f1 if moved else S[_row(F1, ln)]
    S[_row(F2, ln)] = f2 if moved else S[_row(F2, ln)]
    S[_row(U0, ln)] = u0 if moved else S[_row(U0, ln)]
    S[_row(U1, ln)] = u1 if moved else S[_row(U1, ln)]
    S[_row(U2, ln)] = u2 if moved else S[_row(U2, ln)]
    S[_row(R0, ln)] = r0 if moved else S[_row(R0, ln)]
    S[_row(R1, ln)] = r1 if moved else S[_row(R1, ln)]
    S[_row(R2, ln)] = r2 if moved else S[_row(R2, ln)]


@njit(cache=True, forceinline=True, error_model="numpy")
def _start_team(S, Wt, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start, n_rows, G, E, M,
                MB, MW):
    """Lane ln takes team episode k, as ``run_team_episode`` starts it."""
    i = k // E
    e = k % E
    lane_k[ln] = k
    for q in range(G):
        Wt[_row(q, ln)] = genomes[i, q]
    for q in range(n_rows):
        S[_row(q, ln)] = 0.0  # memory starts at 0 every epoch (docs/model.md §4.3)
    tx = target_pos0[e, 0]
    ty = target_pos0[e, 1]
    tz = target_pos0[e, 2]
    S[_row(TX, ln)] = tx
    S[_row(TY, ln)] = ty
    S[_row(TZ, ln)] = tz
    S[_row(NFLY, ln)] = M
    for m in range(M):
        b = MB + m * MW
        px = mav_pos0[e, m, 0]
        py = mav_pos0[e, m, 1]
        pz = mav_pos0[e, m, 2]
        s, c = sincos(mav_azimuth0[e, m])
        S[_row(b, ln)] = px
        S[_row(b + 1, ln)] = py
        S[_row(b + 2, ln)] = pz
        S[_row(b + F0, ln)] = s
        S[_row(b + F2, ln)] = c
        S[_row(b + U1, ln)] = 1.0
        S[_row(b + R0, ln)] = -c  # right = f x up
        S[_row(b + R2, ln)] = s
        S[_row(b + B_FLY, ln)] = 1.0
        out_d_start[i, e, m] = _dist(px, py, pz, tx, ty, tz)


@njit(cache=True, forceinline=True, error_model="numpy")
def finish_single_lanes(S, seed, lane_k, nl, genomes, p, flee_dirs, E, out_ending, out_d_end, out_steps, out_outcome,
                        out_length, out_hits, state, w, target, city):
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
            state, w, target, city, int(S[_row(TT, ln)]), S[_row(PX, ln)],
            S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(F0, ln)], S[_row(F1, ln)], S[_row(F2, ln)],
            S[_row(U0, ln)], S[_row(U1, ln)], S[_row(U2, ln)], S[_row(R0, ln)], S[_row(R1, ln)],
            S[_row(R2, ln)], S[_row(TX, ln)], S[_row(TY, ln)], S[_row(TZ, ln)], S[_row(DET, ln)] != 0.0)
        out_outcome[i, e] = outcome
        out_length[i, e] = length
        out_hits[i, e] = hits


@njit(cache=True, forceinline=True, error_model="numpy")
def finish_team_lanes(S, lane_k, nl, genomes, p, E, out_ending, out_d_end, out_steps, out_outcome, out_length,
                      out_hits, state, energy, flying, w, target, city):
    """The scalar driver (``episode.team_steps``) finishes the episodes of lanes 0 .. nl - 1 that
    ``run_team_lanes`` left (``TAIL``), each from the start of its next step (as
    ``finish_single_lanes``)."""
    M = p.team_size
    max_steps = float(p.energy_steps)
    n_mem, _, _, _, _, _, _, _, MB = _net_layout(p)
    MW = B_MEM + n_mem
    W = scratch_width(p)
    norec = no_episode_recording(M)
    for ln in range(nl):
        k = lane_k[ln]
        i = k // E
        e = k % E
        t = S[_row(TT, ln)]
        for m in range(M):
            b = MB + m * MW
            for q in range(12):
                state[m, q] = S[_row(b + q, ln)]
            up = S[_row(b + B_FLY, ln)] != 0.0
            flying[m] = up
            energy[m] = max_steps - t  # a unit per move, and a flying MAV moved on every step
            out_ending[i, e, m] = 0 if up else int(S[_row(b + B_END, ln)])  # FLYING
            out_steps[i, e, m] = int(S[_row(b + B_STEPS, ln)])
            out_d_end[i, e, m] = S[_row(b + B_DEND, ln)]
            mo, _, _ = scratch_offsets(p, m * W)
            for q in range(n_mem):
                w[mo + q] = S[_row(b + B_MEM + q, ln)]
        target[0] = S[_row(TX, ln)]
        target[1] = S[_row(TY, ln)]
        target[2] = S[_row(TZ, ln)]
        outcome, length, hits = team_steps(
            genomes[i], p, out_ending[i, e], out_d_end[i, e], out_steps[i, e], norec, state, energy, flying, w,
            target, city, int(t), S[_row(DAMAGED, ln)] != 0.0, int(S[_row(DAMAGED_AT, ln)]), int(S[_row(HITS, ln)]),
            int(S[_row(OUTCOME, ln)]), int(S[_row(NFLY, ln)]))
        out_outcome[i, e] = outcome
        out_length[i, e] = length
        out_hits[i, e] = hits
