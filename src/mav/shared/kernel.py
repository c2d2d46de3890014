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
from llvmlite import ir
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
F_SUCCESS_BONUS, F_HALF_BONUS = 14, 15
N_FPARAMS = 16

KIND_STATIC, KIND_EVASIVE, KIND_TEAM = 0, 1, 2
_PAD = 32  # float64 slots between per-thread scratch arrays (256 bytes)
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


@intrinsic
def _sincos(typingctx, x):
    """(sin x, cos x) in one call of libm's sincos, as gcc -O3 emits for C code."""
    sig = types.UniTuple(types.float64, 2)(types.float64)

    def codegen(context, builder, signature, args):
        dbl = ir.DoubleType()
        fnty = ir.FunctionType(ir.VoidType(), [dbl, dbl.as_pointer(), dbl.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "sincos")
        s = cgutils.alloca_once(builder, dbl)
        c = cgutils.alloca_once(builder, dbl)
        builder.call(fn, [args[0], s, c])
        return context.make_tuple(builder, signature.return_type, [builder.load(s), builder.load(c)])

    return sig, codegen


@njit(cache=True, inline="always")
def epoch_uniform(seed, step):
    """Uniform [0, 1) for ``step`` of an epoch's own target stream (splitmix64 of seed and step)."""
    z = seed + (np.uint64(step) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def sense_scalar(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete, tan_db, radius, diag):
    """The four sensor inputs of SPEC 3 and the distance: (x0, x1, x2, x3, d).

    Discrete encodings are decided from the same vectors without trigonometry (a sign and a
    dead-band test against tan(deadband)); continuous ones use atan2.
    """
    dx = tx - px
    dy = ty - py
    dz = tz - pz
    th2 = dx * dx + dz * dz
    d = math.sqrt(th2 + dy * dy)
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
    rs = -r1
    rc = u1
    if discrete:
        return (_sign_deadband(ps, pc, tan_db), _sign_deadband(ts, tc, tan_db), _sign_deadband(rs, rc, tan_db),
                1.0 if d <= radius else 0.0, d)
    return (_atan2_wrapped(ps, pc) / math.pi, _atan2_wrapped(ts, tc) / math.pi, _atan2_wrapped(rs, rc) / math.pi,
            d / diag, d)


@njit(cache=True)
def sense(pos, fwd, up, right, m, target, x, iparams, fparams):
    """Array form of ``sense_scalar`` for MAV m: inputs into x[m, :4]; returns the distance."""
    x0, x1, x2, x3, d = sense_scalar(pos[m, 0], pos[m, 1], pos[m, 2], fwd[m, 0], fwd[m, 1], fwd[m, 2],
                                     right[m, 1], up[m, 1], target[0], target[1], target[2],
                                     iparams[I_DISCRETE] != 0, fparams[F_TAN_DEADBAND], fparams[F_RADIUS],
                                     fparams[F_DIAG])
    x[m, 0] = x0
    x[m, 1] = x1
    x[m, 2] = x2
    x[m, 3] = x3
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


@njit(cache=True, inline="always")
def network(g, w, xo, mo, ho, ao, n_in, n_rot, H, kind):
    """SPEC 4.2-4.3 for one MAV: fill a[ao:ao + n_out] with activations, update memory in place.

    g (G,) genome; w one flat scratch array holding this MAV's inputs, memory, hidden units and
    activations at offsets xo, mo, ho, ao (one array: fewer reference counts per call). Rotation outputs are
    tanh(a[:n_rot]); the end unit fires when a[n_rot] > 0. ``kind``: MEM_NONE/JORDAN/ELMAN.
    """
    n_out = n_rot + 1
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
                s += g[row + i] * w[xo + i]
            for i in range(n_mem):
                s += g[row + n_in + i] * w[mo + i]
            w[ho + j] = math.tanh(s)
        if kind == MEM_ELMAN:
            for j in range(H):
                w[mo + j] = w[ho + j]
        for k in range(n_out):
            s = g[b2 + k]
            row = w2 + k * H
            for j in range(H):
                s += g[row + j] * w[ho + j]
            w[ao + k] = s
    else:
        n_mem = n_rot if kind == MEM_JORDAN else 0
        cols = n_in + n_mem
        b = n_out * cols
        for k in range(n_out):
            s = g[b + k]
            row = k * cols
            for i in range(n_in):
                s += g[row + i] * w[xo + i]
            for i in range(n_mem):
                s += g[row + n_in + i] * w[mo + i]
            w[ao + k] = s
        if kind == MEM_JORDAN:
            for k in range(n_rot):
                w[mo + k] = math.tanh(w[ao + k])


@njit(cache=True, inline="always")
def rotate_scalar(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll):
    """Yaw about u, then pitch about the new r, then roll about the new f (SPEC 2); re-orthonormalise.

    Positive yaw turns the nose right, positive pitch raises it, positive roll lowers the right
    wing. Returns the new (f, u, r) as nine scalars.
    """
    if yaw != 0.0:
        s, c = _sincos(yaw)
        f0, f1, f2, r0, r1, r2 = c * f0 + s * r0, c * f1 + s * r1, c * f2 + s * r2, c * r0 - s * f0, c * r1 - s * f1, c * r2 - s * f2
    if pitch != 0.0:
        s, c = _sincos(pitch)
        f0, f1, f2, u0, u1, u2 = c * f0 + s * u0, c * f1 + s * u1, c * f2 + s * u2, c * u0 - s * f0, c * u1 - s * f1, c * u2 - s * f2
    if roll != 0.0:
        s, c = _sincos(roll)
        r0, r1, r2, u0, u1, u2 = c * r0 - s * u0, c * r1 - s * u1, c * r2 - s * u2, c * u0 + s * r0, c * u1 + s * r1, c * u2 + s * r2
    # Gram-Schmidt keeps 15,000 steps free of drift (SPEC 2)
    n = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    f0 /= n
    f1 /= n
    f2 /= n
    dot = u0 * f0 + u1 * f1 + u2 * f2
    u0 -= dot * f0
    u1 -= dot * f1
    u2 -= dot * f2
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0 /= n
    u1 /= n
    u2 /= n
    return f0, f1, f2, u0, u1, u2, f1 * u2 - f2 * u1, f2 * u0 - f0 * u2, f0 * u1 - f1 * u0


@njit(cache=True)
def rotate(fwd, up, right, m, yaw, pitch, roll):
    """Array form of ``rotate_scalar`` for MAV m (rows of (M, 3) arrays), in place."""
    (fwd[m, 0], fwd[m, 1], fwd[m, 2], up[m, 0], up[m, 1], up[m, 2], right[m, 0], right[m, 1],
     right[m, 2]) = rotate_scalar(fwd[m, 0], fwd[m, 1], fwd[m, 2], up[m, 0], up[m, 1], up[m, 2],
                                  right[m, 0], right[m, 1], right[m, 2], yaw, pitch, roll)


@njit(cache=True, inline="always")
def _dist(p, m, b):
    """Distance from p[m] (a row of an (M, 3) array) to the point b (3,)."""
    dx = p[m, 0] - b[0]
    dy = p[m, 1] - b[1]
    dz = p[m, 2] - b[2]
    return math.sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, inline="always")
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
                state, energy, flying, w, target):
    """Run one episode (one genome, one epoch, M MAVs) to its end; return (outcome, length, hits).

    Per-MAV results go to ending, d_start, d_end, steps (M,). With ``record``, rec_mav
    (M, T+1, N_REC_MAV), rec_net (M, T+1, n_in + n_out) and rec_target (T+1, N_REC_TARGET) receive
    the state at the start of each step (row t; the network's inputs and outputs of that step)
    and after the last one. Scratch, reused across episodes: state (M, 12) = position, forward,
    up, right; energy, flying (M,); w (M * W) the networks' inputs, memory, hidden units and
    activations (W values per MAV, see ``run_batch``); target (3,).
    Each MAV's update works on local scalars, read from ``state`` and written back once.
    """
    kind = iparams[I_KIND]
    M = iparams[I_TEAM]
    n_in = iparams[I_NIN]
    n_rot = iparams[I_NROT]
    n_out = n_rot + 1
    H = iparams[I_NHID]
    mem_kind = iparams[I_MEM]
    n_mem = max(H, n_rot)
    n_h = max(H, 1)
    W = n_in + n_mem + n_h + n_out
    feedforward = H == 0 and mem_kind == MEM_NONE
    b_out = n_out * n_in  # where the biases start, for the feedforward case (SPEC 4.4)
    has_pitch = iparams[I_PITCH] != 0
    has_roll = iparams[I_ROLL] != 0
    discrete = iparams[I_DISCRETE] != 0
    max_steps = iparams[I_MAX_STEPS]
    damage_steps = iparams[I_DAMAGE_STEPS]
    maxrot = fparams[F_MAXROT_RAD]
    coupling = fparams[F_COUPLING]
    speed = fparams[F_SPEED]
    radius = fparams[F_RADIUS]
    diag = fparams[F_DIAG]
    tan_db = fparams[F_TAN_DEADBAND]
    sx = fparams[F_SX]
    sy = fparams[F_SY]
    sz = fparams[F_SZ]
    team_r = fparams[F_TEAM_RADIUS]
    for i in range(3):
        target[i] = target_pos0[i]
    for m in range(M):
        az = mav_azimuth0[m]
        for i in range(3):
            state[m, i] = mav_pos0[m, i]
        state[m, 3] = math.sin(az)
        state[m, 4] = 0.0
        state[m, 5] = math.cos(az)
        state[m, 6] = 0.0
        state[m, 7] = 1.0
        state[m, 8] = 0.0
        state[m, 9] = -state[m, 5]  # right = f x up
        state[m, 10] = 0.0
        state[m, 11] = state[m, 3]
        energy[m] = max_steps
        flying[m] = True
        ending[m] = FLYING
        d_start[m] = _dist(state, m, target)
        d_end[m] = d_start[m]
        steps[m] = 0
    for i in range(w.shape[0]):
        w[i] = 0.0  # memory starts at 0 every epoch (SPEC 4.3)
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
                flee(target, state, 0, flee_dirs, fparams)
            if _dist(state, 0, target) > fparams[F_DETECT_RADIUS]:
                detected = False
            elif not detected:
                detected = epoch_uniform(target_seed, t) < fparams[F_DETECT_PROB]
        elif kind == KIND_TEAM:
            if damaged and t - damaged_at >= damage_steps:
                damaged = False
        if record:
            _record_target(rec_target, t, target, detected or damaged)
        tx = target[0]
        ty = target[1]
        tz = target[2]
        # --- 1. sense and 2. think, all MAVs on the state at the start of the step ---
        for m in range(M):
            if not flying[m]:
                continue
            xo = m * W
            ao = xo + n_in + n_mem + n_h
            x0, x1, x2, x3, d = sense_scalar(state[m, 0], state[m, 1], state[m, 2], state[m, 3], state[m, 4],
                                             state[m, 5], state[m, 10], state[m, 7], tx, ty, tz,
                                             discrete, tan_db, radius, diag)
            w[xo] = x0
            w[xo + 1] = x1
            w[xo + 2] = x2
            w[xo + 3] = x3
            if kind == KIND_TEAM:
                w[xo + 4] = 1.0 if damaged else 0.0
                near = 0.0
                for q in range(M):
                    if q != m and flying[q]:
                        ddx = state[m, 0] - state[q, 0]
                        ddy = state[m, 1] - state[q, 1]
                        ddz = state[m, 2] - state[q, 2]
                        if math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz) <= team_r:
                            near = 1.0
                            break
                w[xo + 5] = near
            if feedforward:  # inline: a call with array arguments costs reference counting per step
                for k in range(n_out):
                    acc = g[b_out + k]
                    for i in range(n_in):
                        acc += g[k * n_in + i] * w[xo + i]
                    w[ao + k] = acc
            else:
                network(g, w, xo, xo + n_in, xo + n_in + n_mem, ao, n_in, n_rot, H, mem_kind)
            if record:
                _record_mav(rec_mav, rec_net, m, t, state, energy[m], True, d, w, xo, ao, n_in, n_rot)
        # --- the end unit, in MAV order; then 3. rotate, 4. move, 5. energy, 6. checks (SPEC 2, 5) ---
        for m in range(M):
            if not flying[m]:
                continue
            ao = m * W + n_in + n_mem + n_h
            if w[ao + n_rot] > 0.0:
                d = _dist(state, m, target)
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
            yaw = math.tanh(w[ao]) * maxrot
            pitch = 0.0
            roll = 0.0
            if has_pitch:
                pitch = math.tanh(w[ao + 1]) * maxrot
            if has_roll:
                roll = math.tanh(w[ao + 2]) * maxrot + coupling * yaw
            f0, f1, f2, u0, u1, u2, r0, r1, r2 = rotate_scalar(
                state[m, 3], state[m, 4], state[m, 5], state[m, 6], state[m, 7], state[m, 8],
                state[m, 9], state[m, 10], state[m, 11], yaw, pitch, roll)
            px = state[m, 0] + speed * f0
            py = state[m, 1] + speed * f1
            pz = state[m, 2] + speed * f2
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
            steps[m] = t + 1
            if px < 0.0 or px > sx or py < 0.0 or py > sy or pz < 0.0 or pz > sz:
                ending[m] = LEFT_BOX
            elif energy[m] <= 0:
                ending[m] = OUT_OF_ENERGY
            else:
                continue
            flying[m] = False
            n_flying -= 1
            d_end[m] = _dist(state, m, target)
        t += 1
    # MAVs still flying when a team epoch ended: their current distance counts (SPEC 6.3)
    for m in range(M):
        if flying[m]:
            d_end[m] = _dist(state, m, target)
    if record:
        _record_target(rec_target, t, target, detected or damaged)
        for m in range(M):
            _record_mav(rec_mav, rec_net, m, t, state, energy[m], flying[m], _dist(state, m, target),
                        w, m * W, m * W + n_in + n_mem + n_h, n_in, n_rot)
            if not flying[m]:
                rec_net[m, t, :] = 0.0
    return outcome, t, hits


@njit(cache=True)
def run_single_episode(g, iparams, fparams, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed,
                       ending, d_start, d_end, steps, record, rec_mav, rec_net, rec_target,
                       state, w, target):
    """``run_episode`` for one MAV (static and evasive scenarios), with the MAV's state in locals.

    The same steps in the same order as ``run_episode`` (which the team scenario uses), without
    the bookkeeping a team needs; tests hold both to the readable reference.
    """
    kind = iparams[I_KIND]
    n_in = iparams[I_NIN]
    n_rot = iparams[I_NROT]
    n_out = n_rot + 1
    H = iparams[I_NHID]
    mem_kind = iparams[I_MEM]
    feedforward = H == 0 and mem_kind == MEM_NONE
    b_out = n_out * n_in  # where the biases start, for the feedforward case (SPEC 4.4)
    n_mem = max(H, n_rot)
    mo = n_in  # offsets in w: inputs, memory, hidden units, activations
    ho = mo + n_mem
    ao = ho + max(H, 1)
    has_pitch = iparams[I_PITCH] != 0
    has_roll = iparams[I_ROLL] != 0
    discrete = iparams[I_DISCRETE] != 0
    max_steps = iparams[I_MAX_STEPS]
    maxrot = fparams[F_MAXROT_RAD]
    coupling = fparams[F_COUPLING]
    speed = fparams[F_SPEED]
    radius = fparams[F_RADIUS]
    diag = fparams[F_DIAG]
    tan_db = fparams[F_TAN_DEADBAND]
    sx = fparams[F_SX]
    sy = fparams[F_SY]
    sz = fparams[F_SZ]
    tx = target_pos0[0]
    ty = target_pos0[1]
    tz = target_pos0[2]
    px = mav_pos0[0, 0]
    py = mav_pos0[0, 1]
    pz = mav_pos0[0, 2]
    az = mav_azimuth0[0]
    f0 = math.sin(az)
    f1 = 0.0
    f2 = math.cos(az)
    u0 = 0.0
    u1 = 1.0
    u2 = 0.0
    r0 = -f2  # right = f x up
    r1 = 0.0
    r2 = f0
    for i in range(w.shape[0]):
        w[i] = 0.0  # memory starts at 0 every epoch (SPEC 4.3)
    d0 = math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2)
    d_start[0] = d0
    end = FLYING
    outcome = FAIL
    detected = False
    t = 0
    n_moves = 0
    d = d0
    while t < max_steps:
        if kind == KIND_EVASIVE:  # the target's turn, before the MAV (SPEC 6.2)
            if detected:
                state[0, 0] = px
                state[0, 1] = py
                state[0, 2] = pz
                target[0] = tx
                target[1] = ty
                target[2] = tz
                flee(target, state, 0, flee_dirs, fparams)
                tx = target[0]
                ty = target[1]
                tz = target[2]
            if math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2) > fparams[F_DETECT_RADIUS]:
                detected = False
            elif not detected:
                detected = epoch_uniform(target_seed, t) < fparams[F_DETECT_PROB]
        x0, x1, x2, x3, d = sense_scalar(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete, tan_db, radius, diag)
        w[0] = x0
        w[1] = x1
        w[2] = x2
        w[3] = x3
        if feedforward:  # inline: a call with array arguments costs reference counting per step
            for k in range(n_out):
                acc = g[b_out + k]
                for i in range(n_in):
                    acc += g[k * n_in + i] * w[i]
                w[ao + k] = acc
        else:
            network(g, w, 0, mo, ho, ao, n_in, n_rot, H, mem_kind)
        if record:
            _record_single(rec_mav, rec_net, rec_target, t, px, py, pz, f0, f1, f2, u0, u1, u2,
                           max_steps - t, True, d, w, ao, n_in, n_rot, tx, ty, tz, detected)
        if w[ao + n_rot] > 0.0:  # the end unit: the epoch ends here, without moving (SPEC 2)
            end = HIT if d <= radius else FIRED_AWAY
            if end == HIT:
                outcome = SUCCESS
            n_moves = t
            t += 1
            break
        yaw = math.tanh(w[ao]) * maxrot
        pitch = 0.0
        roll = 0.0
        if has_pitch:
            pitch = math.tanh(w[ao + 1]) * maxrot
        if has_roll:
            roll = math.tanh(w[ao + 2]) * maxrot + coupling * yaw
        f0, f1, f2, u0, u1, u2, r0, r1, r2 = rotate_scalar(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll)
        px += speed * f0
        py += speed * f1
        pz += speed * f2
        t += 1
        n_moves = t
        if px < 0.0 or px > sx or py < 0.0 or py > sy or pz < 0.0 or pz > sz:
            end = LEFT_BOX
            break
        if t >= max_steps:  # energy spent: one unit per step
            end = OUT_OF_ENERGY
            break
    d_end[0] = math.sqrt((px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2)
    ending[0] = end
    steps[0] = n_moves
    if record:
        _record_single(rec_mav, rec_net, rec_target, t, px, py, pz, f0, f1, f2, u0, u1, u2,
                       max_steps - n_moves, False, d_end[0], w, ao, n_in, n_rot, tx, ty, tz, detected)
        rec_net[0, t, :] = 0.0
    return outcome, t, 0


@njit(cache=True)
def _record_single(rec_mav, rec_net, rec_target, t, px, py, pz, f0, f1, f2, u0, u1, u2, e, alive, d,
                   w, ao, n_in, n_rot, tx, ty, tz, detected):
    rec_mav[0, t, R_POS] = px
    rec_mav[0, t, R_POS + 1] = py
    rec_mav[0, t, R_POS + 2] = pz
    rec_mav[0, t, R_FWD] = f0
    rec_mav[0, t, R_FWD + 1] = f1
    rec_mav[0, t, R_FWD + 2] = f2
    rec_mav[0, t, R_UP] = u0
    rec_mav[0, t, R_UP + 1] = u1
    rec_mav[0, t, R_UP + 2] = u2
    rec_mav[0, t, R_ENERGY] = e
    rec_mav[0, t, R_FLYING] = 1.0 if alive else 0.0
    rec_mav[0, t, R_DIST] = d
    for i in range(n_in):
        rec_net[0, t, i] = w[i]
    for k in range(n_rot):
        rec_net[0, t, n_in + k] = math.tanh(w[ao + k])
    rec_net[0, t, n_in + n_rot] = 1.0 if w[ao + n_rot] > 0.0 else 0.0
    rec_target[t, 0] = tx
    rec_target[t, 1] = ty
    rec_target[t, 2] = tz
    rec_target[t, 3] = 1.0 if detected else 0.0


@njit(cache=True, inline="always")
def _record_target(rec_target, t, target, state):
    for i in range(3):
        rec_target[t, i] = target[i]
    rec_target[t, 3] = 1.0 if state else 0.0


@njit(cache=True, inline="always")
def _record_mav(rec_mav, rec_net, m, t, state, e, alive, d, w, xo, ao, n_in, n_rot):
    for i in range(9):  # position, forward, up
        rec_mav[m, t, R_POS + i] = state[m, i]
    rec_mav[m, t, R_ENERGY] = e
    rec_mav[m, t, R_FLYING] = 1.0 if alive else 0.0
    rec_mav[m, t, R_DIST] = d
    for i in range(n_in):
        rec_net[m, t, i] = w[xo + i]
    for k in range(n_rot):
        rec_net[m, t, n_in + k] = math.tanh(w[ao + k])
    rec_net[m, t, n_in + n_rot] = 1.0 if w[ao + n_rot] > 0.0 else 0.0


@njit(cache=True, parallel=True)
def run_batch(genomes, iparams, fparams, flee_dirs, mav_pos0, mav_azimuth0, target_pos0, target_seed,
              out_ending, out_d_start, out_d_end, out_steps, out_outcome, out_length, out_hits,
              out_fitness, out_successes, out_half, out_best, record, rec_mav, rec_net, rec_target):
    """Run every (individual, epoch) episode to its end, then score every individual.

    genomes (P, G); mav_pos0 (E, M, 3); mav_azimuth0 (E, M) radians; target_pos0 (E, 3);
    target_seed (E,) uint64. Outputs: out_ending, out_d_start, out_d_end, out_steps (P, E, M);
    out_outcome, out_length, out_hits (P, E); out_fitness (equation 1 or 2), out_successes and
    out_half (successful and half-successful epochs) (P,); out_best (1,) the index of the best
    individual (NaN the worst, ties the lower index). With ``record``: rec_mav (P*E, M, T+1, N_REC_MAV),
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
    n_h = max(iparams[I_NHID], 1)
    n_mem = max(iparams[I_NHID], iparams[I_NROT])
    n_ep = P * E
    n_workers = min(iparams[I_NCHUNKS], n_ep)
    counter = np.zeros(1, dtype=np.int64)
    for _w in prange(n_workers):
        # Per-worker scratch, written every step, in one buffer padded by 256 bytes on each side so
        # that two threads' scratch never shares a cache line (false sharing halved the 2-thread
        # speed-up).
        n_w = M * (n_in + n_mem + n_h + n_out)  # per MAV: inputs, memory, hidden, activations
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
        while True:
            k = _atomic_fetch_add(counter, 0, 1)
            if k >= n_ep:
                break
            p = k // E
            e = k % E
            r = k if record else 0
            if iparams[I_KIND] != KIND_TEAM:
                outcome, length, hits = run_single_episode(
                    genomes[p], iparams, fparams, flee_dirs, mav_pos0[e], mav_azimuth0[e], target_pos0[e],
                    target_seed[e], out_ending[p, e], out_d_start[p, e], out_d_end[p, e], out_steps[p, e],
                    record, rec_mav[r], rec_net[r], rec_target[r], state, w, target)
                out_outcome[p, e] = outcome
                out_length[p, e] = length
                out_hits[p, e] = hits
                continue
            outcome, length, hits = run_episode(
                genomes[p], iparams, fparams, flee_dirs, mav_pos0[e], mav_azimuth0[e], target_pos0[e],
                target_seed[e], out_ending[p, e], out_d_start[p, e], out_d_end[p, e], out_steps[p, e],
                record, rec_mav[r], rec_net[r], rec_target[r],
                state, energy, flying, w, target)
            out_outcome[p, e] = outcome
            out_length[p, e] = length
            out_hits[p, e] = hits
    score(out_ending, out_d_start, out_d_end, out_outcome, fparams, out_fitness, out_successes, out_half)
    best = 0
    for p in range(1, P):  # the first maximum; a NaN never wins
        if out_fitness[p] > out_fitness[best] or (np.isnan(out_fitness[best]) and not np.isnan(out_fitness[p])):
            best = p
    out_best[0] = best


@njit(cache=True)
def score(ending, d_start, d_end, outcome, fparams, out_fitness, out_successes, out_half):
    """Equation 1 (SPEC 6.1, 6.2) or 2 (SPEC 6.3) per individual: <alpha> + 50 gamma + 100 beta.

    alpha is d_start - d_end per MAV, 0 for a MAV that left the box or ran out of energy, averaged
    over epochs and team members; beta and gamma count successful and half-successful epochs.
    """
    P, E, M = ending.shape
    for p in range(P):
        acc = 0.0
        succ = 0
        half = 0
        for e in range(E):
            for m in range(M):
                en = ending[p, e, m]
                if en != LEFT_BOX and en != OUT_OF_ENERGY:
                    acc += d_start[p, e, m] - d_end[p, e, m]
            if outcome[p, e] == SUCCESS:
                succ += 1
            elif outcome[p, e] == HALF_SUCCESS:
                half += 1
        out_successes[p] = succ
        out_half[p] = half
        out_fitness[p] = acc / (E * M) + fparams[F_SUCCESS_BONUS] * succ + fparams[F_HALF_BONUS] * half
