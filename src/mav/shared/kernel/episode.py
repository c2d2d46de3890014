"""One episode (one genome, one epoch, M MAVs) run to its end: the two drivers of ``step``.

``run_single_episode`` (static and evasive: one MAV, its state in locals) and
``run_team_episode`` (M MAVs, state in rows) take the same steps in the same order (docs/model.md §2, §5,
6): the target's turn, then every MAV senses and thinks on the state at the start of the step,
then, in MAV order, the end unit or a rotation, a move, a unit of energy and the checks. Both call
``step.sense_scalar``, ``step.network``, ``step.fly`` and ``step.outside_box``, so the physics of a
step is written once; tests hold both drivers to the readable reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from mav.shared.kernel.city import NO_HIT, cast, sense_rays
from mav.shared.kernel.fmath import sincos, tanh
from mav.shared.kernel.params import KIND_EVASIVE
from mav.shared.kernel.perturb import epoch_factors, lag_outputs, move, sense_noisy
from mav.shared.kernel.record import record_mav, record_single, record_target, recording
from mav.shared.kernel.rules import (
    FAIL,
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
    dist,
    epoch_uniform,
    flee,
    fly,
    fly_outputs,
    network,
    outside_box,
    scratch_offsets,
    scratch_width,
    sense_scalar,
)

__all__ = ["run_single_episode", "run_team_episode", "single_steps", "team_steps"]


@njit(cache=True)
def run_single_episode(g, p, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                       ending, d_start, d_end, steps, rec, state, w, target, city, pert):
    """One MAV's episode (static and evasive scenarios), its state in locals; returns
    (outcome, length, hits).

    Arguments as ``run_team_episode``'s with M = 1; ``state`` (1, 12) and ``target`` (3,) serve the
    target's flee only. ``rec`` and ``city`` are None or tuples (see ``run_team_episode``), ``pert`` None
    or ``p`` (the perturbations, docs/model.md §14): each combination is a specialisation of its own,
    compiled when first used.
    """
    tx = target_pos0[0]
    ty = target_pos0[1]
    tz = target_pos0[2]
    px = mav_pos0[0, 0]
    py = mav_pos0[0, 1]
    pz = mav_pos0[0, 2]
    f0, f2 = sincos(mav_azimuth0[0])  # heading azimuth a: f = (sin a, 0, cos a)
    f1 = 0.0
    u0 = 0.0
    u1 = 1.0
    u2 = 0.0
    r0 = -f2  # right = f x up
    r1 = 0.0
    r2 = f0
    for i in range(w.shape[0]):
        w[i] = 0.0  # memory starts at 0 every epoch (docs/model.md §4.3)
    d_start[0] = math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2)
    # the step and flags as typed values, not literals: a literal would compile a copy of the steps of
    # their own beside the one the lanes call (``kernel.lanes``)
    return single_steps(g, p, flee_dirs, target_seed, ending, d_end, steps, rec, state, w, target, city, pert,
                        np.int64(0), px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, tx, ty, tz, np.bool_(False),
                        0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@njit(cache=True)
def single_steps(g, p, flee_dirs, target_seed, ending, d_end, steps, rec, state, w, target, city, pert, t,
                 px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, tx, ty, tz, detected, ly, lp, lr, gx, gy, gz):
    """A single-MAV episode from the start of step t to its end: the MAV at (px, py, pz) with the
    frame (f, u, r), the target at (tx, ty, tz) and whether it has ``detected`` the MAV, the
    network's memory in ``w`` (at ``scratch_offsets``). ``run_single_episode`` calls it at step 0;
    the lanes (``kernel.lanes``) hand it their last episodes. Returns (outcome, length, hits).
    ``pert``: None, or ``p`` itself for the perturbed step (docs/model.md §14), the rotation lag's
    state (ly, lp, lr) and the gusts' (gx, gy, gz): None compiles no perturbation code (``lanes_single``)."""
    kind = p.kind
    n_in = p.n_in
    n_rot = p.n_rot
    max_steps = p.energy_steps
    radius = p.target_radius_gu
    mo, ho, ao = scratch_offsets(p, 0)
    H = p.n_hidden
    mem_kind = p.memory
    feedforward = p.feedforward
    n_out = n_rot + 1
    b_out = n_out * n_in  # where the biases start, for the feedforward case (docs/model.md §4.4)
    discrete = p.discrete
    tan_db = p.tan_deadband
    dist_div = p.distance_divisor
    angle_div = p.angle_divisor
    roll_code = p.discrete_roll
    speed = p.speed_gu_per_step
    # docs/model.md §14: the epoch's factors, the lag's and the gusts' state
    kt, vs, swx, swz = epoch_factors(target_seed, pert) if pert is not None else (1.0, speed, 0.0, 0.0)
    end = FLYING
    n_moves = t
    while t < max_steps:
        if kind == KIND_EVASIVE:  # the target's turn, before the MAV (docs/model.md §6.2)
            if detected:
                state[0, 0] = px
                state[0, 1] = py
                state[0, 2] = pz
                target[0] = tx
                target[1] = ty
                target[2] = tz
                flee(target, state, 0, flee_dirs, p, city)
                tx = target[0]
                ty = target[1]
                tz = target[2]
            detected = detects(math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2), p.detection_radius_gu,
                               detected, epoch_uniform(target_seed, t), p.detection_probability)
        if pert is not None:
            x0, x1, x2, x3, d = sense_noisy(target_seed, t, px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete,
                                            tan_db, radius, dist_div, angle_div, roll_code, p.noise_tan, p.noise_gu)
        else:
            x0, x1, x2, x3, d = sense_scalar(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete, tan_db, radius,
                                             dist_div, angle_div, roll_code)
        w[0] = x0
        w[1] = x1
        w[2] = x2
        w[3] = x3
        if city is not None:  # rays after the four inputs (docs/model.md §11)
            sense_rays(w, 4, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, discrete, city)
        if feedforward:  # written out: see the note in ``step``
            for k in range(n_out):
                acc = g[b_out + k]
                for i in range(n_in):
                    acc += g[k * n_in + i] * w[i]
                w[ao + k] = acc
        else:
            network(g, w, 0, mo, ho, ao, n_in, n_rot, H, mem_kind)
        if recording(rec):
            record_single(rec[0], rec[1], rec[2], t, px, py, pz, f0, f1, f2, u0, u1, u2,
                          max_steps - t, True, d, w, ao, n_in, n_rot, tx, ty, tz, detected)
        if w[ao + n_rot] > 0.0:  # the end unit: the epoch ends here, without moving (docs/model.md §2)
            end = fire_ending(d, radius)
            n_moves = t
            break
        ox = px
        oy = py
        oz = pz
        if pert is not None:  # the lag, the epoch's factors and the wind (docs/model.md §14.2-§14.4)
            ly, lp, lr = lag_outputs(ly, lp, lr, tanh(w[ao]), tanh(w[ao + 1]) if p.pitch else 0.0,
                                     tanh(w[ao + 2]) if p.roll else 0.0, p.lag_alpha, p.pitch, p.roll)
            _, _, _, f0, f1, f2, u0, u1, u2, r0, r1, r2 = fly_outputs(ly * kt, lp * kt, lr * kt, p, px, py, pz, f0,
                                                                      f1, f2, u0, u1, u2, r0, r1, r2)
            px, py, pz, gx, gy, gz = move(target_seed, t, ox, oy, oz, f0, f1, f2, vs, swx, swz, gx, gy, gz, p)
        else:
            px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = fly(w, ao, p, px, py, pz, f0, f1, f2, u0, u1, u2,
                                                                 r0, r1, r2)
        t += 1
        n_moves = t
        crashed = False
        if city is not None:  # the whole move against the buildings and the ground (docs/model.md §11)
            th = cast(ox, oy, oz, f0, f1, f2, speed, city)
            if th != NO_HIT:
                px = ox + th * f0
                py = oy + th * f1
                pz = oz + th * f2
                crashed = True
        end = move_ending(crashed, outside_box(px, py, pz, p), out_of_energy(t, max_steps))
        if end != FLYING:
            break
    length = single_length(n_moves, end)
    d_end[0] = math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2)
    ending[0] = end
    steps[0] = n_moves
    if recording(rec):
        record_single(rec[0], rec[1], rec[2], length, px, py, pz, f0, f1, f2, u0, u1, u2,
                      max_steps - n_moves, False, d_end[0], w, ao, n_in, n_rot, tx, ty, tz, detected)
        rec[1][0, length, :] = 0.0
    return single_outcome(end), length, 0


@njit(cache=True)
def run_team_episode(g, p, mav_pos0, mav_azimuth0, target_pos0, ending, d_start, d_end, steps, rec, state, energy,
                     flying, w, target, city):
    """Run one episode of M MAVs to its end; return (outcome, length, hits).

    g (G,); mav_pos0 (M, 3); mav_azimuth0 (M,); target_pos0 (3,). Per-MAV results go to ending,
    d_start, d_end, steps (M,). ``rec``: None, or (rec_mav (M, T+1, N_REC_MAV), rec_net
    (M, T+1, n_in + n_out), rec_target (T+1, N_REC_TARGET)), which receive row t of each step and
    the row after the last one (``record``). Scratch, reused across episodes: state (M, 12) =
    position, forward, up, right; energy, flying (M,); w (M * W) the networks' inputs, memory,
    hidden units and activations (``step.scratch_width`` values per MAV); target (3,). ``city``:
    None, or the city tuple of ``kernel.city``: rays after the team's two inputs, and crashes
    (docs/model.md §11). None and a tuple are two types to numba: the code that recording or a
    city needs is compiled only into the specialisations that have them.
    """
    M = p.team_size
    max_steps = p.energy_steps
    for i in range(3):
        target[i] = target_pos0[i]
    for m in range(M):
        s, c = sincos(mav_azimuth0[m])
        for i in range(3):
            state[m, i] = mav_pos0[m, i]
        state[m, 3] = s
        state[m, 4] = 0.0
        state[m, 5] = c
        state[m, 6] = 0.0
        state[m, 7] = 1.0
        state[m, 8] = 0.0
        state[m, 9] = -state[m, 5]  # right = f x up
        state[m, 10] = 0.0
        state[m, 11] = state[m, 3]
        energy[m] = max_steps
        flying[m] = True
        ending[m] = FLYING
        d_start[m] = dist(state, m, target)
        d_end[m] = d_start[m]
        steps[m] = 0
    for i in range(w.shape[0]):
        w[i] = 0.0  # memory starts at 0 every epoch (docs/model.md §4.3)
    return team_steps(g, p, ending, d_end, steps, rec, state, energy, flying, w, target, city, np.int64(0),
                      np.bool_(False), np.int64(0), np.int64(0), np.int64(FAIL), M)


@njit(cache=True)
def team_steps(g, p, ending, d_end, steps, rec, state, energy, flying, w, target, city, t, damaged, damaged_at,
               hits, outcome, n_flying):
    """An episode of M MAVs (the team scenario, docs/model.md §6.3) from the start of step t to its
    end: the MAVs in ``state``, ``energy``, ``flying`` and their networks' memory in ``w``, the
    target in ``target``; ``damaged`` (since step ``damaged_at``), the ``hits`` so far, the
    ``outcome`` so far and the MAVs still flying (``n_flying``); ``ending``, ``d_end`` and ``steps``
    hold the stopped MAVs'. ``run_team_episode`` calls it at step 0; the lanes (``kernel.lanes``)
    hand it their last episodes. Returns (outcome, length, hits)."""
    M = p.team_size
    n_in = p.n_in
    n_rot = p.n_rot
    W = scratch_width(p)
    max_steps = p.energy_steps
    damage_steps = p.damage_duration_steps
    radius = p.target_radius_gu
    _, _, ao0 = scratch_offsets(p, 0)  # activations' offset within a MAV's block of w
    while episode_goes_on(t, max_steps, n_flying, outcome):
        # --- the target's turn (docs/model.md §6.3), before the MAVs: the damage wears off ---
        if damage_wears_off(damaged, t, damaged_at, damage_steps):
            damaged = False
        if recording(rec):
            record_target(rec[2], t, target, damaged)
        tx = target[0]
        ty = target[1]
        tz = target[2]
        # --- 1. sense and 2. think, all MAVs on the state at the start of the step ---
        for m in range(M):
            if not flying[m]:
                continue
            _team_mav_thinks(g, p, m, state, energy, flying, w, tx, ty, tz, damaged, rec, t, city)
        # --- the end unit, in MAV order; then 3. rotate, 4. move, 5. energy, 6. checks (docs/model.md §2, §5) ---
        for m in range(M):
            if not flying[m]:
                continue
            ao = m * W + ao0
            if w[ao + n_rot] > 0.0:
                d = dist(state, m, target)
                d_end[m] = d
                flying[m] = False
                n_flying -= 1
                steps[m] = t
                ending[m] = fire_ending(d, radius)
                if ending[m] == HIT:
                    hits += 1
                    outcome = hit_outcome(True, damaged)
                    if not damaged:
                        damaged = True
                        damaged_at = t
                continue
            px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = fly(
                w, ao, p, state[m, 0], state[m, 1], state[m, 2], state[m, 3], state[m, 4], state[m, 5],
                state[m, 6], state[m, 7], state[m, 8], state[m, 9], state[m, 10], state[m, 11])
            crashed = False
            if city is not None:  # the whole move against the buildings and the ground (docs/model.md §11)
                th = cast(state[m, 0], state[m, 1], state[m, 2], f0, f1, f2, p.speed_gu_per_step, city)
                if th != NO_HIT:
                    crashed = True
                    px = state[m, 0] + th * f0
                    py = state[m, 1] + th * f1
                    pz = state[m, 2] + th * f2
            state[m, 0] = px
            state[m, 1] = py
            state[m, 2] = pz
            state[m, 3] = f0
            state[m, 4] = f1
            state[m, 5] = f2
            state[m, 6] = u0
            state[m, 7] = u1
            state[m, 8] = u2
            state[m, 9] = r0
            state[m, 10] = r1
            state[m, 11] = r2
            energy[m] -= 1
            end = move_ending(crashed, outside_box(px, py, pz, p), out_of_energy(t + 1, max_steps))
            if end == FLYING:
                continue
            ending[m] = end
            flying[m] = False
            n_flying -= 1
            steps[m] = t + 1
            d_end[m] = dist(state, m, target)
        t += 1
    # MAVs still flying when a team epoch ended: they moved on every step, and their current
    # distance counts (docs/model.md §6.3). The output rows are written only when a MAV stops: they
    # sit beside other episodes' rows, which the other threads write (false sharing).
    for m in range(M):
        if flying[m]:
            steps[m] = t
            d_end[m] = dist(state, m, target)
    if recording(rec):
        record_target(rec[2], t, target, damaged)
        for m in range(M):
            record_mav(rec[0], rec[1], m, t, state, energy[m], flying[m], dist(state, m, target),
                       w, m * W, m * W + ao0, n_in, n_rot)
            if not flying[m]:
                rec[1][m, t, :] = 0.0
    return outcome, t, hits


@njit(cache=True, forceinline=True)
def _team_mav_thinks(g, p, m, state, energy, flying, w, tx, ty, tz, damaged, rec, t, city):
    """``team_steps``'s MAV m senses (its four inputs, the target's damage, a teammate near, the rays
    in a city: docs/model.md §3, §11) and thinks, into its block of ``w``; recorded if ``rec`` is."""
    M = p.team_size
    n_in = p.n_in
    n_rot = p.n_rot
    n_out = n_rot + 1
    b_out = n_out * n_in  # where the biases start, for the feedforward case (docs/model.md §4.4)
    xo = m * scratch_width(p)
    mo, ho, ao = scratch_offsets(p, xo)
    x0, x1, x2, x3, d = sense_scalar(state[m, 0], state[m, 1], state[m, 2], state[m, 3], state[m, 4],
                                     state[m, 5], state[m, 10], state[m, 7], tx, ty, tz,
                                     p.discrete, p.tan_deadband, p.target_radius_gu, p.distance_divisor,
                                     p.angle_divisor, p.discrete_roll)
    w[xo] = x0
    w[xo + 1] = x1
    w[xo + 2] = x2
    w[xo + 3] = x3
    w[xo + 4] = 1.0 if damaged else 0.0  # the team's two inputs (docs/model.md §3)
    near = 0.0
    for q in range(M):
        if q != m and flying[q]:
            ddx = state[m, 0] - state[q, 0]
            ddy = state[m, 1] - state[q, 1]
            ddz = state[m, 2] - state[q, 2]
            if math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz) <= p.teammate_radius_gu:
                near = 1.0
                break
    w[xo + 5] = near
    if city is not None:  # rays after the team's two inputs (docs/model.md §11)
        sense_rays(w, xo + 6, state[m, 0], state[m, 1], state[m, 2], state[m, 3], state[m, 4],
                   state[m, 5], state[m, 6], state[m, 7], state[m, 8], state[m, 9], state[m, 10],
                   state[m, 11], p.discrete, city)
    if p.feedforward:  # written out: see the note in ``step``
        for k in range(n_out):
            acc = g[b_out + k]
            for i in range(n_in):
                acc += g[k * n_in + i] * w[xo + i]
            w[ao + k] = acc
    else:
        network(g, w, xo, mo, ho, ao, n_in, n_rot, p.n_hidden, p.memory)
    if recording(rec):
        record_mav(rec[0], rec[1], m, t, state, energy[m], True, d, w, xo, ao, n_in, n_rot)
