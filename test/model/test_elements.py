"""Element laws: invariants of the backlash, the push-only contact and the bilinear cam."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.model.elements import backlash_torque, cam_torque

d_ = st.floats(-0.05, 0.05, allow_nan=False)
v_ = st.floats(-50.0, 50.0, allow_nan=False)
g_ = st.floats(1e-5, 5e-3)


@settings(max_examples=300, deadline=None)
@given(d_, v_, g_)
def test_backlash_only_pushes_and_is_odd(delta, ddelta, g):
    t, gap = backlash_torque(delta, ddelta, 391.0, 0.05, g)
    assert gap == (abs(delta) <= g / 2)
    if gap:
        assert t == 0.0
    else:
        assert t * delta >= 0.0  # a contact never pulls
    t2, _ = backlash_torque(-delta, -ddelta, 391.0, 0.05, g)
    assert t2 == -t


@settings(max_examples=200, deadline=None)
@given(d_, v_)
def test_zero_backlash_is_linear_spring_damper(delta, ddelta):
    t, gap = backlash_torque(delta, ddelta, 391.0, 0.05, 0.0)
    assert not gap
    assert math.isclose(t, 391.0 * delta + 0.05 * ddelta, rel_tol=1e-12, abs_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.floats(1e-6, 0.01), st.floats(-1.0, 1.0))
def test_cam_is_stiffer_on_the_rise_side(delta, ddelta):
    hi = cam_torque(delta, ddelta, 22346.0, 51498.0, 1.2e-4, 0.0)
    lo = cam_torque(-delta, -ddelta, 22346.0, 51498.0, 1.2e-4, 0.0)
    assert math.isclose(hi, 51498.0 * (delta + 1.2e-4 * ddelta), rel_tol=1e-12)
    assert math.isclose(lo, -22346.0 * (delta + 1.2e-4 * ddelta), rel_tol=1e-12)


angle_ = st.floats(0.0, 2 * math.pi, exclude_max=True, allow_nan=False)


def _window(lo: float, hi: float):
    import numpy as np

    from ked_twin.model import dynamics as d
    p = np.zeros(d.NP)
    p[d.PL_T], p[d.PL_FROM], p[d.PL_TO] = 1.0, lo, hi
    return p


@settings(max_examples=200, deadline=None)
@given(angle_, angle_, st.integers(50, 2000), angle_)
def test_window_share_tiles_the_window(lo, hi, n, phase):
    """Steps tiling one turn carry exactly the window's width between them (an edge inside a
    step counts its share), each share in [0, 1], whatever the window's wrap and the steps'
    phase; a step wholly inside or outside is 1 or 0."""
    from ked_twin.model.dynamics import window_share
    p = _window(lo, hi)
    h = 2 * math.pi / n
    shares = [window_share(p, phase + k * h, h) for k in range(n)]
    width = (hi - lo) % (2 * math.pi)
    assert all(0.0 <= s <= 1.0 for s in shares)
    assert math.isclose(sum(shares) * h, width, abs_tol=1e-9)
    for k, s in enumerate(shares):
        a = (phase + k * h - lo) % (2 * math.pi)  # the step's ends from the window's start
        b = a + h
        if b <= width:
            assert s == pytest.approx(1.0, abs=1e-9)
        elif a >= width and b <= 2 * math.pi:
            assert s == pytest.approx(0.0, abs=1e-9)
