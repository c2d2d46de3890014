"""The kernel's own sin, cos, tanh and atan2: branch-free polynomials, the same bits on every path.

A vectorised loop may not call libm, and a vectoriser replaces libm's functions with approximations
of its own; an episode must come out the same whichever lane, thread or build runs it
(docs/model.md §12). So the kernel computes its transcendental functions itself, from +, -, *, /,
sqrt, floor and comparisons only (each correctly rounded in IEEE double, on every path), and
nothing else in mav's model calls libm for them: the scalar drivers, the lane drivers, the
per-step envs, the readable reference of the tests (which calls these same functions
interpreted) and the C port of ``benchmarks/`` (which carries a line-by-line copy).

The constants are fdlibm's (sin, cos, exp) and Cephes' (tanh, atan) minimax coefficients; within
the ranges the model uses each function is within 2 ulp of the correctly rounded value (a test
measures it against libm). ``sqrt`` is LLVM's square root, correctly rounded like libm's but free
of errno, so that it vectorises. ``np.floor`` (not ``math.floor``, which numba rounds to an
integer) keeps every value a float. Selections are written as ``a if c else b`` on values computed on both
sides, which LLVM turns into vector blends.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, njit

# --- sin and cos: x = q pi/2 + r, |r| <= pi/4 (Cody-Waite, three parts of pi/2), then fdlibm's
# kernels on r and the quadrant q mod 4. Exact reduction for |x| < 2**20 pi/2.
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1 = 1.57079632673412561417e00  # the first 33 bits of pi/2
_PIO2_2 = 6.07710050630396597660e-11  # the next 33
_PIO2_3 = 2.02226624871116645580e-21  # the next 33
_S1 = -1.66666666666666324348e-01
_S2 = 8.33333333332248946124e-03
_S3 = -1.98412698298579493134e-04
_S4 = 2.75573137070700676789e-06
_S5 = -2.50507602534068634195e-08
_S6 = 1.58969099521155010221e-10
_C1 = 4.16666666666666019037e-02
_C2 = -1.38888888888741095749e-03
_C3 = 2.48015872894767294178e-05
_C4 = -2.75573143513906633035e-07
_C5 = 2.08757232129817482790e-09
_C6 = -1.13596475577881948265e-11


@njit(cache=True, forceinline=True, error_model="numpy")
def sincos(x):
    """(sin x, cos x) for |x| < 1.6e6."""
    q = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - q * _PIO2_1) - q * _PIO2_2) - q * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6))))))
    n = q - 4.0 * np.floor(q * 0.25)  # the quadrant, 0-3
    odd = n == 1.0 or n == 3.0
    sv = c if odd else s
    cv = s if odd else c
    sv = -sv if n >= 2.0 else sv
    cv = -cv if n == 1.0 or n == 2.0 else cv
    return sv, cv


# --- exp(y) for 0 <= y <= 40 (tanh's range): y = k ln2 + r, |r| <= ln2 / 2, a degree-13 Taylor
# polynomial of e**r, times 2**k built by squaring (k <= 58: exact powers of two).
_LN2_HI = 6.93147180369123816490e-01
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00


@njit(cache=True, forceinline=True, error_model="numpy")
def _pow2(k):
    """2**k for a whole k in [0, 63], exactly, by binary powers (no bit casts, no table)."""
    p = 1.0
    b = 2.0
    for _ in range(6):
        h = np.floor(k * 0.5)
        p = p * b if k - 2.0 * h == 1.0 else p
        b = b * b
        k = h
    return p


@njit(cache=True, forceinline=True, error_model="numpy")
def _exp_small(y):
    """e**y for 0 <= y <= 40."""
    k = np.floor(y * _INV_LN2 + 0.5)
    r = (y - k * _LN2_HI) - k * _LN2_LO
    e = 1.0 / 6227020800.0
    e = e * r + 1.0 / 479001600.0
    e = e * r + 1.0 / 39916800.0
    e = e * r + 1.0 / 3628800.0
    e = e * r + 1.0 / 362880.0
    e = e * r + 1.0 / 40320.0
    e = e * r + 1.0 / 5040.0
    e = e * r + 1.0 / 720.0
    e = e * r + 1.0 / 120.0
    e = e * r + 1.0 / 24.0
    e = e * r + 1.0 / 6.0
    e = e * r + 0.5
    e = e * r + 1.0
    e = e * r + 1.0
    return e * _pow2(k)


# --- tanh: Cephes' rational form below 0.625, 1 - 2 / (e**2|x| + 1) above, +-1 from 20 on.
_TP0 = -9.64399179425052238628e-01
_TP1 = -9.92877231001918586564e01
_TP2 = -1.61468768441708447952e03
_TQ0 = 1.12811678491632931402e02
_TQ1 = 2.23548839060100448583e03
_TQ2 = 4.84406305325125486048e03


@njit(cache=True, forceinline=True, error_model="numpy")
def tanh(x):
    """tanh x (NaN gives NaN)."""
    a = abs(x)
    s = x * x
    small = x + x * s * ((_TP0 * s + _TP1) * s + _TP2) / (((s + _TQ0) * s + _TQ1) * s + _TQ2)
    big = 1.0 - 2.0 / (_exp_small(min(2.0 * a, 40.0)) + 1.0)
    big = -big if x < 0.0 else big
    return small if a < 0.625 else big


# --- atan2: t = min(|x|, |y|) / max(|x|, |y|) in [0, 1]; Cephes' atan on t (directly up to 0.66,
# through (t - 1) / (t + 1) above); then the octant.
_AP0 = -8.750608600031904122785e-01
_AP1 = -1.615753718733365076637e01
_AP2 = -7.500855792314704667340e01
_AP3 = -1.228866684490136173410e02
_AP4 = -6.485021904942025371773e01
_AQ0 = 2.485846490142306297962e01
_AQ1 = 1.650270098316988542046e02
_AQ2 = 4.328810604912902668951e02
_AQ3 = 4.853903996359136964868e02
_AQ4 = 1.945506571482613964425e02
_PIO4 = 7.85398163397448309616e-01
_PIO2 = 1.57079632679489661923e00
_PI = 3.14159265358979323846e00
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - _PIO2


@njit(cache=True, forceinline=True, error_model="numpy")
def atan2(y, x):
    """The angle of (x, y) in (-pi, pi]: atan2 with -pi taken to pi (the sensors' convention,
    docs/model.md §3), and 0 at the origin."""
    ax = abs(x)
    ay = abs(y)
    hi = max(ax, ay)
    lo = min(ax, ay)
    t = lo / hi if hi > 0.0 else 0.0
    upper = t > 0.66
    v = (t - 1.0) / (t + 1.0) if upper else t
    z = v * v
    p = (((_AP0 * z + _AP1) * z + _AP2) * z + _AP3) * z + _AP4
    q = ((((z + _AQ0) * z + _AQ1) * z + _AQ2) * z + _AQ3) * z + _AQ4
    a = v + v * (z * p / q)
    a = (_PIO4 + (a + 0.5 * _MOREBITS)) if upper else a
    a = (_PIO2 - a) + _MOREBITS if ay > ax else a
    a = (_PI - a) + 2.0 * _MOREBITS if x < 0.0 else a
    a = -a if y < 0.0 else a
    return _PI if a <= -_PI else a  # a y just below the negative x axis rounds to -pi: take it to +pi


if config.DISABLE_JIT:

    def sqrt(x):
        """The correctly rounded square root (NaN below 0)."""
        return math.sqrt(x) if x >= 0.0 else math.nan

else:
    from llvmlite import ir
    from numba.core import types
    from numba.extending import intrinsic

    @intrinsic
    def _llvm_sqrt(typingctx, x):
        sig = types.float64(types.float64)

        def codegen(context, builder, signature, args):
            fn = builder.module.declare_intrinsic("llvm.sqrt", [ir.DoubleType()])
            return builder.call(fn, args)

        return sig, codegen

    @njit(cache=True, forceinline=True, error_model="numpy")
    def sqrt(x):
        """The correctly rounded square root, as LLVM's sqrt intrinsic: unlike libm's (which may
        set errno) it vectorises."""
        return _llvm_sqrt(x)
