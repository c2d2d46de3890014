"""Episodes on SIMD lanes: the layout and the phases the two lane drivers share (static and evasive:
``lanes_single.run_single_lanes``; the team: ``lanes_team.run_team_lanes``). ``LANES`` episodes
advance together.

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
    cast_under,
    cell_of,
    ray_input,
    reach_top,
    sense_ray,
)
from mav.shared.kernel.fmath import sqrt, tanh
from mav.shared.kernel.perturb import sense_noisy
from mav.shared.kernel.step import (
    MEM_ELMAN,
    MEM_JORDAN,
    fly_default,
    fly_reading,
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
# The perturbations (docs/model.md §14; single MAV): the lag's state, the epoch's rotation factor and
# speed, its steady wind, the gusts' state
LY, LP, LR, KT, VS, SWX, SWZ, GX, GY, GZ = range(36, 46)
N_STATE = 46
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
def _sense_noisy(S, ln, seed, discrete, tan_db, radius, p, roll_code):
    """``perturb.sense_noisy`` for lane ln (the single MAV, at its step TT) into the rows at XO and DD."""
    x0, x1, x2, x3, d = sense_noisy(
        seed, np.int64(S[_row(TT, ln)]), S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(F0, ln)],
        S[_row(F1, ln)], S[_row(F2, ln)], S[_row(R1, ln)], S[_row(U1, ln)], S[_row(TX, ln)], S[_row(TY, ln)],
        S[_row(TZ, ln)], discrete, tan_db, radius, p.distance_divisor, p.angle_divisor, roll_code, p.noise_tan,
        p.noise_gu)
    S[_row(XO, ln)] = x0
    S[_row(XO + 1, ln)] = x1
    S[_row(XO + 2, ln)] = x2
    S[_row(XO + 3, ln)] = x3
    S[_row(DD, ln)] = d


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
def _any_set(S, q, nl):
    """Whether row q is non-zero in any of lanes 0 .. nl - 1."""
    for ln in range(nl):
        if S[_row(q, ln)] != 0.0:
            return True
    return False
