"""Element laws of MODEL.md: backlash with traverse friction, the bilinear cam, the push-only clamp.

Each law gives the elastic-plus-viscous torque T (N m) of an element from its deflection
delta (rad) and deflection rate ddelta (rad/s), and says whether the element is traversing
its backlash (then only friction carries torque; the integrator resolves that friction as a
set-valued law, the reference path with a regularized sign). Compiled with numba so the
integration kernel inlines them; they are plain callables from Python too.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True, inline="always", error_model="numpy")
def backlash_torque(delta: float, ddelta: float, k: float, c: float,
                    g: float) -> tuple[float, bool]:
    """(T, in_gap) of a spring-damper with a dead zone of total width g (rad).

    g = 0 gives the plain spring-damper, which pulls as well as pushes. With g > 0 a contact can
    only push: where k*(delta - sign*g/2) + c*ddelta has the sign opposite to delta, T = 0.
    """
    if g <= 0.0:
        return k * delta + c * ddelta, False
    h = 0.5 * g
    if delta > h:
        t = k * (delta - h) + c * ddelta
        return (t if t > 0.0 else 0.0), False
    if delta < -h:
        t = k * (delta + h) + c * ddelta
        return (t if t < 0.0 else 0.0), False
    return 0.0, True


@njit(cache=True, inline="always", error_model="numpy")
def cam_torque(delta3: float, ddelta3: float, k3_low: float, k3_high: float, q: float,
               g3: float) -> float:
    """T3 of the cam element: k3_high when delta3 >= 0, else k3_low; backlash g3, no friction."""
    k = k3_high if delta3 >= 0.0 else k3_low
    t, _ = backlash_torque(delta3, ddelta3, k, q * k, g3)
    return t


@njit(cache=True, inline="always", error_model="numpy")
def smooth_sign(v: float, v_s: float) -> float:
    """tanh(v / v_s): the regularized sign of the reference path (v_s in rad/s)."""
    return math.tanh(v / v_s)
