"""The Wilson score interval that `mav evaluate` and the reports print (docs/model.md §8)."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from mav.shared.stats import wilson_interval


def test_known_values_and_exact_ends():
    assert wilson_interval(0, 200) == (0.0, wilson_interval(0, 200)[1])  # exactly 0, no 1.7e-18 residue
    assert wilson_interval(200, 200)[1] == 1.0
    lo, hi = wilson_interval(50, 100)
    assert math.isclose(lo, 0.4038, abs_tol=1e-4) and math.isclose(hi, 0.5962, abs_tol=1e-4)
    assert math.isclose(wilson_interval(0, 200)[1], 0.018845, abs_tol=1e-6)
    assert wilson_interval(0, 0) == (0.0, 1.0)


@given(st.integers(1, 100_000), st.data())
def test_the_interval_holds_the_rate_and_stays_in_0_1(n, data):
    k = data.draw(st.integers(0, n))
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    assert (lo == 0.0) == (k == 0) and (hi == 1.0) == (k == n)
