"""The perturbations (docs/model.md §14): the rules every driver applies when ``Params.perturbed``.

Off by default (the paper's model, to the bit: no driver takes these paths then). On, a step
differs from the paper's in four ways, each a scenario field:

- the sensed angles and distance carry noise (``sense_noisy``, §14.1);
- the rotation flown lags the network's outputs (``lag``, §14.2);
- each epoch has its own rotation limit and speed (``epoch_factors``, §14.3);
- a steady wind and gusts drift the MAV (``epoch_factors``, ``gust``, ``drift``, §14.4).

Every draw is a pure function of (the epoch's seed, the step, a channel): a counter-based hash
(splitmix64, as the evasive target's stream ``step.epoch_uniform``, under a salt of its own), not a
generator's sequence, so an episode's perturbations are the same whichever lane, thread or driver
flies it, and a resumed run draws what it would have drawn.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, njit

from mav.shared.kernel.fmath import sincos
from mav.shared.kernel.step import encode, sense_pairs

_SALT = np.uint64(0xD1B54A32D192ED03)  # the perturbations' streams beside the target's (step.epoch_uniform)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_M8 = np.uint64(0xFF)
_INV_SD_TRI = 1.0 / math.sqrt(2.0 * (256.0 * 256.0 - 1.0) / 12.0)  # two uniforms on 256 levels

# Channels of a step's draws (a step t's counters are (t + 1) * N_CHANNELS + channel; each gives four
# deviates): the sensors' (azimuth, elevation, bank, distance) and the gusts' (x, y, z). The epoch's
# own draws are step -1's.
CH_SENSORS, CH_GUSTS = range(2)
CH_TURN, CH_SPEED, CH_WIND, CH_WIND_AZIMUTH = range(4)
N_CHANNELS = 8


@njit(cache=True, forceinline=True, error_model="numpy")
def _hash(seed, t, ch):
    """splitmix64 of the epoch's salted seed at step t's counter ``ch``: 64 random bits."""
    z = (seed ^ _SALT) + (np.uint64((t + 1) * N_CHANNELS + ch) + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


if config.DISABLE_JIT:
    _M64 = (1 << 64) - 1

    def _hash(seed, t, ch):  # noqa: F811 -- the interpreted twin: Python ints wrap explicitly
        """splitmix64 of the epoch's salted seed at step t's counter ``ch``: 64 random bits."""
        z = ((int(seed) ^ int(_SALT)) + ((t + 1) * N_CHANNELS + ch + 1) * int(_GOLDEN)) & _M64
        z = ((z ^ (z >> 30)) * int(_MIX1)) & _M64
        z = ((z ^ (z >> 27)) * int(_MIX2)) & _M64
        return np.uint64(z ^ (z >> 31))


@njit(cache=True, forceinline=True, error_model="numpy")
def uniform(seed, t, ch):
    """Uniform [0, 1) of step t's channel ``ch`` (§14)."""
    return float(_hash(seed, t, ch) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, forceinline=True, error_model="numpy")
def _deviate(z):
    """A deviate of unit variance from the low 16 bits of z: the sum of its two bytes (two uniforms
    on 256 levels: triangular), centred and scaled; bounded at +-sqrt(6) = +-2.45 (§14)."""
    q = (z & _M8) + ((z >> np.uint64(8)) & _M8)
    return (float(np.int64(q)) - 255.0) * _INV_SD_TRI


@njit(cache=True, forceinline=True, error_model="numpy")
def deviates(seed, t, ch):
    """Four deviates of unit variance of step t's channel ``ch``, one from each 16 bits of one hash
    (one hash a channel: a 64-bit product has no AVX2 instruction, and the hashes were most of the
    perturbed step's cost, §14.5)."""
    z = _hash(seed, t, ch)
    return _deviate(z), _deviate(z >> np.uint64(16)), _deviate(z >> np.uint64(32)), _deviate(z >> np.uint64(48))


@njit(cache=True, forceinline=True, error_model="numpy")
def epoch_factors(seed, p):
    """The epoch's own draws (§14.3, §14.4): (the rotation factor, the speed in GU per step, the
    steady wind's x and z)."""
    kt = 1.0 + p.turn_spread * (2.0 * uniform(seed, -1, CH_TURN) - 1.0)
    vs = p.speed_gu_per_step * (1.0 + p.speed_spread * (2.0 * uniform(seed, -1, CH_SPEED) - 1.0))
    w = p.wind_gu * uniform(seed, -1, CH_WIND)
    s, c = sincos(2.0 * math.pi * uniform(seed, -1, CH_WIND_AZIMUTH))
    return kt, vs, w * s, w * c


@njit(cache=True, forceinline=True, error_model="numpy")
def _turn(s, c, e):
    """The pair (s, c) of an angle turned by atan(e): (s + e c, c - e s), its length grown by
    sqrt(1 + e^2), which neither atan2 nor the discrete inputs' sign tests see (no sin or cos)."""
    return s + e * c, c - e * s


@njit(cache=True, forceinline=True, error_model="numpy")
def sense_noisy(seed, t, px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz, discrete, tan_db, radius, dist_div,
                angle_div, roll_code, noise_tan, noise_gu):
    """``step.sense_scalar`` at step t with the sensor noise of §14.1: each angle plus atan(``noise_tan``
    times a deviate) (noise_tan = tan(sigma)), the distance plus ``noise_gu`` times one (at least 0),
    then encoded as always. Returns (x0, x1, x2, x3, d), d the true distance (the end unit's hit is
    decided on it)."""
    ps, pc, ts, tc, rs, rc, d = sense_pairs(px, py, pz, f0, f1, f2, r1, u1, tx, ty, tz)
    za, ze, zb, zd = deviates(seed, t, CH_SENSORS)
    ps, pc = _turn(ps, pc, noise_tan * za)
    ts, tc = _turn(ts, tc, noise_tan * ze)
    rs, rc = _turn(rs, rc, noise_tan * zb)
    dn = max(0.0, d + noise_gu * zd)
    x0, x1, x2, x3 = encode(ps, pc, ts, tc, rs, rc, dn, discrete, tan_db, radius, dist_div, angle_div, roll_code)
    return x0, x1, x2, x3, d


@njit(cache=True, forceinline=True, error_model="numpy")
def lag(y, o, alpha):
    """The rotation flown after the lag of §14.2: y moves by ``alpha`` of the way to the output o."""
    return y + alpha * (o - y)


@njit(cache=True, forceinline=True, error_model="numpy")
def gust(seed, t, gx, gy, gz, p):
    """Step t's gusts (§14.4), a first-order autoregression per axis from (gx, gy, gz)."""
    zx, zy, zz, _ = deviates(seed, t, CH_GUSTS)
    return p.gust_a * gx + p.gust_b * zx, p.gust_a * gy + p.gust_b * zy, p.gust_a * gz + p.gust_b * zz


@njit(cache=True, forceinline=True, error_model="numpy")
def drift(o, f, vs, w):
    """A coordinate after a move of ``vs`` along the new forward f in the wind w (§14.3, §14.4)."""
    return o + vs * f + w


@njit(cache=True, forceinline=True, error_model="numpy")
def lag_outputs(ly, lp, lr, yo, po, ro, alpha, has_pitch, has_roll):
    """The lag's state (the rotation outputs flown, §14.2) after the outputs (yo, po, ro): pitch and
    roll only for an architecture that has them (0 otherwise). Every driver calls it."""
    return (lag(ly, yo, alpha), lag(lp, po, alpha) if has_pitch else 0.0,
            lag(lr, ro, alpha) if has_roll else 0.0)


@njit(cache=True, forceinline=True, error_model="numpy")
def move(seed, t, ox, oy, oz, f0, f1, f2, vs, swx, swz, gx, gy, gz, p):
    """Step t's move (§14.3, §14.4): the gusts after (gx, gy, gz), and the position after a move from
    (ox, oy, oz) of the epoch's speed ``vs`` along the new forward f in the steady wind (swx, 0, swz)
    and the gusts: (px, py, pz, gx, gy, gz). Every driver calls it."""
    gx, gy, gz = gust(seed, t, gx, gy, gz, p)
    return drift(ox, f0, vs, swx + gx), drift(oy, f1, vs, gy), drift(oz, f2, vs, swz + gz), gx, gy, gz
