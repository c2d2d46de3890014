"""The per-step entry point: N episodes advanced one step in one compiled call, actions from outside.

Gymnasium and PettingZoo environments (``mav.envs``) own the policy, so they cannot hand the
whole episode to ``batch.run_batch``. ``step_envs`` advances N episodes (M MAVs each) by one step
given external actions, in the order of the episode drivers (docs/model.md §2, §5, §6): the end unit or a
rotation, a move, a unit of energy and the checks in MAV order; then, if the episode goes on, the
target's turn of the next step and every MAV's sensing. The physics is ``step``'s own inline code
(``sense_scalar``, ``fly_outputs``, ``outside_box``, ``flee``, ``epoch_uniform``), the very code
the drivers inline, so an env and evolution fly the same task; tests hold an env driven by a
champion's network equal, step for step, to ``mav evaluate``.

State of N episodes of M MAVs in four arrays (few arrays: each array an inlined helper takes
costs reference counts on every call, which halved the speed with one array per quantity):
mav (N, M, F_N) float64, per MAV: position, forward, up, right (F_POS..F_POS + 11), then the
``F_*`` slots (energy, distances, reward, flags, ending and steps as whole floats); ep (N, E_N)
float64, per episode: the target's position and the fitness; status (N, S_N) int64, the ``S_*``
slots; seed (N,) uint64, each epoch's target stream. obs (N, M, n_in) receives the sensor inputs.

Rewards: at its end a single-MAV episode pays its fitness (equation 1 with one epoch). A team
pays each MAV its share alpha/M of <alpha> when its part ends (or when the episode ends, if it is
still flying), and the change of the episode's bonus to the MAV that hit: the half-success bonus
on the first hit, the rest of the success bonus on a hit while the target is damaged; the MAVs'
rewards sum to equation 2 of the epoch.
"""

from __future__ import annotations

import math

from numba import njit

from mav.shared.kernel.fmath import sincos, tanh
from mav.shared.kernel.params import KIND_EVASIVE, KIND_TEAM
from mav.shared.kernel.perturb import epoch_factors, lag_outputs, move, sense_noisy
from mav.shared.kernel.rules import (
    FAIL,
    FLYING,
    HALF_SUCCESS,
    HIT,
    SUCCESS,
    counts_alpha,
    damage_wears_off,
    detects,
    episode_goes_on,
    fire_ending,
    hit_outcome,
    move_ending,
    out_of_energy,
)
from mav.shared.kernel.step import (
    epoch_uniform,
    flee,
    fly_outputs,
    network,
    outside_box,
    scratch_offsets,
    sense_scalar,
)

# Slots of ``status`` (N, S_N).
S_T, S_DETECTED, S_DAMAGED, S_DAMAGED_AT, S_HITS, S_OUTCOME, S_N_FLYING, S_DONE = range(8)
S_N = 8
# Slots of ``mav`` (N, M, F_N) after the 12 of position, forward, up, right.
F_POS = 0
F_ENERGY, F_D_START, F_D_END, F_D_SENSED, F_REWARD, F_FLYING, F_ENDED, F_ENDING, F_STEPS = range(12, 21)
F_LAG = 21  # the perturbations' rotation lag (docs/model.md §14.2), yaw, pitch, roll: 21-23
F_N = 24
# Slots of ``ep`` (N, E_N): the target's position (0-2), the episode's fitness, then the
# perturbations' (docs/model.md §14.3, §14.4): the epoch's rotation factor and speed, its steady
# wind (x, z), the gusts (x, y, z).
E_TARGET, E_FITNESS, E_KT, E_VS, E_SWX, E_SWZ, E_GUST = 0, 3, 4, 5, 6, 7, 8
E_N = 11


@njit(cache=True, forceinline=True, error_model="numpy")
def _dist(px, py, pz, tx, ty, tz):
    """``step.dist`` on scalars (an inlined helper taking arrays costs reference counts per call)."""
    dx = px - tx
    dy = py - ty
    dz = pz - tz
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, forceinline=True, error_model="numpy")
def _sense(p, n, mav, ep, status, seed, obs):
    """Sensor inputs (docs/model.md §3) of every MAV that flies or ended on this call into obs[n]."""
    M = p.team_size
    team_r = p.teammate_radius_gu
    tx = ep[n, 0]
    ty = ep[n, 1]
    tz = ep[n, 2]
    for m in range(M):
        if mav[n, m, F_FLYING] == 0.0 and mav[n, m, F_ENDED] == 0.0:
            continue
        if p.perturbed:  # the sensor noise (docs/model.md §14.1), single MAV
            x0, x1, x2, x3, d = sense_noisy(seed[n], status[n, S_T], mav[n, m, 0], mav[n, m, 1], mav[n, m, 2],
                                            mav[n, m, 3], mav[n, m, 4], mav[n, m, 5], mav[n, m, 10], mav[n, m, 7],
                                            tx, ty, tz, p.discrete, p.tan_deadband, p.target_radius_gu,
                                            p.distance_divisor, p.angle_divisor, p.discrete_roll, p.noise_tan,
                                            p.noise_gu)
        else:
            x0, x1, x2, x3, d = sense_scalar(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], mav[n, m, 3], mav[n, m, 4],
                                             mav[n, m, 5], mav[n, m, 10], mav[n, m, 7], tx, ty, tz,
                                             p.discrete, p.tan_deadband, p.target_radius_gu, p.distance_divisor,
                                             p.angle_divisor, p.discrete_roll)
        mav[n, m, F_D_SENSED] = d
        obs[n, m, 0] = x0
        obs[n, m, 1] = x1
        obs[n, m, 2] = x2
        # d / diagonal exceeds 1 only in the final observation after leaving the box (the bound of the
        # distance's observation space: 1.0 for the default scale, docs/model.md §10.8)
        obs[n, m, 3] = min(x3, p.diagonal_gu / p.distance_divisor)
        if p.kind == KIND_TEAM:  # the team's two inputs (docs/model.md §3)
            obs[n, m, 4] = 1.0 if status[n, S_DAMAGED] != 0 else 0.0
            near = 0.0
            for q in range(M):
                if q != m and mav[n, q, F_FLYING] != 0.0:
                    ddx = mav[n, m, 0] - mav[n, q, 0]
                    ddy = mav[n, m, 1] - mav[n, q, 1]
                    ddz = mav[n, m, 2] - mav[n, q, 2]
                    if math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz) <= team_r:
                        near = 1.0
                        break
            obs[n, m, 5] = near


@njit(cache=True, forceinline=True, error_model="numpy")
def _target_turn(p, flee_dirs, n, mav, ep, status, seed):
    """The target's turn of step status[n, S_T], before the MAVs (docs/model.md §6.2 / 6.3)."""
    t = status[n, S_T]
    if p.kind == KIND_EVASIVE:
        if status[n, S_DETECTED] != 0:
            flee(ep[n], mav[n], 0, flee_dirs, p)  # ep[n, :3] is the target, mav[n, :, :3] the positions
        d = _dist(mav[n, 0, 0], mav[n, 0, 1], mav[n, 0, 2], ep[n, 0], ep[n, 1], ep[n, 2])
        status[n, S_DETECTED] = 1 if detects(d, p.detection_radius_gu, status[n, S_DETECTED] != 0,
                                             epoch_uniform(seed[n], t), p.detection_probability) else 0
    elif p.kind == KIND_TEAM:
        if damage_wears_off(status[n, S_DAMAGED] != 0, t, status[n, S_DAMAGED_AT], p.damage_duration_steps):
            status[n, S_DAMAGED] = 0


@njit(cache=True)
def begin(p, flee_dirs, n, mav_pos0, mav_azimuth0, target_pos0, target_seed, mav, ep, status, seed, obs):
    """Start episode n from mav_pos0 (M, 3), mav_azimuth0 (M,), target_pos0 (3,), target_seed; sense step 0."""
    M = p.team_size
    for i in range(E_N):
        ep[n, i] = 0.0
    for i in range(3):
        ep[n, E_TARGET + i] = target_pos0[i]
    seed[n] = target_seed
    for k in range(S_N):
        status[n, k] = 0
    status[n, S_OUTCOME] = FAIL
    status[n, S_N_FLYING] = M
    for m in range(M):
        for k in range(F_N):
            mav[n, m, k] = 0.0
        s, c = sincos(mav_azimuth0[m])
        for i in range(3):
            mav[n, m, i] = mav_pos0[m, i]
        mav[n, m, 3] = s
        mav[n, m, 4] = 0.0
        mav[n, m, 5] = c
        mav[n, m, 6] = 0.0
        mav[n, m, 7] = 1.0
        mav[n, m, 8] = 0.0
        mav[n, m, 9] = -mav[n, m, 5]  # right = f x up
        mav[n, m, 10] = 0.0
        mav[n, m, 11] = mav[n, m, 3]
        mav[n, m, F_ENERGY] = p.energy_steps
        mav[n, m, F_FLYING] = 1.0
        mav[n, m, F_ENDING] = FLYING
        mav[n, m, F_D_START] = _dist(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], ep[n, 0], ep[n, 1], ep[n, 2])
        mav[n, m, F_D_END] = mav[n, m, F_D_START]
        for i in range(obs.shape[2]):
            obs[n, m, i] = 0.0
    if p.perturbed:  # the epoch's own factors and steady wind (docs/model.md §14.3, §14.4)
        ep[n, E_KT], ep[n, E_VS], ep[n, E_SWX], ep[n, E_SWZ] = epoch_factors(target_seed, p)
    _target_turn(p, flee_dirs, n, mav, ep, status, seed)
    _sense(p, n, mav, ep, status, seed, obs)


@njit(cache=True, forceinline=True, error_model="numpy")
def _end_part(mav, n, m, status, ending):
    """MAV m of episode n stops flying with ``ending``."""
    mav[n, m, F_FLYING] = 0.0
    mav[n, m, F_ENDED] = 1.0
    mav[n, m, F_ENDING] = ending
    status[n, S_N_FLYING] -= 1


@njit(cache=True, forceinline=True, error_model="numpy")
def _lagged(p, mav, n, m, kt, yaw_out, pitch_out, roll_out):
    """The rotation outputs flown (docs/model.md §14.2, §14.3): lagged (state in mav[n, m, F_LAG:]),
    times the epoch's factor ``kt``."""
    ly, lp, lr = lag_outputs(mav[n, m, F_LAG], mav[n, m, F_LAG + 1], mav[n, m, F_LAG + 2], yaw_out, pitch_out,
                             roll_out, p.lag_alpha, p.pitch, p.roll)
    mav[n, m, F_LAG] = ly
    mav[n, m, F_LAG + 1] = lp
    mav[n, m, F_LAG + 2] = lr
    return ly * kt, lp * kt, lr * kt


@njit(cache=True, forceinline=True, error_model="numpy")
def _drifted(p, ep, n, seed, t, ox, oy, oz, f0, f1, f2):
    """The position after step t's move from (ox, oy, oz) along f at the epoch's speed in the wind
    (docs/model.md §14.3, §14.4); the gusts' state in ep[n, E_GUST:]."""
    px, py, pz, gx, gy, gz = move(seed, t, ox, oy, oz, f0, f1, f2, ep[n, E_VS], ep[n, E_SWX], ep[n, E_SWZ],
                                  ep[n, E_GUST], ep[n, E_GUST + 1], ep[n, E_GUST + 2], p)
    ep[n, E_GUST] = gx
    ep[n, E_GUST + 1] = gy
    ep[n, E_GUST + 2] = gz
    return px, py, pz


@njit(cache=True, forceinline=True, error_model="numpy")
def advance(p, flee_dirs, n, actions, mav, ep, status, seed, obs):
    """Advance episode n one step with actions[n] (N, M, n_rot + 1): rotation outputs, then the end unit.

    The end unit fires when actions[n, m, n_rot] > 0 (docs/model.md §2). Returns whether the episode ended.
    """
    M = p.team_size
    n_rot = p.n_rot
    single = p.kind != KIND_TEAM
    radius = p.target_radius_gu
    t = status[n, S_T]
    half_b = p.half_success_bonus
    for m in range(M):
        mav[n, m, F_REWARD] = 0.0
        mav[n, m, F_ENDED] = 0.0
    # --- the end unit, in MAV order; then rotate, move, energy, checks (docs/model.md §2, §5) ---
    for m in range(M):
        if mav[n, m, F_FLYING] == 0.0:
            continue
        if actions[n, m, n_rot] > 0.0:
            # the single-MAV driver decides on the distance it sensed, the team driver measures it
            d = mav[n, m, F_D_SENSED] if single else _dist(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], ep[n, 0], ep[n, 1], ep[n, 2])
            mav[n, m, F_D_END] = _dist(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], ep[n, 0], ep[n, 1], ep[n, 2])
            mav[n, m, F_STEPS] = t
            end = fire_ending(d, radius)
            _end_part(mav, n, m, status, end)
            if end == HIT:
                damaged = status[n, S_DAMAGED] != 0
                before = status[n, S_OUTCOME]
                status[n, S_OUTCOME] = hit_outcome(not single, damaged)
                if not single:
                    status[n, S_HITS] += 1
                    if damaged:
                        mav[n, m, F_REWARD] += p.success_bonus - half_b
                    else:
                        status[n, S_DAMAGED] = 1
                        status[n, S_DAMAGED_AT] = t
                        if before == FAIL:  # a hit after the damage wore off pays nothing more
                            mav[n, m, F_REWARD] += half_b
            continue
        yaw_out = actions[n, m, 0]
        pitch_out = actions[n, m, 1] if p.pitch else 0.0
        roll_out = actions[n, m, 2] if p.roll else 0.0
        if p.perturbed:  # the lag and the epoch's rotation factor (docs/model.md §14.2, §14.3)
            yaw_out, pitch_out, roll_out = _lagged(p, mav, n, m, ep[n, E_KT], yaw_out, pitch_out, roll_out)
        px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2 = fly_outputs(
            yaw_out, pitch_out, roll_out, p, mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], mav[n, m, 3], mav[n, m, 4],
            mav[n, m, 5], mav[n, m, 6], mav[n, m, 7], mav[n, m, 8], mav[n, m, 9], mav[n, m, 10], mav[n, m, 11])
        if p.perturbed:  # the epoch's speed and the wind (docs/model.md §14.3, §14.4)
            px, py, pz = _drifted(p, ep, n, seed[n], t, mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], f0, f1, f2)
        mav[n, m, 0] = px
        mav[n, m, 1] = py
        mav[n, m, 2] = pz
        mav[n, m, 3] = f0
        mav[n, m, 4] = f1
        mav[n, m, 5] = f2
        mav[n, m, 6] = u0
        mav[n, m, 7] = u1
        mav[n, m, 8] = u2
        mav[n, m, 9] = r0
        mav[n, m, 10] = r1
        mav[n, m, 11] = r2
        mav[n, m, F_ENERGY] -= 1.0
        mav[n, m, F_STEPS] = t + 1
        # a unit of energy per move, and a flying MAV moved on every step since the start
        end = move_ending(False, outside_box(px, py, pz, p), out_of_energy(t + 1, p.energy_steps))
        if end == FLYING:
            continue
        _end_part(mav, n, m, status, end)
        mav[n, m, F_D_END] = _dist(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], ep[n, 0], ep[n, 1], ep[n, 2])
    t += 1
    status[n, S_T] = t
    done = not episode_goes_on(t, p.energy_steps, status[n, S_N_FLYING], status[n, S_OUTCOME])
    if done:
        status[n, S_DONE] = 1
        for m in range(M):
            if mav[n, m, F_FLYING] != 0.0:  # still flying when a team epoch ended: its distance counts (docs/model.md §6.3)
                mav[n, m, F_D_END] = _dist(mav[n, m, 0], mav[n, m, 1], mav[n, m, 2], ep[n, 0], ep[n, 1], ep[n, 2])
                mav[n, m, F_ENDED] = 1.0
    else:
        _target_turn(p, flee_dirs, n, mav, ep, status, seed)
    # each MAV's share of <alpha> when its part ends (docs/model.md §6.3; alpha = 0 after leaving the box or energy)
    for m in range(M):
        if mav[n, m, F_ENDED] != 0.0 and counts_alpha(mav[n, m, F_ENDING]):
            mav[n, m, F_REWARD] += (mav[n, m, F_D_START] - mav[n, m, F_D_END]) / M
    _sense(p, n, mav, ep, status, seed, obs)
    return done


@njit(cache=True, forceinline=True, error_model="numpy")
def episode_fitness(p, n, mav, status):
    """Equation 1 or 2 of episode n as one epoch, computed as ``batch.score`` computes it."""
    M = p.team_size
    acc = 0.0
    for m in range(M):
        if counts_alpha(mav[n, m, F_ENDING]):
            acc += mav[n, m, F_D_START] - mav[n, m, F_D_END]
    succ = 1 if status[n, S_OUTCOME] == SUCCESS else 0
    half = 1 if status[n, S_OUTCOME] == HALF_SUCCESS else 0
    return acc / (1 * M) + p.success_bonus * succ + p.half_success_bonus * half


@njit(cache=True)
def step_envs(p, flee_dirs, actions, autoreset, pool_pos, pool_azimuth, pool_target, pool_seed, pool_next,
              mav, ep, status, seed, obs, done_out):
    """Advance N episodes one step: actions (N, M, n_rot + 1); returns how many pooled starts it used.

    With ``autoreset``, an episode that ended on the previous call starts again from the next
    pooled start (pool_pos (K, M, 3), pool_azimuth (K, M), pool_target (K, 3), pool_seed (K,),
    the next one at pool_next[0]) and ignores its action (Gymnasium's next-step autoreset).
    done_out (N,) says which episodes ended on this call; for them the single-MAV reward is the
    episode's fitness, also in ep[:, E_FITNESS].
    """
    N = actions.shape[0]
    used = 0
    for n in range(N):
        done_out[n] = False
        if status[n, S_DONE] != 0:
            if autoreset:
                k = pool_next[0]
                begin(p, flee_dirs, n, pool_pos[k], pool_azimuth[k], pool_target[k], pool_seed[k], mav, ep,
                      status, seed, obs)
                pool_next[0] = k + 1
                used += 1
            continue
        if advance(p, flee_dirs, n, actions, mav, ep, status, seed, obs):
            done_out[n] = True
            ep[n, E_FITNESS] = episode_fitness(p, n, mav, status)
            if p.kind != KIND_TEAM:
                mav[n, 0, F_REWARD] = ep[n, E_FITNESS]
    return used


@njit(cache=True)
def run_networks(g, p, obs, w, out):
    """A champion's network (docs/model.md §4.2-§4.3, ``step.network``) on B observations: the policy of an env.

    g (G,); obs (B, n_in); w (B, W) each MAV's scratch (inputs, memory, hidden, activations; zero it
    when an episode starts); out (B, n_rot + 1): tanh of the rotation units, then the end unit's
    activation clipped to [-1, 1] (its sign, which is all the env reads, is kept).
    """
    n_in = p.n_in
    n_rot = p.n_rot
    n_out = n_rot + 1
    mo, ho, ao = scratch_offsets(p, 0)
    for b in range(obs.shape[0]):
        wb = w[b]
        for i in range(n_in):
            wb[i] = obs[b, i]
        if p.feedforward:  # as the drivers write it out
            for k in range(n_out):
                acc = g[n_out * n_in + k]
                for i in range(n_in):
                    acc += g[k * n_in + i] * wb[i]
                wb[ao + k] = acc
        else:
            network(g, wb, 0, mo, ho, ao, n_in, n_rot, p.n_hidden, p.memory)
        for k in range(n_rot):
            out[b, k] = tanh(wb[ao + k])
        out[b, n_rot] = max(-1.0, min(1.0, wb[ao + n_rot]))
