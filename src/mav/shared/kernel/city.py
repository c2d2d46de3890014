"""The city in the kernel (docs/model.md §11): range sensors and crashes, exact, by a grid walk.

Buildings stand on the ground, so the ground plane (XZ) is cut into square cells and every cell
lists the buildings whose footprint touches it (``cell_start``/``cell_items``, compressed rows)
and the height of its tallest one. A ray (or a MAV's move) walks the cells it crosses in order
(2D DDA) and tests the listed boxes exactly (slab test); a cell whose tallest building is below
the ray's lowest point in that cell is skipped, and the walk stops once a hit lies before the
cell's exit. Each cell also holds, for each quadrant of directions (+x+z, +x-z, -x+z, -x-z), the
tallest building within ``reach`` cells of it on that side (the ray range or the move, whichever
is longer): every cell a ray from this cell can reach in its quadrant. A ray whose lowest point
lies above that height sees no building at all, in one comparison, at its start and again at each
cell it enters (the rest of the ray, from there). The cost per ray thus grows with the cells a ray
crosses and the buildings that share them, not with the number of buildings in the city.

The arrays travel as one tuple, ``city = (meta, rays, boxes, cell_start, cell_items, cell_h)``:
meta (cell side, nx, nz, ray range); rays (K, 3) body-frame coefficients
(forward, right, up); boxes (B, 5) x0, z0, x1, z1, height; cell_h (nx * nz, 5) the tallest
building in the cell, then the tallest within reach of it in each quadrant (``quadrant``). A hit is a point of a closed box (a face touched
counts) or of the ground (Y = 0) at distance t along a unit direction, 0 <= t <= the reach asked.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

NO_HIT = -1.0
_FAR = 1e300
MAX_CELLS = 1 << 22
"""Most cells of the grid; a larger world gets larger cells (the results do not change)."""


@lru_cache(maxsize=16)
def city_arrays(world, speed_gu_per_step: float) -> tuple | None:
    """The kernel's city tuple for ``world`` (``scenarios.base.World``) and a MAV of this speed; None
    for the empty box (a type of its own to numba: the drivers' city code is compiled only into
    the specialisations that have a city)."""
    city = world.city
    if city is None:
        return None
    b5 = world.buildings()
    boxes = np.stack([b5[:, 0], b5[:, 1], b5[:, 0] + b5[:, 2], b5[:, 1] + b5[:, 3], b5[:, 4]], axis=1)
    c = float(city.cell_gu)
    while math.ceil(world.size_x_gu / c) * math.ceil(world.size_z_gu / c) > MAX_CELLS:
        c *= 2.0
    nx, nz = math.ceil(world.size_x_gu / c), math.ceil(world.size_z_gu / c)
    lists: list[list[int]] = [[] for _ in range(nx * nz)]
    hmax = np.zeros((nx, nz))
    for k, (x0, z0, x1, z1, h) in enumerate(boxes):
        # every cell whose closed square touches the closed footprint
        i0, i1 = max(math.ceil(x0 / c) - 1, 0), min(math.floor(x1 / c), nx - 1)
        j0, j1 = max(math.ceil(z0 / c) - 1, 0), min(math.floor(z1 / c), nz - 1)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                lists[i * nz + j].append(k)
                hmax[i, j] = max(hmax[i, j], h)
    reach = math.ceil(max(city.ray_range_gu, speed_gu_per_step) / c) + 1  # + 1: a point on a cell's edge
    # a ray (or a move) from a point of cell (i, j) going +x and +z stays in i..i + reach, j..j + reach
    sides = [_reach_max(_reach_max(hmax, 0, sx, reach), 1, sz, reach) for sx, sz in _QUADRANTS]
    start = np.zeros(nx * nz + 1, dtype=np.int64)
    start[1:] = np.cumsum([len(v) for v in lists])
    items = np.array([k for v in lists for k in v], dtype=np.int64)
    cell_h = np.stack([hmax.ravel()] + [q.ravel() for q in sides], axis=1)
    meta = np.array([c, nx, nz, city.ray_range_gu], dtype=np.float64)
    out = (meta, city.ray_directions(), boxes, start, items, cell_h)
    for a in out:
        a.setflags(write=False)
    return out


_QUADRANTS = ((1, 1), (1, -1), (-1, 1), (-1, -1))
"""The signs of (x, z) of the four quadrants of directions, in ``quadrant``'s order."""


def _reach_max(h, axis: int, sign: int, reach: int) -> np.ndarray:
    """out[c] = the tallest of h over the cells c, c + sign, ..., c + sign * reach along ``axis``
    (those inside the grid): a running maximum by doubling, log2(reach) passes."""
    n = h.shape[axis]
    w = min(reach, n - 1) + 1  # the window's length
    a = h if sign > 0 else np.flip(h, axis)
    p, length = a, 1
    while 2 * length <= w:
        p = np.maximum(p, _ahead(p, length, axis))
        length *= 2
    out = np.maximum(p, _ahead(p, w - length, axis))
    return out if sign > 0 else np.ascontiguousarray(np.flip(out, axis))


def _ahead(a, s: int, axis: int) -> np.ndarray:
    """b[i] = a[i + s] along ``axis``; 0 (no building) past the end."""
    b = np.zeros_like(a)
    n = a.shape[axis]
    if s < n:
        src, dst = [slice(None)] * 2, [slice(None)] * 2
        src[axis], dst[axis] = slice(s, None), slice(None, n - s)
        b[tuple(dst)] = a[tuple(src)]
    return b


@njit(cache=True, forceinline=True, error_model="numpy")
def quadrant(dx, dz):
    """The column of ``cell_h`` for a ray of direction (dx, ., dz): 1 + its quadrant (``_QUADRANTS``;
    a zero component counts as positive: the ray then stays in its cell's row or column)."""
    return 1 + (2 if dx < 0.0 else 0) + (1 if dz < 0.0 else 0)


@njit(cache=True, forceinline=True, error_model="numpy")
def _slab(o, d, lo, hi, tn, tf):
    """[tn, tf] cut to the t where o + t d lies in [lo, hi] along one axis (empty: tn > tf)."""
    if d != 0.0:
        a = (lo - o) / d
        b = (hi - o) / d
        if a > b:
            a, b = b, a
        return max(tn, a), min(tf, b)
    if o < lo or o > hi:
        return 1.0, 0.0
    return tn, tf


@njit(cache=True, forceinline=True, error_model="numpy")
def ray_box(ox, oy, oz, dx, dy, dz, x0, z0, x1, z1, h, tmax):
    """The smallest t in [0, tmax] with o + t d in the closed box [x0, x1] x [0, h] x [z0, z1], or NO_HIT."""
    tn, tf = _slab(ox, dx, x0, x1, 0.0, tmax)
    if tn > tf:
        return NO_HIT
    tn, tf = _slab(oz, dz, z0, z1, tn, tf)
    if tn > tf:
        return NO_HIT
    tn, tf = _slab(oy, dy, 0.0, h, tn, tf)
    return tn if tn <= tf else NO_HIT


@njit(cache=True, forceinline=True, error_model="numpy")
def _dda_axis(o, d, i, c):
    """One axis of the grid walk from cell i: (step, t between cell edges, t of the next edge)."""
    if d > 0.0:
        return 1, c / d, ((i + 1) * c - o) / d
    if d < 0.0:
        return -1, -c / d, (i * c - o) / d
    return 0, _FAR, _FAR


@njit(cache=True, forceinline=True, error_model="numpy")
def cell_of(ox, oz, city):
    """The grid cell (i, j) of the point (ox, ., oz): ``cast_from``'s start, shared by rays from one point."""
    meta = city[0]
    c = meta[0]
    return min(max(int(ox / c), 0), int(meta[1]) - 1), min(max(int(oz / c), 0), int(meta[2]) - 1)


@njit(cache=True, forceinline=True, error_model="numpy")
def cast(ox, oy, oz, dx, dy, dz, tmax, city):
    """The first hit of the ray o + t d (d a unit vector), 0 <= t <= tmax: the t of the nearest
    building face or the ground, or NO_HIT."""
    i, j = cell_of(ox, oz, city)
    return cast_from(ox, oy, oz, i, j, dx, dy, dz, tmax, city)


@njit(cache=True, forceinline=True, error_model="numpy")
def reach_top(i, j, city):
    """The tallest building within reach of cell (i, j) on any side: a ray from above it that does
    not descend meets nothing (``sense_ray``)."""
    cell_h = city[5]
    k = i * int(city[0][2]) + j
    return max(max(cell_h[k, 1], cell_h[k, 2]), max(cell_h[k, 3], cell_h[k, 4]))


@njit(cache=True, forceinline=True, error_model="numpy")
def clear_above(oy, dy, tmax, top):
    """Whether the ray from height oy with vertical component dy passes above ``top`` (``reach_top``
    of its cell) and above the ground for all 0 <= t <= tmax: then it meets nothing. It is
    ``cast_from``'s first test, on the grid's tallest reach instead of the ray's own side, with
    the same arithmetic, so that True implies what ``cast_from`` would return (NO_HIT)."""
    if dy >= 0.0:
        return oy > top
    return -oy / dy > tmax and oy + dy * tmax > top


@njit(cache=True, forceinline=True, error_model="numpy")
def sense_ray(ox, oy, oz, i, j, top, dx, dy, dz, tmax, city):
    """``cast_from`` for a range sensor of a MAV in cell (i, j) under ``top`` (``reach_top``, the
    same for all its rays): a ray that stays above ``top`` meets nothing, known without the grid
    (``clear_above``: what ``cast_from`` would find, a few steps later)."""
    if clear_above(oy, dy, tmax, top):
        return NO_HIT
    return cast_from(ox, oy, oz, i, j, dx, dy, dz, tmax, city)


@njit(cache=True, forceinline=True, error_model="numpy")
def cast_under(ox, oy, oz, top, dx, dy, dz, tmax, city):
    """``cast`` from a point whose cell's ``reach_top`` is ``top`` (the move's crash test after the
    sensors read ``top`` at the same point): ``clear_above`` first, the grid only below it."""
    if clear_above(oy, dy, tmax, top):
        return NO_HIT
    return cast(ox, oy, oz, dx, dy, dz, tmax, city)


@njit(cache=True, forceinline=True, error_model="numpy")
def cast_from(ox, oy, oz, i, j, dx, dy, dz, tmax, city):
    """``cast`` of a ray from the point o of cell (i, j) (``cell_of``)."""
    meta = city[0]
    boxes = city[2]
    cell_start = city[3]
    cell_items = city[4]
    cell_h = city[5]
    best = _FAR
    if dy < 0.0:  # the ground
        tg = -oy / dy
        if tg <= tmax:
            best = tg
    tlim = min(best, tmax)
    c = meta[0]
    nx = int(meta[1])
    nz = int(meta[2])
    side = quadrant(dx, dz)
    y_end = oy + dy * tlim  # the ray's end, or its nearest hit so far
    if min(oy, y_end) > cell_h[i * nz + j, side]:
        return best if best <= tmax else NO_HIT  # no building within reach on its side reaches this low
    si, tdx, tx = _dda_axis(ox, dx, i, c)
    sj, tdz, tz = _dda_axis(oz, dz, j, c)
    t_in = 0.0
    while True:
        t_out = min(tx, tz)
        k = i * nz + j
        y_a = oy + dy * t_in
        y_b = oy + dy * min(t_out, tlim)
        if min(y_a, y_b) <= cell_h[k, 0]:
            for q in range(cell_start[k], cell_start[k + 1]):
                b = cell_items[q]
                th = ray_box(ox, oy, oz, dx, dy, dz, boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3],
                             boxes[b, 4], tlim)
                if th >= 0.0 and th < best:  # a hit at exactly tmax counts (closed boxes)
                    tlim = th
                    best = th
                    y_end = oy + dy * tlim
        if tlim <= t_out:
            break
        if tx < tz:
            i += si
            t_in = tx
            tx += tdx
            if i < 0 or i >= nx:
                break
        else:
            j += sj
            t_in = tz
            tz += tdz
            if j < 0 or j >= nz:
                break
        if min(oy + dy * t_in, y_end) > cell_h[i * nz + j, side]:
            break  # the rest of the ray passes above everything it can reach from this cell
    return best if best <= tmax else NO_HIT


@njit(cache=True, forceinline=True, error_model="numpy")
def sense_rays(w, xo, px, py, pz, f0, f1, f2, u0, u1, u2, r0, r1, r2, discrete, city):
    """The range inputs (docs/model.md §11) into w[xo:xo + K]: continuous, the distance over the
    range (1: nothing in range); discrete, 1 when a face or the ground is within range, else 0."""
    rays = city[1]
    rng = city[0][3]
    i, j = cell_of(px, pz, city)
    top = reach_top(i, j, city)
    for k in range(rays.shape[0]):
        a = rays[k, 0]
        b = rays[k, 1]
        e = rays[k, 2]
        t = sense_ray(px, py, pz, i, j, top, a * f0 + b * r0 + e * u0, a * f1 + b * r1 + e * u1,
                      a * f2 + b * r2 + e * u2, rng, city)
        w[xo + k] = ray_input(t, rng, discrete)


@njit(cache=True, forceinline=True, error_model="numpy")
def ray_input(t, rng, discrete):
    """A range sensor's input from its ray's first hit t (NO_HIT: nothing within the range ``rng``),
    docs/model.md §11: continuous, the distance over the range (1: nothing in range); discrete, 1
    when a face or the ground is within range, else 0."""
    if discrete:
        return 0.0 if t < 0.0 else 1.0
    return 1.0 if t < 0.0 else t / rng


@njit(cache=True)
def cast_many(origins, dirs, tmax, city):
    """``cast`` of rays (n, 3) from origins (n, 3), for tests and tools: (n,) hits or NO_HIT."""
    out = np.empty(origins.shape[0])
    for n in range(origins.shape[0]):
        out[n] = cast(origins[n, 0], origins[n, 1], origins[n, 2], dirs[n, 0], dirs[n, 1], dirs[n, 2], tmax, city)
    return out
