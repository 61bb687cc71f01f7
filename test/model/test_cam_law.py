"""Cam laws: textbook peak coefficients, boundary conditions, continuity, the table kernel."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.model.cam_law import LAWS, CamLaw, Segment
from ked_twin.model.dynamics import cam_coefficients, cam_eval
from ked_twin.model.machine import nominal

U = np.linspace(0.0, 1.0, 200001)

# (law, Cv = max s', Ca = max |s''|): Norton, Design of Machinery; Rothbart, Cam Design Handbook
TEXTBOOK = [
    ("modified_trapezoid", 2.0, 4.888),
    ("modified_sine", 1.760, 5.528),
    ("cycloidal", 2.0, 2 * math.pi),
    ("poly345", 1.875, 5.774),
    ("poly4567", 2.1875, 7.5107),
]


@pytest.mark.parametrize("name,cv,ca", TEXTBOOK)
def test_peak_coefficients(name, cv, ca):
    _s, v, a, _ = LAWS[name].eval(U)
    assert v.max() == pytest.approx(cv, rel=2e-3)
    assert np.abs(a).max() == pytest.approx(ca, rel=2e-3)


@pytest.mark.parametrize("name", list(LAWS))
def test_dwell_rise_dwell_boundaries(name):
    s, v, a, _ = LAWS[name].eval(np.array([0.0, 1.0]))
    assert s[0] == pytest.approx(0.0, abs=1e-12) and s[1] == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(v, 0.0, atol=1e-9) and np.allclose(a, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", list(LAWS))
def test_derivatives_are_consistent(name):
    """s' and s'' are the derivatives of s (no sign or factor slip inside a piece)."""
    s, v, a, _ = LAWS[name].eval(U)
    du = U[1] - U[0]
    assert np.allclose(np.gradient(s, du)[1:-1], v[1:-1], atol=1e-4)
    assert np.allclose(np.gradient(v, du)[1:-1], a[1:-1], atol=1e-3 * np.abs(a).max())


def test_nominal_law_continuous_and_periodic():
    law = nominal().cam_law
    a2 = np.linspace(0, 2 * math.pi, 72001)
    B, tc, _dtc = law.evaluate(a2)
    assert B[0] == pytest.approx(B[-1])
    # continuity across every joint: no jump in B or tau_c bigger than one grid step allows
    assert np.abs(np.diff(B)).max() < 1e-3
    assert np.abs(np.diff(tc)).max() < 2e-2
    lo, hi = law.tau_c_range
    assert lo == pytest.approx(-0.828, abs=0.003) and hi == pytest.approx(0.735, abs=0.003)


@settings(max_examples=60, deadline=None)
@given(st.floats(-20.0, 20.0, allow_nan=False))
def test_table_interpolation_matches_analytic(a2):
    law = nominal().cam_law
    tab = cam_coefficients(law.table())
    B, tc = cam_eval(tab, a2)
    Be, tce, _ = law.evaluate(np.array([a2]))
    assert pytest.approx(Be[0], abs=1e-9) == B
    assert tc == pytest.approx(tce[0], abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(list(LAWS)), st.floats(10.0, 170.0), st.floats(-1.0, 1.0))
def test_segment_scaling(name, width, lift):
    """A segment of width beta (deg) and lift h peaks at tau_c = Cv * h / beta."""
    law = CamLaw((Segment(name, 0.0, width, 0.0, lift), Segment(name, width, 360.0, lift, 0.0)))
    _, tc, _ = law.evaluate(np.radians(np.linspace(0, width, 5001, endpoint=False)))
    _s, v, _, _ = LAWS[name].eval(U)
    assert np.abs(tc).max() == pytest.approx(v.max() * abs(lift) / math.radians(width),
                                             rel=2e-3, abs=1e-12)
