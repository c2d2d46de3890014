"""The kernel's own sin/cos, tanh and atan2 (``mav.shared.kernel.fmath``, docs/model.md §12).

Accuracy against numpy (libm) in units in the last place, the special cases the sensors rely on,
the compiled functions equal to their interpreted selves bit for bit, and a few properties.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from mav.shared.kernel import fmath as F


@njit(cache=True)
def _sincos_many(x):
    s = np.empty_like(x)
    c = np.empty_like(x)
    for i in range(x.size):
        s[i], c[i] = F.sincos(x[i])
    return s, c


@njit(cache=True)
def _tanh_many(x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = F.tanh(x[i])
    return out


@njit(cache=True)
def _atan2_many(y, x):
    out = np.empty_like(x)
    for i in range(x.size):
        out[i] = F.atan2(y[i], x[i])
    return out


def ulps(a, b) -> np.ndarray:
    """How many doubles lie between a and b (elementwise; +0 and -0 are one apart)."""
    ia = np.asarray(a, dtype=np.float64).view(np.int64)
    ib = np.asarray(b, dtype=np.float64).view(np.int64)
    lo = np.int64(-(2**63))
    ia = np.where(ia < 0, lo - ia, ia)
    ib = np.where(ib < 0, lo - ib, ib)
    return np.abs(ia - ib)


def _interpreted(f):
    """The plain Python function under an njit one (itself when the JIT is disabled)."""
    return getattr(f, "py_func", f)


RNG = np.random.default_rng(20261213)


def test_sin_and_cos_are_within_1_ulp_up_to_100():
    tiny = np.logspace(-300, -1, 3_000)
    x = np.concatenate([RNG.uniform(-100.0, 100.0, 200_000), RNG.uniform(-1.0, 1.0, 50_000),
                        np.linspace(-100.0, 100.0, 20_001), tiny, -tiny, [0.0, -0.0, math.pi / 4, -math.pi / 4]])
    s, c = _sincos_many(x)
    assert ulps(s, np.sin(x)).max() <= 1
    assert ulps(c, np.cos(x)).max() <= 1


def test_near_the_zeros_of_sin_and_cos_the_error_is_absolute():
    """At x within a few ulp of k pi/2 (k != 0) the result is ~1e-16 or less and the Cody-Waite
    reduction's own error (pi/2 in three parts of 33 bits) is no longer below an ulp of it: there
    the bound is absolute, under 1e-29 for |x| <= 100. (The rotations of a step, |x| <= pi/4 for
    rotation limits up to 45 degrees, need no reduction; the headings are [0, 2 pi).)"""
    k = np.arange(-63, 64, dtype=np.float64)
    x = k * (math.pi / 2)
    x = np.concatenate([x, np.nextafter(x, math.inf), np.nextafter(x, -math.inf)])
    s, c = _sincos_many(x)
    assert np.abs(s - np.sin(x)).max() <= 1e-29 and np.abs(c - np.cos(x)).max() <= 1e-29


def test_sincos_of_zero_is_exactly_zero_and_one():
    """A rotation by 0 (a yaw output of 0, docs/model.md §12) leaves the frame as it is."""
    assert F.sincos(0.0) == (0.0, 1.0)


def test_tanh_is_within_2_ulp_up_to_30_and_exactly_one_beyond_20():
    x = np.concatenate([RNG.uniform(-30.0, 30.0, 200_000), RNG.uniform(-1.0, 1.0, 50_000),
                        np.linspace(-30.0, 30.0, 20_001), [0.625, -0.625, np.nextafter(0.625, 0.0), 1e-300, 0.0]])
    assert ulps(_tanh_many(x), np.tanh(x)).max() <= 2
    big = np.concatenate([np.linspace(20.0, 1000.0, 5_001), [1e10, 1e300, math.inf]])
    assert np.all(_tanh_many(big) == 1.0) and np.all(_tanh_many(-big) == -1.0)
    assert math.isnan(F.tanh(math.nan))


def test_atan2_is_within_2_ulp():
    y = np.concatenate([RNG.uniform(-1e3, 1e3, 200_000), RNG.uniform(-1e-3, 1e-3, 20_000)])
    x = np.concatenate([RNG.uniform(-1e3, 1e3, 200_000), RNG.uniform(-1.0, 1.0, 20_000)])
    a = RNG.uniform(-math.pi, math.pi, 100_000)  # on circles: every angle, near the octant edges too
    r = RNG.uniform(1e-3, 1e3, 100_000)
    y = np.concatenate([y, r * np.sin(a), [0.0, 1.0, -1.0, 1.0, 1.0, -1.0]])
    x = np.concatenate([x, r * np.cos(a), [1.0, 0.0, 0.0, 1.0, -1.0, -1.0]])
    want = np.arctan2(y, x)
    assert ulps(_atan2_many(y, x), want).max() <= 2


def test_atan2_special_cases():
    assert F.atan2(0.0, 0.0) == 0.0  # the origin: no angle, 0
    assert F.atan2(0.0, -1.0) == math.pi
    assert F.atan2(-0.0, -1.0) == math.pi  # -pi is taken to pi (the sensors' (-pi, pi], docs/model.md §3)
    assert F.atan2(1.0, 0.0) == math.pi / 2 and F.atan2(-1.0, 0.0) == -math.pi / 2
    assert F.atan2(0.0, 1.0) == 0.0 and F.atan2(1.0, 1.0) == math.pi / 4
    assert F.atan2(-1e-10, -1.0) > -math.pi  # just below the negative x axis: near -pi, above it


def test_atan2_never_returns_minus_pi():
    y = -RNG.uniform(0.0, 1e-17, 1000)  # so close below the negative x axis that the angle rounds to -pi
    assert np.all(_atan2_many(y, -np.ones_like(y)) > -math.pi)


def test_the_compiled_functions_equal_the_interpreted_ones_bit_for_bit():
    x = np.concatenate([RNG.uniform(-100.0, 100.0, 2_000), RNG.uniform(-1.0, 1.0, 500), [0.0, 0.625, 20.0, -20.0]])
    y = RNG.uniform(-10.0, 10.0, x.size)
    for v, w in zip(x, y, strict=True):
        v, w = float(v), float(w)
        assert F.sincos(v) == _interpreted(F.sincos)(v)
        assert F.tanh(v) == _interpreted(F.tanh)(v)
        assert F.atan2(w, v) == _interpreted(F.atan2)(w, v)
        assert F.sqrt(abs(v)) == math.sqrt(abs(v))
    s, c = _sincos_many(x)  # and inlined into a loop
    assert np.array_equal(s, [_interpreted(F.sincos)(float(v))[0] for v in x])
    assert np.array_equal(c, [_interpreted(F.sincos)(float(v))[1] for v in x])
    assert np.array_equal(_tanh_many(x), [_interpreted(F.tanh)(float(v)) for v in x])
    assert np.array_equal(_atan2_many(y, x), [_interpreted(F.atan2)(float(w), float(v)) for v, w in zip(x, y, strict=True)])
    assert math.isnan(F.sqrt(-1.0))


@settings(max_examples=300, deadline=None)
@given(st.floats(-1000.0, 1000.0, allow_nan=False))
def test_sin_and_cos_lie_on_the_unit_circle_and_atan2_gives_the_angle_back(x):
    s, c = F.sincos(x)
    assert abs(s * s + c * c - 1.0) <= 4e-16
    a = math.remainder(x, 2 * math.pi)  # the angle in [-pi, pi]
    back = F.atan2(s, c)
    assert -math.pi < back <= math.pi
    assert min(abs(back - a), 2 * math.pi - abs(back - a)) <= 1e-15 * max(1.0, abs(x))


normal = st.floats(-50.0, 50.0, allow_nan=False).filter(lambda v: v == 0.0 or abs(v) > 1e-200)


@settings(max_examples=300, deadline=None)
@given(normal, normal, st.integers(-60, 60))
def test_tanh_is_odd_and_atan2_ignores_the_scale(x, y, k):
    assert F.tanh(-x) == -F.tanh(x) and -1.0 <= F.tanh(x) <= 1.0
    scale = 2.0**k  # exact (nothing underflows): the same ratio, the same comparisons
    assert F.atan2(y * scale, x * scale) == F.atan2(y, x)
