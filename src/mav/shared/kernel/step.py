"""One MAV's step (docs/model.md §2-§4), written once and inlined into both episode drivers.

``sense_scalar`` gives the sensor inputs (docs/model.md §3), ``network`` the activations (docs/model.md §4.2-§4.3),
``fly`` turns the rotation outputs into yaw, pitch and roll, rotates the frame and moves (docs/model.md §2),
``outside_box`` is the box check of docs/model.md §5. The single-MAV driver calls them on state in locals,
the team driver on state in rows of an (M, 12) array, the lanes on rows of lanes; each helper is
``forceinline`` (LLVM inlines it at every call, numba compiles it once), so every driver keeps its
state in registers. (The feedforward network, one matrix product, is
written out in each driver: as an inlined function, its loop ran the whole kernel 6-8% slower.)

Frames: world Y is up; each MAV carries forward f, up u and right r = f x u (docs/model.md §2).
Heading azimuth a (radians) means f = (sin a, 0, cos a).

The readings (docs/model.md §10.8) arrive as codes in ``Params``; each default takes the code path
it always took (the same arithmetic in the same order, so the same bits), and the others branch
off it on values that do not change within an episode.
"""

from __future__ import annotations

import numpy as np
from numba import config, njit

from mav.shared.kernel.city import NO_HIT, cast
from mav.shared.kernel.fmath import atan2, sincos, sqrt, tanh
from mav.shared.kernel.params import (
    ORDER_YAW_PITCH_ROLL,
    ROLL_LEVELS5,
    ROLL_SHARED_LIMIT,
    YAW_WORLD,
)

MEM_NONE, MEM_JORDAN, MEM_ELMAN = 0, 1, 2  # mav.shared.network.MEMORY_*

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)


@njit(cache=True, forceinline=True, error_model="numpy")
def epoch_uniform(seed, step):
    """Uniform [0, 1) for ``step`` of an epoch's own target stream (splitmix64 of seed and step)."""
    z = seed + (np.uint64(step) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


if config.DISABLE_JIT:
    _M64 = (1 << 64) - 1

    def epoch_uniform(seed, step):  # noqa: F811 -- the interpreted twin: Python ints wrap explicitly
        """Uniform [0, 1) for ``step`` of an epoch's own target stream (splitmix64 of seed and step)."""
        z = (int(seed) + (int(step) + 1) * int(_GOLDEN)) & _M64
        z = ((z ^ (z >> 30)) * int(_MIX1)) & _M64
        z = ((z ^ (z >> 27)) * int(_MIX2)) & _M64
        z = z ^ (z >> 31)
        return float(z >> 11) * (1.0 / 9007199254740992.0)


@njit(cache=True, forceinline=True, error_model="numpy")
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


@njit(cache=True, forceinline=True, error_model="numpy")
def _roll_levels5(s, c, tan_db):
    """The discrete roll input in five levels (docs/model.md §3, §10.8): the sign with the dead band,
    halved while the bank is at most 45 degrees (abs(s) <= tan(45) * c)."""
    v = _sign_deadband(s, c, tan_db)
    if v != 0.0 and c > 0.0 and abs(s) <= c:
        return 0.5 * v
    return v


@njit(cache=True, forceinline=True, error_model="numpy")
def sense_scalar(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete, tan_db, radius, dist_div,
                 angle_div, roll_code):
    """The four sensor inputs of docs/model.md §3 and the distance: (x0, x1, x2, x3, d).

    Discrete encodings are decided from the same vectors without trigonometry (a sign and a
    dead-band test against tan(deadband)); continuous ones use atan2. Continuous angles are
    radians / ``angle_div`` (pi by default) and the distance d / ``dist_div`` (the box diagonal by
    default); ``roll_code`` is the discrete roll reading (docs/model.md §10.8).
    """
    ps, pc, ts, tc, rs, rc, d = sense_pairs(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz)
    x0, x1, x2, x3 = encode(ps, pc, ts, tc, rs, rc, d, discrete, tan_db, radius, dist_div, angle_div, roll_code)
    return x0, x1, x2, x3, d


@njit(cache=True, forceinline=True, error_model="numpy")
def sense_pairs(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz):
    """The three sensed angles as (sine, cosine) pairs of any common scale, and the distance:
    (ps, pc, ts, tc, rs, rc, d) (docs/model.md §3)."""
    dx = tx - px
    dy = ty - py
    dz = tz - pz
    th2 = dx * dx + dz * dz
    d = sqrt(th2 + dy * dy)
    fh2 = f0 * f0 + f2 * f2
    th = sqrt(th2)
    fh = sqrt(fh2)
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
    return ps, pc, ts, tc, -r1, u1, d


@njit(cache=True, forceinline=True, error_model="numpy")
def encode(ps, pc, ts, tc, rs, rc, d, discrete, tan_db, radius, dist_div, angle_div, roll_code):
    """The four inputs (x0, x1, x2, x3) from ``sense_pairs``'s angles and a distance d (docs/model.md §3)."""
    if discrete:
        if roll_code == ROLL_LEVELS5:
            return (_sign_deadband(ps, pc, tan_db), _sign_deadband(ts, tc, tan_db), _roll_levels5(rs, rc, tan_db),
                    1.0 if d <= radius else 0.0)
        return (_sign_deadband(ps, pc, tan_db), _sign_deadband(ts, tc, tan_db), _sign_deadband(rs, rc, tan_db),
                1.0 if d <= radius else 0.0)
    return atan2(ps, pc) / angle_div, atan2(ts, tc) / angle_div, atan2(rs, rc) / angle_div, d / dist_div


@njit(cache=True, forceinline=True, error_model="numpy")
def network(g, w, xo, mo, ho, ao, n_in, n_rot, H, kind):
    """docs/model.md §4.2-§4.3 for one MAV: fill w[ao:ao + n_out] with activations, update memory in place.

    g (G,) genome; w one flat scratch array holding this MAV's inputs, memory, hidden units and
    activations at offsets xo, mo, ho, ao (one array: fewer reference counts per call). Rotation
    outputs are tanh(w[ao:ao + n_rot]); the end unit fires when w[ao + n_rot] > 0. ``kind``:
    MEM_NONE/JORDAN/ELMAN.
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
            w[ho + j] = tanh(s)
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
                w[mo + k] = tanh(w[ao + k])


@njit(cache=True, forceinline=True, error_model="numpy")
def scratch_offsets(p, xo):
    """Offsets in w of one MAV's (inputs, memory, hidden units, activations), its block at xo."""
    mo = xo + p.n_in
    ho = mo + max(p.n_hidden, p.n_rot)
    return mo, ho, ho + max(p.n_hidden, 1)


@njit(cache=True, forceinline=True, error_model="numpy")
def scratch_width(p):
    """Values of w per MAV: inputs, memory, hidden units, activations."""
    return p.n_in + max(p.n_hidden, p.n_rot) + max(p.n_hidden, 1) + p.n_rot + 1


@njit(cache=True, forceinline=True, error_model="numpy")
def _yaw_body(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw):
    """Yaw about u: the nose towards r (docs/model.md §2)."""
    s, c = sincos(yaw)
    f0, f1, f2, r0, r1, r2 = c * f0 + s * r0, c * f1 + s * r1, c * f2 + s * r2, c * r0 - s * f0, c * r1 - s * f1, c * r2 - s * f2
    return f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def _yaw_world(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw):
    """Yaw about the world vertical +Y, clockwise seen from above: the body yaw of a level MAV
    (docs/model.md §10.8)."""
    s, c = sincos(yaw)
    f0, f2 = c * f0 - s * f2, c * f2 + s * f0
    u0, u2 = c * u0 - s * u2, c * u2 + s * u0
    r0, r2 = c * r0 - s * r2, c * r2 + s * r0
    return f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def _pitch(f0, f1, f2, u0, u1, u2, r0, r1, r2, pitch):
    """Pitch about r: the nose towards u (docs/model.md §2)."""
    s, c = sincos(pitch)
    f0, f1, f2, u0, u1, u2 = c * f0 + s * u0, c * f1 + s * u1, c * f2 + s * u2, c * u0 - s * f0, c * u1 - s * f1, c * u2 - s * f2
    return f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def _roll(f0, f1, f2, u0, u1, u2, r0, r1, r2, roll):
    """Roll about f: the right wing down, r towards -u (docs/model.md §2)."""
    s, c = sincos(roll)
    r0, r1, r2, u0, u1, u2 = c * r0 - s * u0, c * r1 - s * u1, c * r2 - s * u2, c * u0 + s * r0, c * u1 + s * r1, c * u2 + s * r2
    return f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def _orthonormal(f0, f1, f2, u0, u1, u2):
    """Gram-Schmidt keeps 15,000 steps free of drift (docs/model.md §2): (f, u, r = f x u)."""
    n = sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    f0 /= n
    f1 /= n
    f2 /= n
    dot = u0 * f0 + u1 * f1 + u2 * f2
    u0 -= dot * f0
    u1 -= dot * f1
    u2 -= dot * f2
    n = sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0 /= n
    u1 /= n
    u2 /= n
    return f0, f1, f2, u0, u1, u2, f1 * u2 - f2 * u1, f2 * u0 - f0 * u2, f0 * u1 - f1 * u0


@njit(cache=True, forceinline=True, error_model="numpy")
def rotate_scalar(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll, has_pitch, has_roll):
    """Yaw about u, then pitch about the new r, then roll about the new f (docs/model.md §2); re-orthonormalise.

    Positive yaw turns the nose right, positive pitch raises it, positive roll lowers the right
    wing. A rotation is applied when the architecture has that degree of freedom, whatever its
    angle (docs/model.md §12): yaw always, pitch iff ``has_pitch``, roll iff ``has_roll``.
    Returns the new (f, u, r) as nine scalars. (The default readings; ``rotate_reading`` takes
    the others.)
    """
    f0, f1, f2, u0, u1, u2, r0, r1, r2 = _yaw_body(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw)
    if has_pitch:
        f0, f1, f2, u0, u1, u2, r0, r1, r2 = _pitch(f0, f1, f2, u0, u1, u2, r0, r1, r2, pitch)
    if has_roll:
        f0, f1, f2, u0, u1, u2, r0, r1, r2 = _roll(f0, f1, f2, u0, u1, u2, r0, r1, r2, roll)
    return _orthonormal(f0, f1, f2, u0, u1, u2)


@njit(cache=True, forceinline=True, error_model="numpy")
def rotation_at(order, k):
    """Which rotation (0 yaw, 1 pitch, 2 roll) comes k-th (0-2) in rotation order ``order``: the
    index of the order in READINGS["rotation_order"], the six permutations in lexicographic order
    (yaw_pitch_roll, yaw_roll_pitch, pitch_yaw_roll, ...; docs/model.md §10.8)."""
    first = order // 2
    if k == 0:
        return first
    lo = 1 if first == 0 else 0
    hi = 1 if first == 2 else 2
    return lo if (k == 1) == (order % 2 == 0) else hi


@njit(cache=True, forceinline=True, error_model="numpy")
def rotate_reading(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll, order, yaw_code, has_pitch, has_roll):
    """``rotate_scalar`` under the rotation-order and yaw-axis readings (docs/model.md §10.8):
    the three rotations in ``order``, yaw about u or (``YAW_WORLD``) about world +Y; each about
    the axis as the rotations before it left it, pitch and roll only with ``has_pitch`` and
    ``has_roll``. The default readings are ``rotate_scalar`` itself."""
    if order == ORDER_YAW_PITCH_ROLL and yaw_code != YAW_WORLD:
        return rotate_scalar(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll, has_pitch, has_roll)
    for k in range(3):
        which = rotation_at(order, k)
        if which == 0:
            if yaw_code == YAW_WORLD:
                f0, f1, f2, u0, u1, u2, r0, r1, r2 = _yaw_world(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw)
            else:
                f0, f1, f2, u0, u1, u2, r0, r1, r2 = _yaw_body(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw)
        elif which == 1:
            if has_pitch:
                f0, f1, f2, u0, u1, u2, r0, r1, r2 = _pitch(f0, f1, f2, u0, u1, u2, r0, r1, r2, pitch)
        elif has_roll:
            f0, f1, f2, u0, u1, u2, r0, r1, r2 = _roll(f0, f1, f2, u0, u1, u2, r0, r1, r2, roll)
    return _orthonormal(f0, f1, f2, u0, u1, u2)


@njit(cache=True, forceinline=True, error_model="numpy")
def fly(w, ao, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2):
    """Rotate by the network's outputs w[ao:ao + n_rot] and move one step (docs/model.md §2).

    Returns the new position, forward, up and right as twelve scalars.
    """
    yaw_out = tanh(w[ao])
    pitch_out = 0.0
    roll_out = 0.0
    if p.pitch:
        pitch_out = tanh(w[ao + 1])
    if p.roll:
        roll_out = tanh(w[ao + 2])
    return fly_outputs(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2)


@njit(cache=True, forceinline=True, error_model="numpy")
def fly_outputs(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2):
    """Rotate by rotation outputs in [-1, 1] (the networks' tanh units) and move one step (docs/model.md §2).

    ``fly``'s second half, shared with the per-step entry point (``stepper``) that takes its
    rotation outputs from outside; outputs of rotations the architecture lacks are ignored.
    Returns the new position, forward, up and right as twelve scalars.
    """
    if p.default_kinematics:  # one test for the three kinematic readings: their own branches cost ~2%
        return fly_default(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2,
                           p.pitch, p.roll)
    return fly_reading(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, p.pitch,
                       p.roll, p.rotation_order, p.yaw_axis, p.roll_coupling)


@njit(cache=True, forceinline=True, error_model="numpy")
def fly_reading(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, has_pitch, has_roll,
                order, yaw_code, coupling):
    """``fly_outputs`` under the kinematic readings ``order``, ``yaw_code`` and ``coupling``
    (docs/model.md §10.8), passed in: the lanes pass them as constants, so that their branches
    fold away inside the lanes' loops."""
    maxrot = p.max_rotation_rad
    yaw, pitch, roll = rotation_angles(yaw_out, pitch_out, roll_out, p, has_pitch, has_roll)
    if coupling == ROLL_SHARED_LIMIT:  # the automatic roll shares the limit (docs/model.md §10.8)
        roll = min(max(roll, -maxrot), maxrot)
    f0, f1, f2, u0, u1, u2, r0, r1, r2 = rotate_reading(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll,
                                                        order, yaw_code, has_pitch, has_roll)
    speed = p.speed_gu_per_step
    return px + speed * f0, py + speed * f1, pz + speed * f2, f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def rotation_angles(yaw_out, pitch_out, roll_out, p, has_pitch, has_roll):
    """The rotation outputs in [-1, 1] as angles (radians): each times the limit, the roll plus the
    automatic roll of the yaw (docs/model.md §2); 0 for a rotation the architecture lacks."""
    maxrot = p.max_rotation_rad
    yaw = yaw_out * maxrot
    pitch = 0.0
    roll = 0.0
    if has_pitch:
        pitch = pitch_out * maxrot
    if has_roll:
        roll = roll_out * maxrot + p.yaw_roll_coupling * yaw
    return yaw, pitch, roll


@njit(cache=True, forceinline=True, error_model="numpy")
def fly_default(yaw_out, pitch_out, roll_out, p, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, has_pitch, has_roll):
    """``fly_outputs`` under the default kinematic readings, with the architecture's degrees of
    freedom passed in (``p.pitch``, ``p.roll``): the SIMD lanes (``lanes``) pass them as constants,
    so that the branches on them fold away inside their loops."""
    yaw, pitch, roll = rotation_angles(yaw_out, pitch_out, roll_out, p, has_pitch, has_roll)
    f0, f1, f2, u0, u1, u2, r0, r1, r2 = rotate_scalar(f0, f1, f2, u0, u1, u2, r0, r1, r2, yaw, pitch, roll,
                                                         has_pitch, has_roll)
    speed = p.speed_gu_per_step
    return px + speed * f0, py + speed * f1, pz + speed * f2, f0, f1, f2, u0, u1, u2, r0, r1, r2


@njit(cache=True, forceinline=True, error_model="numpy")
def outside_box(px, py, pz, p):
    """Whether the point left the world box (docs/model.md §5)."""
    return px < 0.0 or px > p.size_x_gu or py < 0.0 or py > p.size_y_gu or pz < 0.0 or pz > p.size_z_gu


@njit(cache=True, forceinline=True, error_model="numpy")
def dist(pos, m, b):
    """Distance from pos[m] (a row of an (M, 3+) array) to the point b (3,)."""
    dx = pos[m, 0] - b[0]
    dy = pos[m, 1] - b[1]
    dz = pos[m, 2] - b[2]
    return sqrt(dx * dx + dy * dy + dz * dz)


@njit(cache=True, forceinline=True, error_model="numpy")
def flee_candidate(tx, ty, tz, d0, d1, d2, ts, px, py, pz, p):
    """One flee candidate of the target at (tx, ty, tz) (docs/model.md §6.2): a move of ``ts`` along
    (d0, d1, d2); returns the point, its squared distance to the MAV at (px, py, pz) and whether it
    is inside the box. (``flee`` and the lanes' flee, one candidate for many lanes, both call it.)"""
    cx = tx + ts * d0
    cy = ty + ts * d1
    cz = tz + ts * d2
    dx = cx - px
    dy = cy - py
    dz = cz - pz
    return cx, cy, cz, dx * dx + dy * dy + dz * dz, not outside_box(cx, cy, cz, p)


@njit(cache=True, forceinline=True, error_model="numpy")
def flee(target, pos, m, flee_dirs, p, city=None):
    """Move the target by its speed to the candidate farthest from MAV m (docs/model.md §6.2, step 1).

    flee_dirs (K, 3) unit directions; candidates outside the box are skipped; none left: stay. In a
    city (``city``: None or the tuple of ``kernel.city``), so is a candidate whose move meets a
    building or the ground (docs/model.md §11).
    """
    ts = p.target_speed_gu_per_step
    best = -1.0
    bx = target[0]
    by = target[1]
    bz = target[2]
    for k in range(flee_dirs.shape[0]):
        cx, cy, cz, d2, inside = flee_candidate(target[0], target[1], target[2], flee_dirs[k, 0], flee_dirs[k, 1],
                                                flee_dirs[k, 2], ts, pos[m, 0], pos[m, 1], pos[m, 2], p)
        if not inside:
            continue
        if city is not None and cast(
                target[0], target[1], target[2], flee_dirs[k, 0], flee_dirs[k, 1], flee_dirs[k, 2], ts, city) != NO_HIT:
            continue
        if d2 > best:
            best = d2
            bx = cx
            by = cy
            bz = cz
    target[0] = bx
    target[1] = by
    target[2] = bz


# --- array forms, for tests and tools ---


@njit(cache=True)
def sense(pos, fwd, up, right, m, target, x, p):
    """``sense_scalar`` for MAV m (rows of (M, 3) arrays): inputs into x[m, :4]; returns the distance."""
    x0, x1, x2, x3, d = sense_scalar(pos[m, 0], pos[m, 1], pos[m, 2], fwd[m, 0], fwd[m, 1], fwd[m, 2],
                                     right[m, 1], up[m, 1], target[0], target[1], target[2],
                                     p.discrete, p.tan_deadband, p.target_radius_gu, p.distance_divisor,
                                     p.angle_divisor, p.discrete_roll)
    x[m, 0] = x0
    x[m, 1] = x1
    x[m, 2] = x2
    x[m, 3] = x3
    return d


@njit(cache=True)
def rotate(fwd, up, right, m, yaw, pitch, roll, has_pitch=True, has_roll=True):
    """``rotate_scalar`` for MAV m (rows of (M, 3) arrays), in place; an architecture with pitch
    and roll unless ``has_pitch`` / ``has_roll`` say otherwise."""
    (fwd[m, 0], fwd[m, 1], fwd[m, 2], up[m, 0], up[m, 1], up[m, 2], right[m, 0], right[m, 1],
     right[m, 2]) = rotate_scalar(fwd[m, 0], fwd[m, 1], fwd[m, 2], up[m, 0], up[m, 1], up[m, 2],
                                  right[m, 0], right[m, 1], right[m, 2], yaw, pitch, roll, has_pitch, has_roll)
