"""Property-based checks of sensors, rotations and the individual file (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment
from mav.shared.individual import make_individual, parse_individual

angles = st.floats(-math.pi, math.pi, allow_nan=False)
coords = st.floats(-500, 500, allow_nan=False)


def frame(yaw, pitch, roll):
    f = np.array([0.0, 0.0, 1.0])
    u = np.array([0.0, 1.0, 0.0])
    r = np.cross(f, u)
    return K.rotate_scalar(*f, *u, *r, yaw, pitch, roll, True, True)


@settings(max_examples=300, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles, coords, coords, coords)
def test_inputs_stay_in_range_and_psi_mirrors(yaw, pitch, roll, dx, dy, dz):
    f0, f1, f2, u0, u1, u2, r0, r1, r2 = frame(yaw, pitch, roll)
    fu = np.array([f0, f1, f2])
    p = np.array([500.0, 300.0, 700.0])
    t = p + np.array([dx, dy, dz])
    c = K.sense_scalar(*p, f0, f1, f2, r1, u1, *t, False, math.tan(math.radians(1)), 15.0, 1897.4, math.pi, 0)
    d = K.sense_scalar(*p, f0, f1, f2, r1, u1, *t, True, math.tan(math.radians(1)), 15.0, 1897.4, math.pi, 0)
    assert all(-1.0 <= v <= 1.0 for v in c[:3]) and 0.0 <= c[3]
    assert all(v in (-1.0, 0.0, 1.0) for v in d[:3]) and d[3] in (0.0, 1.0)
    # discrete is the sign of continuous outside the dead band (and away from the +-180 wrap,
    # where rounding may put an angle of -180 + 1e-295 degrees on either side)
    for vc, vd in zip(c[:3], d[:3], strict=True):
        if abs(vc) * 180 > 1.0 + 1e-9 and abs(vc) < 1.0 - 1e-9:
            assert vd == math.copysign(1.0, vc)
    # mirror the target across the vertical plane through the nose: Psi changes sign
    h = np.array([fu[0], 0.0, fu[2]])
    if np.linalg.norm(h) > 1e-6 and math.hypot(dx, dz) > 1e-3:  # nearer, rounding of the offset decides the sign
        h /= np.linalg.norm(h)
        off = t - p
        side = np.cross(h, [0.0, 1.0, 0.0])
        mirrored = p + off - 2 * (off @ side) * side
        m = K.sense_scalar(*p, f0, f1, f2, r1, u1, *mirrored, False, 0.0, 15.0, 1897.4, math.pi, 0)
        if abs(abs(c[0]) - 1.0) > 1e-9:
            assert math.isclose(m[0], -c[0], abs_tol=1e-9)


@settings(max_examples=200, deadline=None)
@given(angles, angles, angles)
def test_a_rotation_keeps_the_frame_orthonormal_and_right_handed(yaw, pitch, roll):
    f0, f1, f2, u0, u1, u2, r0, r1, r2 = frame(yaw, pitch, roll)
    m = np.array([[f0, f1, f2], [u0, u1, u2], [r0, r1, r2]])
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.allclose(np.cross(m[0], m[1]), m[2], atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(allow_nan=False, allow_infinity=False, width=64), min_size=10, max_size=10))
def test_individual_files_round_trip_genes_exactly(genes):
    exp = Experiment(architecture=Architecture.from_number(1))
    ind = make_individual(exp, np.array(genes), generation=3)
    back = parse_individual(ind.model_dump_json())
    assert back.genome == [float(g) for g in genes]
    assert back == ind
