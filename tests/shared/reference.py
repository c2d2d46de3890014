"""A small, readable, slow reference of one single-MAV epoch (docs/model.md §2-§6.2, §11), for tests only.

Independent of the kernel's implementation choices: rotations by Rodrigues matrices, angles by
atan2 with explicit wrapping, the network by ``ReferenceNetwork``. Its sines, cosines, atan2 and
tanh are the kernel's own (``mav.shared.kernel.fmath``, docs/model.md §12), called interpreted,
so that the two differ by the order of their arithmetic only. Every reading of the scenario
(docs/model.md §10.8) is followed, in degrees and words rather than the kernel's codes.
"""

from __future__ import annotations

import math

import numpy as np

from mav.shared.config import Architecture, Scenario
from mav.shared.kernel import epoch_uniform, fmath
from mav.shared.network import ReferenceNetwork, layout
from mav.shared.simulate import flee_directions

# The kernel's sin/cos and atan2 as plain Python (the functions under their njit wrappers): the same bits.
sincos = getattr(fmath.sincos, "py_func", fmath.sincos)
atan2 = getattr(fmath.atan2, "py_func", fmath.atan2)


def _rot(axis, angle):
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    s, c = sincos(angle)
    return np.eye(3) + s * k + (1 - c) * (k @ k)


def _wrap_deg(a):
    a = (a + 180.0) % 360.0 - 180.0
    return 180.0 if a == -180.0 else a


def _inputs(p, f, u, r, target, sc: Scenario, discrete: bool):
    t = target - p
    d = float(np.linalg.norm(t))
    fh, th = np.array([f[0], 0, f[2]]), np.array([t[0], 0, t[2]])
    if np.linalg.norm(fh) < 1e-12 or np.linalg.norm(th) < 1e-12:
        psi = 0.0
    else:
        # angle from fh to th, positive towards the right wing (clockwise seen from above)
        psi = _wrap_deg(math.degrees(atan2(fh[0] * th[2] - fh[2] * th[0], fh @ th)))
    elev = lambda v: math.degrees(atan2(v[1], math.hypot(v[0], v[2])))  # noqa: E731
    theta = _wrap_deg(elev(t) - elev(f))
    phi = _wrap_deg(math.degrees(atan2(-r[1], u[1])))
    edges = [180.0] + ([sc.deadband_deg] if discrete else []) + ([45.0] if discrete and sc.discrete_roll == "levels5" else [])
    margin = min(abs(abs(a) - e) for a in (psi, theta, phi) for e in edges)  # to the nearest jump of an input
    if discrete:
        enc = lambda a: 0.0 if abs(a) <= sc.deadband_deg else math.copysign(1.0, a)  # noqa: E731
        roll = enc(phi)
        if sc.discrete_roll == "levels5" and abs(phi) <= 45.0:
            roll *= 0.5  # five levels: +-0.5 up to 45 degrees of bank, +-1 beyond
        return np.array([enc(psi), enc(theta), roll, 1.0 if d <= sc.target_radius_gu else 0.0]), d, margin
    per_degree = {"fraction_of_pi": 1 / 180, "radians": math.pi / 180, "degrees": 1.0}[sc.angle_scale]
    unit = {"diagonal": sc.world.diagonal_gu, "gu": 1.0, "target_radius": sc.target_radius_gu}[sc.distance_scale]
    return np.array([psi * per_degree, theta * per_degree, phi * per_degree, d / unit]), d, margin


def reference_cast(o, d, tmax, buildings):
    """Brute force: the first t in [0, tmax] where o + t d meets the ground (Y = 0) or any building
    (B, 5: x_min, z_min, size_x, size_z, height; closed boxes), else None. Every box is tested
    (slab by slab, all boxes at once)."""
    o, d = np.asarray(o, dtype=float), np.asarray(d, dtype=float)
    hits = []
    if d[1] < 0 and -o[1] / d[1] <= tmax:
        hits.append(-o[1] / d[1])
    b = np.asarray(buildings, dtype=float).reshape(-1, 5)
    lo = np.stack([b[:, 0], np.zeros(len(b)), b[:, 1]], axis=1)
    hi = np.stack([b[:, 0] + b[:, 2], b[:, 4], b[:, 1] + b[:, 3]], axis=1)
    t0, t1 = np.zeros(len(b)), np.full(len(b), float(tmax))
    for a in range(3):
        if d[a] == 0:
            outside = (o[a] < lo[:, a]) | (o[a] > hi[:, a])
            t0[outside], t1[outside] = 1.0, 0.0
            continue
        ta, tb = (lo[:, a] - o[a]) / d[a], (hi[:, a] - o[a]) / d[a]
        t0, t1 = np.maximum(t0, np.minimum(ta, tb)), np.minimum(t1, np.maximum(ta, tb))
    hits += list(t0[t0 <= t1])
    return min(hits) if hits else None


def _rays(p, f, u, r, sc: Scenario, discrete: bool):
    city = sc.world.city
    out = []
    for az, el in city.rays:
        a, e = math.radians(az), math.radians(el)
        d = math.cos(e) * math.cos(a) * f + math.cos(e) * math.sin(a) * r + math.sin(e) * u
        t = reference_cast(p, d, city.ray_range_gu, sc.world.buildings())
        out.append((0.0 if t is None else 1.0) if discrete else (1.0 if t is None else t / city.ray_range_gu))
    return np.array(out)


def _rotate(f, u, r, yaw, pitch, roll, sc: Scenario, arch: Architecture):
    """The three rotations of one step in the scenario's order, each about the axis as the ones
    before it left it; yaw about u or about the world vertical; pitch and roll only for an
    architecture that has them (docs/model.md §12)."""
    for name in sc.rotation_order.split("_"):
        if (name == "pitch" and not arch.pitch) or (name == "roll" and not arch.roll):
            continue
        if name == "yaw":
            # positive yaw turns towards r = f x u, i.e. clockwise about u (or about +Y, seen from above)
            if sc.yaw_axis == "world":
                R = _rot(np.array([0.0, 1.0, 0.0]), -yaw)
                f, u, r = R @ f, R @ u, R @ r
            else:
                R = _rot(u, -yaw)
                f, r = R @ f, R @ r
        elif name == "pitch":
            R = _rot(r, pitch)  # positive pitch raises the nose: f towards u, about r
            f, u = R @ f, R @ u
        else:
            R = _rot(f, roll)  # positive roll lowers the right wing: r towards -u, about f
            r, u = R @ r, R @ u
    return f, u, r


def reference_epoch(genome, sc: Scenario, arch: Architecture, mav_pos, azimuth_rad, target_pos, seed, steps,
                    margins: list | None = None):
    """Positions (T+1, 3) of the first ``steps`` steps (or until the epoch ends), and the ending.

    ``margins``: a list that receives, for each step, how far (in degrees) the sensed angles were
    from the nearest value where an input jumps (180 degrees, the dead band, 45 degrees for five
    roll levels): where it is ~0, rounding decides the input, and a flight may part from the kernel's.
    """
    net = ReferenceNetwork(genome, layout(arch, sc.n_inputs))
    p = np.array(mav_pos, dtype=float)
    s, c = sincos(azimuth_rad)
    f = np.array([s, 0.0, c])
    u = np.array([0.0, 1.0, 0.0])
    r = np.cross(f, u)
    target = np.array(target_pos, dtype=float)
    box = np.array([sc.world.size_x_gu, sc.world.size_y_gu, sc.world.size_z_gu])
    dirs = flee_directions(planar=not arch.pitch)
    detected = False
    maxrot = math.radians(sc.max_rotation_deg)
    out = [p.copy()]
    targets = []  # row t: the target the MAV senses in step t (after the target's own move)
    for t in range(min(steps, sc.energy_steps)):
        if sc.kind == "evasive":
            if detected:
                ts = sc.target_speed_gu_per_step
                cands = [(target + ts * d, d) for d in dirs]
                cands = [(c, d) for c, d in cands if np.all(c >= 0) and np.all(c <= box)]
                if sc.world.city is not None:  # nor one the target's move to meets a building or the ground
                    cands = [(c, d) for c, d in cands if reference_cast(target, d, ts, sc.world.buildings()) is None]
                cands = [c for c, _ in cands]
                if cands:
                    target = max(cands, key=lambda c: float(np.sum((c - p) ** 2)))
            if np.linalg.norm(p - target) > sc.detection_radius_gu:
                detected = False
            elif not detected:
                detected = epoch_uniform(np.uint64(seed), t) < sc.detection_probability
        targets.append(target.copy())
        x, d, margin = _inputs(p, f, u, r, target, sc, arch.input == "discrete")
        if margins is not None:
            margins.append(margin)
        if sc.world.city is not None:
            x = np.concatenate([x, _rays(p, f, u, r, sc, arch.input == "discrete")])
        rot, end = net.step(x)
        if end:
            return np.array(out), np.array(targets), ("success" if d <= sc.target_radius_gu else "fired_away")
        yaw = rot[0] * maxrot
        pitch = rot[1] * maxrot if arch.pitch else 0.0
        roll = (rot[2] * maxrot + sc.yaw_roll_coupling * yaw) if arch.roll else 0.0
        if sc.roll_coupling == "shared_limit":
            roll = float(np.clip(roll, -maxrot, maxrot))
        f, u, r = _rotate(f, u, r, yaw, pitch, roll, sc, arch)
        if sc.world.city is not None:  # the move, as a segment, against the ground and every building
            th = reference_cast(p, f, sc.speed_gu_per_step, sc.world.buildings())
            if th is not None:
                out.append(p + th * f)
                return np.array(out), np.array(targets), "crashed"
        p = p + sc.speed_gu_per_step * f
        out.append(p.copy())
        if np.any(p < 0) or np.any(p > box):
            return np.array(out), np.array(targets), "left_box"
        if t + 1 >= sc.energy_steps:
            return np.array(out), np.array(targets), "out_of_energy"
    return np.array(out), np.array(targets), "still_flying"


def reference_team_epoch(genome, sc: Scenario, arch: Architecture, mav_pos, azimuth_rad, target_pos, steps):
    """A team epoch (docs/model.md §6.3) of the first ``steps`` steps or until it ends.

    Returns (positions (M, T+1, 3), the MAVs still flying per row (M, T+1), endings (M,) as names,
    the outcome ("fail", "half_success", "success"), hits, steps the epoch ran). Each step: the
    target's damage wears off after ``damage_duration_steps``; every flying MAV senses the target,
    whether it is damaged, and whether a flying teammate is within ``teammate_radius_gu``, on the
    state at the start of the step; then, in MAV order, a MAV whose end unit fires stops (a hit
    within the target's radius damages the target, or, damaged, succeeds), the others rotate, move
    and spend a unit of energy. The epoch ends when it succeeds, no MAV flies or energy is spent.
    """
    M = sc.team_size
    nets = [ReferenceNetwork(genome, layout(arch, sc.n_inputs)) for _ in range(M)]
    box = np.array([sc.world.size_x_gu, sc.world.size_y_gu, sc.world.size_z_gu])
    maxrot = math.radians(sc.max_rotation_deg)
    target = np.array(target_pos, dtype=float)
    pos, frames = [], []
    for m in range(M):
        s, c = sincos(azimuth_rad[m])
        f = np.array([s, 0.0, c])
        u = np.array([0.0, 1.0, 0.0])
        pos.append(np.array(mav_pos[m], dtype=float))
        frames.append((f, u, np.cross(f, u)))
    flying = [True] * M
    ending = ["still_flying"] * M
    track = [[p.copy()] for p in pos]
    alive = [[True] for _ in range(M)]
    damaged_at = None
    outcome, hits, t = "fail", 0, 0
    while t < min(steps, sc.energy_steps) and any(flying) and outcome != "success":
        if damaged_at is not None and t - damaged_at >= sc.damage_duration_steps:
            damaged_at = None
        outputs = {}
        for m in range(M):
            if not flying[m]:
                continue
            x, _, _ = _inputs(pos[m], *frames[m], target, sc, arch.input == "discrete")
            near = any(flying[q] and q != m and np.linalg.norm(pos[m] - pos[q]) <= sc.teammate_radius_gu
                       for q in range(M))
            x = np.concatenate([x, [1.0 if damaged_at is not None else 0.0, 1.0 if near else 0.0]])
            if sc.world.city is not None:
                x = np.concatenate([x, _rays(pos[m], *frames[m], sc, arch.input == "discrete")])
            outputs[m] = nets[m].step(x)
        for m in range(M):
            if not flying[m]:
                continue
            rot, end = outputs[m]
            if end:
                flying[m] = False
                if np.linalg.norm(pos[m] - target) <= sc.target_radius_gu:
                    ending[m] = "success"
                    hits += 1
                    if damaged_at is not None:
                        outcome = "success"
                    else:
                        damaged_at, outcome = t, "half_success"
                else:
                    ending[m] = "fired_away"
                continue
            yaw = rot[0] * maxrot
            pitch = rot[1] * maxrot if arch.pitch else 0.0
            roll = (rot[2] * maxrot + sc.yaw_roll_coupling * yaw) if arch.roll else 0.0
            if sc.roll_coupling == "shared_limit":
                roll = float(np.clip(roll, -maxrot, maxrot))
            frames[m] = _rotate(*frames[m], yaw, pitch, roll, sc, arch)
            f = frames[m][0]
            if sc.world.city is not None:
                th = reference_cast(pos[m], f, sc.speed_gu_per_step, sc.world.buildings())
                if th is not None:
                    pos[m] = pos[m] + th * f
                    flying[m], ending[m] = False, "crashed"
                    continue
            pos[m] = pos[m] + sc.speed_gu_per_step * f
            if np.any(pos[m] < 0) or np.any(pos[m] > box):
                flying[m], ending[m] = False, "left_box"
            elif t + 1 >= sc.energy_steps:
                flying[m], ending[m] = False, "out_of_energy"
        t += 1
        for m in range(M):
            track[m].append(pos[m].copy())
            alive[m].append(flying[m])
    return np.array(track), np.array(alive), ending, outcome, hits, t
