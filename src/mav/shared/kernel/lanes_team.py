"""The team's episodes on the SIMD lanes (docs/model.md §6.3): ``run_team_lanes``.

The lanes' layout, the phases both drivers share and the conventions that keep them bit-identical
to the scalar driver are ``kernel.lanes``'s; this module is the team's step order
(``episode.team_steps``'s): the damage wears off; every flying MAV senses and thinks on the state
at the start of the step; then, MAV by MAV, the end unit or the flight and its checks; then the
episode's end, the ended lanes' results and their next episodes. Per lane, the target's rows are
above and MAV m's rows are a block of their own: sensing and the network read and write the block
in place; the flight works on the block copied into working rows (MFLY, MEND, ...), because a loop
that writes rows at a run-time offset does not vectorise.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mav.shared.kernel.episode import team_steps
from mav.shared.kernel.fmath import sincos
from mav.shared.kernel.intrinsics import atomic_fetch_add
from mav.shared.kernel.lanes import (
    B_DEND,
    B_END,
    B_FLY,
    B_MEM,
    B_ROWS,
    B_STEPS,
    B_YAW,
    DAMAGED,
    DAMAGED_AT,
    END,
    F0,
    F1,
    F2,
    FIRE,
    HITS,
    LANES,
    MDEND,
    MEND,
    MFLY,
    MMOVED,
    MSTEPS,
    NFLY,
    OPX,
    OPY,
    OPZ,
    OUTCOME,
    PX,
    PY,
    PZ,
    R0,
    R1,
    R2,
    TAIL,
    TT,
    TX,
    TY,
    TZ,
    U0,
    U1,
    U2,
    XO,
    _any_set,
    _copy_row,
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
    _sense_rays_lane,
    _think,
)
from mav.shared.kernel.record import no_episode_recording
from mav.shared.kernel.rules import (
    CRASHED,
    FLYING,
    HIT,
    damage_wears_off,
    episode_goes_on,
    fire_ending,
    hit_outcome,
    move_ending,
    out_of_energy,
)
from mav.shared.kernel.step import outside_box, scratch_offsets, scratch_width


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
    net = _net_layout(p)
    MB = net[8]  # the MAVs' blocks
    MW = B_MEM + net[0]
    n_rows = MB + M * MW
    S = np.zeros(n_rows * LANES)
    for ln in range(LANES):
        _idle_frame(S, ln, 0)
        for m in range(M):
            _idle_frame(S, ln, MB + m * MW)
    Wt = np.zeros(G * LANES)
    seed = np.zeros(LANES, dtype=np.uint64)  # the team's target does not flee: its seed is unused
    lane_k = np.zeros(LANES, dtype=np.int64)
    max_steps = float(p.energy_steps)
    radius = p.target_radius_gu
    active = np.zeros(M, dtype=np.bool_)  # this step: MAV m flies in some busy lane
    nl = 0
    left = True
    while nl < LANES and left:
        left = _take_team(S, Wt, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0,
                          out_d_start, n_rows, G, E, M, MB, MW)
        nl += 1 if left else 0
    while nl > 0:
        nrun = _lanes_to_run(nl)
        _damage_wears_off(S, nrun, float(p.damage_duration_steps))  # the target's turn (docs/model.md §6.3)
        # --- 1. sense and 2. think, every MAV on the state at the start of the step ---
        for m in range(M):
            b = MB + m * MW
            active[m] = _any_set(S, b + B_FLY, nl)  # (only m's own flight below changes its row)
            if active[m]:  # else no busy lane has this MAV flying: its outputs go unused
                _team_sense_think(S, Wt, m, nl, nrun, p, net, MB, MW, kin, city)
        # --- the end unit, in MAV order; then 3. rotate, 4. move, 5. energy, 6. checks ---
        for m in range(M):
            if not active[m]:
                continue
            b = MB + m * MW
            for q in range(B_MEM):  # MAV m's block into the working rows
                _copy_row(S, b + q, B_ROWS[q], nrun)
            # the loops here, where the readings ``kin`` are a constant (as in ``run_single_lanes``)
            if p.roll:
                for ln in range(nrun):
                    _team_act(S, ln, p, True, True, radius, max_steps, kin, city)
            elif p.pitch:
                for ln in range(nrun):
                    _team_act(S, ln, p, True, False, radius, max_steps, kin, city)
            else:
                for ln in range(nrun):
                    _team_act(S, ln, p, False, False, radius, max_steps, kin, city)
            if city is not None:
                _team_crash(S, nl, p, city)
            for q in range(B_MEM):
                if q < B_YAW or q > B_YAW + 3:  # the block back; the flight leaves the outputs as they are
                    _copy_row(S, B_ROWS[q], b + q, nrun)
        _step_done(S, nrun, max_steps)
        nl, more = _close_ended_team(S, Wt, seed, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0,
                                     target_pos0, out_d_start, n_rows, G, E, M, MB, MW, out_ending, out_d_end,
                                     out_steps, out_outcome, out_length, out_hits)
        left = left and more
        if not left and nl <= TAIL:  # the last few episodes: the caller hands them to the scalar driver
            break
    return S, seed, lane_k, nl


@njit(cache=True, forceinline=True, error_model="numpy")
def _damage_wears_off(S, nrun, damage_steps):
    """The target's damage wears off ``damage_steps`` after the hit (``rules.damage_wears_off``), lanes 0 .. nrun - 1."""
    for ln in range(nrun):
        dmg = S[_row(DAMAGED, ln)]
        off = damage_wears_off(dmg != 0.0, S[_row(TT, ln)], S[_row(DAMAGED_AT, ln)], damage_steps)
        S[_row(DAMAGED, ln)] = 0.0 if off else dmg


@njit(cache=True, forceinline=True, error_model="numpy")
def _step_done(S, nrun, max_steps):
    """The step counted, and whether the episode goes on (a MAV flies, energy is left, no success:
    ``rules.episode_goes_on``) into row END, lanes 0 .. nrun - 1."""
    for ln in range(nrun):
        t1 = S[_row(TT, ln)] + 1.0
        S[_row(TT, ln)] = t1
        on = episode_goes_on(t1, max_steps, S[_row(NFLY, ln)], S[_row(OUTCOME, ln)])
        S[_row(END, ln)] = 0.0 if on else 1.0


@njit(cache=True, forceinline=True, error_model="numpy")
def _take_team(S, Wt, lane_k, ln, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start, n_rows,
               G, E, M, MB, MW):
    """Lane ln takes the batch's next team episode (``_start_team``); False when none is left."""
    k = atomic_fetch_add(counter, 0, 1)
    if k >= n_ep:
        return False
    _start_team(S, Wt, lane_k, ln, k, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start, n_rows, G, E, M,
                MB, MW)
    return True


@njit(cache=True, forceinline=True, error_model="numpy")
def _team_sense_think(S, Wt, m, nl, nrun, p, net, MB, MW, kin, city):
    """MAV m senses (its four inputs, the target's damage, a teammate near, the range sensors in a
    city) and thinks, on lanes 0 .. nrun - 1, in its block of rows."""
    n_mem, cols, _, HO, AO, b1, w2, b2, _ = net
    M = p.team_size
    b = MB + m * MW
    _sense_all(S, nrun, b, p.discrete, p.tan_deadband, p.target_radius_gu, p.distance_divisor, p.angle_divisor, kin)
    team_r = p.teammate_radius_gu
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
            _sense_rays_lane(S, ln, b, XO + 6, p.discrete, city)
    _think(S, Wt, nrun, p.n_in, p.n_rot, p.n_hidden, p.memory, n_mem, cols, b + B_MEM, HO, AO, b1, w2, b2)
    _outputs(S, nrun, AO, p.n_rot, b + B_YAW)


@njit(cache=True, forceinline=True, error_model="numpy")
def _team_crash(S, nl, p, city):
    """The crash test of the move of the MAV in the working rows, lanes 0 .. nl - 1 (docs/model.md
    §11): a MAV whose move met a building or the ground stops there, CRASHED."""
    for ln in range(nl):
        if S[_row(MMOVED, ln)] != 0.0 and _crash(S, ln, p.speed_gu_per_step, np.inf, city):
            if S[_row(MFLY, ln)] != 0.0:  # the move ended its flight only now
                S[_row(MFLY, ln)] = 0.0
                S[_row(NFLY, ln)] = S[_row(NFLY, ln)] - 1.0
                S[_row(MSTEPS, ln)] = S[_row(TT, ln)] + 1.0
            S[_row(MEND, ln)] = float(CRASHED)
            S[_row(MDEND, ln)] = _dist(S[_row(PX, ln)], S[_row(PY, ln)], S[_row(PZ, ln)], S[_row(TX, ln)],
                                       S[_row(TY, ln)], S[_row(TZ, ln)])


@njit(cache=True, forceinline=True, error_model="numpy")
def _close_ended_team(S, Wt, seed, lane_k, nl, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0,
                      out_d_start, n_rows, G, E, M, MB, MW, out_ending, out_d_end, out_steps, out_outcome, out_length,
                      out_hits):
    """The lanes whose team episode ended this step write their results (a MAV still flying: its
    distance now, docs/model.md §6.3) and take the next episode, as ``run_single_lanes``'s
    ``_close_ended``. Returns (nl, whether episodes are left)."""
    more = True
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
        if _take_team(S, Wt, lane_k, ln, counter, n_ep, genomes, mav_pos0, mav_azimuth0, target_pos0, out_d_start,
                      n_rows, G, E, M, MB, MW):
            ln += 1
        else:
            more = False
            nl -= 1
            if ln < nl:
                _move_lane(S, Wt, seed, lane_k, nl, ln, n_rows, G)
    return nl, more


@njit(cache=True, forceinline=True, error_model="numpy")
def _near(S, ln, b, bq, team_r):
    """Whether lane ln's MAV in block b has the one in block bq, flying, within ``team_r``
    (``run_team_episode``'s teammate input: the distance from b to bq)."""
    d = _dist(S[_row(b, ln)], S[_row(b + 1, ln)], S[_row(b + 2, ln)], S[_row(bq, ln)], S[_row(bq + 1, ln)],
              S[_row(bq + 2, ln)])
    return (S[_row(bq + B_FLY, ln)] != 0.0) & (d <= team_r)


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
    _team_hit(S, ln, fired and fire_ending(d, radius) == HIT)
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
    _team_stop(S, ln, flying and code != FLYING, code, fired, d, _dist(px, py, pz, tx, ty, tz), t1)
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
def _team_hit(S, ln, hit):
    """A hit on lane ln's target (docs/model.md §6.3): it damages an undamaged target, and a second
    hit within the damage window succeeds (``rules.hit_outcome``)."""
    damaged = S[_row(DAMAGED, ln)] != 0.0
    S[_row(OUTCOME, ln)] = float(hit_outcome(True, damaged)) if hit else S[_row(OUTCOME, ln)]
    S[_row(DAMAGED_AT, ln)] = S[_row(TT, ln)] if (hit and not damaged) else S[_row(DAMAGED_AT, ln)]
    S[_row(DAMAGED, ln)] = 1.0 if hit else S[_row(DAMAGED, ln)]
    S[_row(HITS, ln)] = S[_row(HITS, ln)] + 1.0 if hit else S[_row(HITS, ln)]


@njit(cache=True, forceinline=True, error_model="numpy")
def _team_stop(S, ln, stop, code, fired, d, d_new, t1):
    """Lane ln's MAV in the working rows stops this step (``stop``) with the ending ``code``: its
    distance (d where it fired, d_new where it moved) and its steps, one fewer MAV flying."""
    S[_row(MEND, ln)] = float(code) if stop else S[_row(MEND, ln)]
    S[_row(MDEND, ln)] = (d if fired else d_new) if stop else S[_row(MDEND, ln)]
    S[_row(MSTEPS, ln)] = (S[_row(TT, ln)] if fired else t1) if stop else S[_row(MSTEPS, ln)]
    S[_row(MFLY, ln)] = 0.0 if stop else S[_row(MFLY, ln)]
    S[_row(NFLY, ln)] = S[_row(NFLY, ln)] - 1.0 if stop else S[_row(NFLY, ln)]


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
