"""Element laws: invariants of the backlash, the push-only contact and the bilinear cam."""

import math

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
