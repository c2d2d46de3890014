"""The batch kernel: every (individual x epoch) episode of a generation in one compiled call.

One numba function runs all episodes to their ends (SPEC 2-6): it senses, runs the network,
rotates, moves, spends energy and checks the end conditions of each MAV of each episode, for the
static, evasive and team scenarios alike. Replays call it with recording switched on, so what the
viewer shows is what evolution measured.

Shapes use one alphabet: P individuals, E epochs, M MAVs in a team, T steps, G genes.

Frames: world Y is up; each MAV carries forward f, up u and right r = f x u (SPEC 2).
Heading azimuth a (radians) means f = (sin a, 0, cos a).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange
from numba.core import cgutils, types
from numba.extending import intrinsic

# --- integer parameters (iparams) ---
I_KIND, I_TEAM, I_NIN, I_NROT, I_NHID, I_MEM, I_DISCRETE, I_PITCH, I_ROLL = 0, 1, 2, 3, 4, 5, 6, 7, 8
I_MAX_STEPS, I_DAMAGE_STEPS, I_NCHUNKS = 9, 10, 11  # I_NCHUNKS: parallel workers
N_IPARAMS = 12
# --- float parameters (fparams) ---
F_SX, F_SY, F_SZ, F_DIAG, F_RADIUS, F_SPEED, F_MAXROT_RAD, F_COUPLING, F_DEADBAND_RAD = range(9)
F_TARGET_SPEED, F_DETECT_RADIUS, F_DETECT_PROB, F_TEAM_RADIUS, F_TAN_DEADBAND = 9, 10, 11, 12, 13
N_FPARAMS = 14

KIND_STATIC, KIND_EVASIVE, KIND_TEAM = 0, 1, 2
MEM_NONE, MEM_JORDAN, MEM_ELMAN = 0, 1, 2

# How a MAV's epoch ended (SPEC 5).
FLYING, HIT, FIRED_AWAY, LEFT_BOX, OUT_OF_ENERGY = 0, 1, 2, 3, 4
ENDING_NAMES = ("still_flying", "success", "fired_away", "left_box", "out_of_energy")
# How an episode ended (SPEC 6.3; static and evasive use FAIL and SUCCESS only).
FAIL, HALF_SUCCESS, SUCCESS = 0, 1, 2

# Recording layout, per MAV per step: position, forward, up, energy, flying, distance.
R_POS, R_FWD, R_UP, R_ENERGY, R_FLYING, R_DIST = 0, 3, 6, 9, 10, 11
N_REC_MAV = 12
# Per step for the target: centre, state (evasive: detected; team: damaged).
N_REC_TARGET = 4

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@intrinsic
def _atomic_fetch_add(typingctx, counter, index, value):
    """Atomically add ``value`` to counter[index] (an int64 array); return the old value."""
    sig = types.int64(counter, index, value)

    def codegen(context, builder, signature, args):
        arr, idx, val = args
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, arr)
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, [idx])
        return builder.atomic_rmw("add", ptr, val, "seq_cst")

    return sig, codegen


@njit(cache=True, inline="always")
def epoch_uniform(seed, step):
    """Uniform [0, 1) for ``step`` of an epoch's own target stream (splitmix64 of seed and step)."""
    z = seed + (np.uint64(step) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def sense(pos, fwd, up, right, m, target, x, iparams, fparams):
    """Write the four sensor inputs of SPEC 3 for MAV m into x[m, :4]; return its distance.

    Discrete encodings are decided from the same vectors without trigonometry (a sign and a
    dead-band test against tan(deadband)); continuous ones use atan2.
    """
    dx = target[0] - pos[m, 0]
    dy = target[1] - pos[m, 1]
    dz = target[2] - pos[m, 2]
    th2 = dx * dx + dz * dz
    d = math.sqrt(th2 + dy * dy)
    f0 = fwd[m, 0]
    f1 = fwd[m, 1]
    f2 = fwd[m, 2]
    fh2 = f0 * f0 + f2 * f2
    th = math.sqrt(th2)
    fh = math.sqrt(fh2)
    # Psi: from the horizontal projection of f to that of t; positive = target to the right
    if fh2 < 1e-24 or th2 < 1e-24:
        ps = 0.0
        pc = 1.0
    else:
        ps = f0 * dz - f2 * dx
        pc = f0 * dx + f2 * dz
    # Theta = elevation(t) - elevation(f), as sine and cosine of the difference
    ts = dy * fh - th * f1
    tc = th * fh + dy * f1
    # Phi: bank angle, positive = right wing down
    rs = -right[m, 1]
    rc = up[m, 1]
    if iparams[I_DISCRETE] != 0:
        tdb = fparams[F_TAN_DEADBAND]
        x[m, 0] = _sign_deadband(ps, pc, tdb)
        x[m, 1] = _sign_deadband(ts, tc, tdb)
        x[m, 2] = _sign_deadband(rs, rc, tdb)
        x[m, 3] = 1.0 if d <= fparams[F_RADIUS] else 0.0
    else:
        x[m, 0] = _atan2_wrapped(ps, pc) / math.pi
        x[m, 1] = _atan2_wrapped(ts, tc) / math.pi
        x[m, 2] = _atan2_wrapped(rs, rc) / math.pi
        x[m, 3] = d / fparams[F_DIAG]
    return d


@njit(cache=True, inline="always")
def _sign_deadband(s, c, tan_db):
    """sign(atan2(s, c)), 0 when abs(atan2(s, c)) <= deadband (tan_db = tan(deadband) < inf)."""
    if c > 0.0 and abs(s) <= tan_db * c:
        return 0.0
    if s > 0.0:
        return 1.0
    if s < 0.0:
        return -1.0
    # s == 0 and c < 0: the angle is 180 degrees, which the (-180, 180] convention makes positive
    return 1.0 if c < 0.0 else 0.0


@njit(cache=True, inline="always")
def _atan2_wrapped(s, c):
    """atan2 in (-pi, pi]."""
    a = math.atan2(s, c)
    return math.pi if a <= -math.pi else a


@njit(cache=True)
def network(g, x, mem, h, a, m, iparams):
    """SPEC 4.2-4.3 for MAV m: fill a[m] (n_out,) with activations, update mem[m] in place.

    g (G,) genome; x (M, n_in) inputs; mem (M, n_mem) memory; h (M, H) hidden scratch.
    Rotation outputs are tanh(a[:n_rot]); the end unit fires when a[n_rot] > 0.
    """
    n_in = iparams[I_NIN]
    n_rot = iparams[I_NROT]
    n_out = n_rot + 1
    H = iparams[I_NHID]
    kind = iparams[I_MEM]
    if H > 0:
        n_mem = H if kind == MEM_ELMAN else 0
        cols = n_in + n_mem
        b1 = H * cols
        w2 = b1 + H
        b2 = w2 + n_out * H
        for j in range(H):
            s = g[b1 + j]
            row = j * cols
            for i in range(n_in):
                s += g[row + i] * x[m, i]
            for i in range(n_mem):
                s += g[row + n_in + i] * mem[m, i]
            h[m, j] = math.tanh(s)
        if kind == MEM_ELMAN:
            for j in range(H):
                mem[m, j] = h[m, j]
        for k in range(n_out):
            s = g[b2 + k]
            row = w2 + k * H
            for j in range(H):
                s += g[row + j] * h[m, j]
            a[m, k] = s
    else:
        n_mem = n_rot if kind == MEM_JORDAN else 0
        cols = n_in + n_mem
        b = n_out * cols
        for k in range(n_out):
            s = g[b + k]
            row = k * cols
            for i in range(n_in):
                s += g[row + i] * x[m, i]
            for i in range(n_mem):
                s += g[row + n_in + i] * mem[m, i]
            a[m, k] = s
        if kind == MEM_JORDAN:
            for k in range(n_rot):
                mem[m, k] = math.tanh(a[m, k])


@njit(cache=True)
def rotate(fwd, up, right, m, yaw, pitch, roll):
    """MAV m: yaw about u, then pitch about the new r, then roll about the new f (SPEC 2); re-orthonormalise.

    Positive yaw turns the nose right, positive pitch raises it, positive roll lowers the right wing.
    """
    if yaw != 0.0:
        c = math.cos(yaw)
        s = math.sin(yaw)
        for i in range(3):
            f = fwd[m, i]
            r = right[m, i]
            fwd[m, i] = c * f + s * r
            right[m, i] = c * r - s * f
    if pitch != 0.0:
        c = math.cos(pitch)
        s = math.sin(pitch)
        for i in range(3):
            f = fwd[m, i]
            u = up[m, i]
            fwd[m, i] = c * f + s * u
            up[m, i] = c * u - s * f
    if roll != 0.0:
        c = math.cos(roll)
        s = math.sin(roll)
        for i in range(3):
            r = right[m, i]
            u = up[m, i]
            right[m, i] = c * r - s * u
            up[m, i] = c * u + s * r
    # Gram-Schmidt keeps 15,000 steps free of drift (SPEC 2)
    n = math.sqrt(fwd[m, 0] * fwd[m, 0] + fwd[m, 1] * fwd[m, 1] + fwd[m, 2] * fwd[m, 2])
    for i in range(3):
        fwd[m, i] /= n
    dot = up[m, 0] * fwd[m, 0] + up[m, 1] * fwd[m, 1] + up[m, 2] * fwd[m, 2]
    for i in range(3):
        up[m, i] -= dot * fwd[m, i]
    n = math.sqrt(up[m, 0] * up[m, 0] + up[m, 1] * up[m, 1] + up[m, 2] * up[m, 2])
    for i in range(3):
        up[m, i] /= n
    right[m, 0] = fwd[m, 1] * up[m, 2] - fwd[m, 2] * up[m, 1]
    right[m, 1] = fwd[m, 2] * up[m, 0] - fwd[m, 0] * up[m, 2]
    right[m, 2] = fwd[m, 0] * up[m, 1] - fwd[m, 1] * up[m, 0]


@njit(cache=True, inline="always")
def _outside(p, m, fparams):
    return (p[m, 0] < 0.0 or p[m, 0] > fparams[F_SX] or p[m, 1] < 0.0 or p[m, 1] > fparams[F_SY]
            or p[m, 2] < 0.0 or p[m, 2] > fparams[F_SZ])


@njit(cache=True, inline="always")
def _dist(p, m, b):
    """Distance from p[m] (a row of an (M, 3) array) to the point b (3,)."""
    dx = p[m, 0] - b[0]
    dy = p[m, 1] - b[1]
    dz = p[m, 2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True)
def flee(target, pos, m, flee_dirs, fparams):
    """Move the target by its speed to the candidate farthest from MAV m (SPEC 6.2, step 1).

    flee_dirs (K, 3) unit directions; candidates outside the box are skipped; none left: stay.
    """
    ts = fparams[F_TARGET_SPEED]
    best = -1.0
    bx = target[0]
    by = target[1]
    bz = target[2]
    for k in range(flee_dirs.shape[0]):
        cx = target[0] + ts * flee_dirs[k, 0]
        cy = target[1] + ts * flee_dirs[k, 1]
        cz = target[2] + ts * flee_dirs[k, 2]
        if cx < 0.0 or cx > fparams[F_SX] or cy < 0.0 or cy > fparams[F_SY] or cz < 0.0 or cz > fparams[F_SZ]:
            continue
        dx = cx - pos[m, 0]
        dy = cy - pos[m, 1]
        dz = cz - pos[m, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 > best:
            best = d2
            bx = cx
            by = cy
            bz = cz
    target[0] = bx
    target[1] = by
    target[2] = bz


@njit(cache=True)
def run_episode(g, iparams, fparams, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                ending, d_start, d_end, steps, record, rec_mav, rec_net, rec_target,
                pos, fwd, up, right, energy, flying, mem, x, h, a, target):
    """Run one episode (one genome, one epoch, M MAVs) to its end; return (outcome, length, hits).

    Per-MAV results go to ending, d_start, d_end, steps (M,). With ``record``, rec_mav
    (M, T+1, N_REC_MAV), rec_net (M, T+1, n_in + n_out) and rec_target (T+1, N_REC_TARGET) receive
    the state at the start of each step (row t; the network's inputs and outputs of that step)
    and after the last one. pos ... target are scratch arrays (M, .) reused across episodes.
    """
    kind = iparams[I_KIND]
    M = iparams[I_TEAM]
    n_in = iparams[I_NIN]
    n_rot = iparams[I_NROT]
    has_pitch = iparams[I_PITCH] != 0
    has_roll = iparams[I_ROLL] != 0
    max_steps = iparams[I_MAX_STEPS]
    maxrot = fparams[F_MAXROT_RAD]
    coupling = fparams[F_COUPLING]
    speed = fparams[F_SPEED]
    radius = fparams[F_RADIUS]
    for i in range(3):
        target[i] = target_pos0[i]
    for m in range(M):
        az = mav_azimuth0[m]
        for i in range(3):
            pos[m, i] = mav_pos0[m, i]
        fwd[m, 0] = math.sin(az)
        fwd[m, 1] = 0.0
        fwd[m, 2] = math.cos(az)
        up[m, 0] = 0.0
        up[m, 1] = 1.0
        up[m, 2] = 0.0
        right[m, 0] = -fwd[m, 2]
        right[m, 1] = 0.0
        right[m, 2] = fwd[m, 0]
        energy[m] = max_steps
        flying[m] = True
        for i in range(mem.shape[1]):
            mem[m, i] = 0.0  # memory starts at 0 every epoch (SPEC 4.3)
        ending[m] = FLYING
        d_start[m] = _dist(pos, m, target)
        d_end[m] = d_start[m]
        steps[m] = 0
    detected = False
    damaged = False
    damaged_at = 0
    hits = 0
    outcome = FAIL
    n_flying = M
    t = 0
    while t < max_steps and n_flying > 0 and outcome != SUCCESS:
        # --- the target's turn (SPEC 6.2 / 6.3), before the MAVs ---
        if kind == KIND_EVASIVE:
            if detected:
                flee(target, pos, 0, flee_dirs, fparams)
            if _dist(pos, 0, target) > fparams[F_DETECT_RADIUS]:
                detected = False
            elif not detected:
                detected = epoch_uniform(target_seed, t) < fparams[F_DETECT_PROB]
        elif kind == KIND_TEAM:
            if damaged and t - damaged_at >= iparams[I_DAMAGE_STEPS]:
                damaged = False
        if record:
            _record_target(rec_target, t, target, detected or damaged)
        # --- 1. sense and 2. think, all MAVs on the state at the start of the step ---
        for m in range(M):
            if not flying[m]:
                continue
            d = sense(pos, fwd, up, right, m, target, x, iparams, fparams)
            if kind == KIND_TEAM:
                x[m, 4] = 1.0 if damaged else 0.0
                near = 0.0
                for q in range(M):
                    if q != m and flying[q]:
                        ddx = pos[m, 0] - pos[q, 0]
                        ddy = pos[m, 1] - pos[q, 1]
                        ddz = pos[m, 2] - pos[q, 2]
                        if math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz) <= fparams[F_TEAM_RADIUS]:
                            near = 1.0
                            break
                x[m, 5] = near
            network(g, x, mem, h, a, m, iparams)
            if record:
                _record_mav(rec_mav, rec_net, m, t, pos, fwd, up, energy[m], True, d, x, a, n_in, n_rot)
        # --- the end unit, in MAV order; then 3. rotate, 4. move, 5. energy, 6. checks (SPEC 2, 5) ---
        for m in range(M):
            if not flying[m]:
                continue
            if a[m, n_rot] > 0.0:
                d = _dist(pos, m, target)
                d_end[m] = d
                flying[m] = False
                n_flying -= 1
                steps[m] = t
                if d <= radius:
                    ending[m] = HIT
                    if kind == KIND_TEAM:
                        hits += 1
                        if damaged:
                            outcome = SUCCESS
                        else:
                            damaged = True
                            damaged_at = t
                            outcome = HALF_SUCCESS
                    else:
                        outcome = SUCCESS
                else:
                    ending[m] = FIRED_AWAY
                continue
            yaw = math.tanh(a[m, 0]) * maxrot
            pitch = 0.0
            roll = 0.0
            if has_pitch:
                pitch = math.tanh(a[m, 1]) * maxrot
            if has_roll:
                roll = math.tanh(a[m, 2]) * maxrot + coupling * yaw
            rotate(fwd, up, right, m, yaw, pitch, roll)
            for i in range(3):
                pos[m, i] += speed * fwd[m, i]
            energy[m] -= 1
            steps[m] = t + 1
            if _outside(pos, m, fparams):
                ending[m] = LEFT_BOX
            elif energy[m] <= 0:
                ending[m] = OUT_OF_ENERGY
            else:
                continue
            flying[m] = False
            n_flying -= 1
            d_end[m] = _dist(pos, m, target)
        t += 1
    # MAVs still flying when a team epoch ended: their current distance counts (SPEC 6.3)
    for m in range(M):
        if flying[m]:
            d_end[m] = _dist(pos, m, target)
    if record:
        _record_target(rec_target, t, target, detected or damaged)
        for m in range(M):
            _record_mav(rec_mav, rec_net, m, t, pos, fwd, up, energy[m], flying[m],
                        _dist(pos, m, target), x, a, n_in, n_rot)
            if not flying[m]:
                rec_net[m, t, :] = 0.0
    return outcome, t, hits


@njit(cache=True)
def _record_target(rec_target, t, target, state):
    for i in range(3):
        rec_target[t, i] = target[i]
    rec_target[t, 3] = 1.0 if state else 0.0


@njit(cache=True)
def _record_mav(rec_mav, rec_net, m, t, pos, fwd, up, e, alive, d, x, a, n_in, n_rot):
    for i in range(3):
        rec_mav[m, t, R_POS + i] = pos[m, i]
        rec_mav[m, t, R_FWD + i] = fwd[m, i]
        rec_mav[m, t, R_UP + i] = up[m, i]
    rec_mav[m, t, R_ENERGY] = e
    rec_mav[m, t, R_FLYING] = 1.0 if alive else 0.0
    rec_mav[m, t, R_DIST] = d
    for i in range(n_in):
        rec_net[m, t, i] = x[m, i]
    for k in range(n_rot):
        rec_net[m, t, n_in + k] = math.tanh(a[m, k])
    rec_net[m, t, n_in + n_rot] = 1.0 if a[m, n_rot] > 0.0 else 0.0


@njit(cache=True, parallel=True)
def run_batch(genomes, iparams, fparams, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed,
              out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits,
              record, rec_mav, rec_net, rec_target):
    """Run every (individual, epoch) episode to its end.

    genomes (P, G); mav_pos0 (E, M, 3); mav_azimuth0 (E, M) radians; target_pos0 (E, 3);
    target_seed (E,) uint64. Outputs: out_ending, out_d_start, out_d_end, out_steps (P, E, M);
    out_outcome, out_length, out_hits (P, E). With ``record``: rec_mav (P*E, M, T+1, N_REC_MAV),
    rec_net (P*E, M, T+1, n_in + n_out), rec_target (P*E, T+1, N_REC_TARGET), else empty.

    Scheduling is dynamic: iparams[I_NCHUNKS] workers take the next episode from a shared atomic
    counter, so long and short episodes (evolved controllers fly thousands of steps, half of random
    ones fire at once) balance across threads. Each episode writes only its own slots, so the
    results do not depend on the thread count.
    """
    P = genomes.shape[0]
    E = mav_pos0.shape[0]
    M = iparams[I_TEAM]
    n_in = iparams[I_NIN]
    n_out = iparams[I_NROT] + 1
    H = max(iparams[I_NHID], 1)
    n_mem = max(iparams[I_NHID], iparams[I_NROT])
    n_ep = P * E
    n_workers = min(iparams[I_NCHUNKS], n_ep)
    counter = np.zeros(1, dtype=np.int64)
    for _w in prange(n_workers):
        pos = np.empty((M, 3))
        fwd = np.empty((M, 3))
        up = np.empty((M, 3))
        right = np.empty((M, 3))
        energy = np.empty(M, dtype=np.int64)
        flying = np.empty(M, dtype=np.bool_)
        mem = np.zeros((M, n_mem))
        x = np.zeros((M, n_in))
        h = np.zeros((M, H))
        a = np.zeros((M, n_out))
        target = np.empty(3)
        while True:
            k = _atomic_fetch_add(counter, 0, 1)
            if k >= n_ep:
                break
            p = k // E
            e = k % E
            r = k if record else 0
            outcome, length, hits = run_episode(
                genomes[p], iparams, fparams, flee_dirs, mav_pos0[e], mav_azimuth0[e], target_pos0[e],
                target_seed[e], out_ending[p, e], out_d_start[p, e], out_d_end[p, e], out_steps[p, e],
                record, rec_mav[r], rec_net[r], rec_target[r],
                pos, fwd, up, right, energy, flying, mem, x, h, a, target)
            out_outcome[p, e] = outcome
            out_length[p, e] = length
            out_hits[p, e] = hits
