"""The plant's compiled core: cam law, element laws, the right-hand side, fixed-step RK4.

Everything numba compiles lives in this one file (numba caches a function by its own file,
so a kernel inlining code from another file could keep a stale copy).

State y = [alpha1, alpha2, beta3, gamma4, gamma5, and their rates] (rad, rad/s), MODEL.md.
The machine and speed are packed in a float vector P (indices below), the cam law in a table
SEG (one row a segment) and the effects in a table FX (one row an effect that adds physics).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi

# P: the machine, the speed and the numerical options
(P_J1, P_J2, P_J3, P_J4, P_J5, P_K1, P_K2, P_K3L, P_K3H, P_K4, P_K5, P_Q, P_TAUB,
 P_G1, P_G2, P_G3, P_G4, P_MFB1, P_MFB2, P_MFB4, P_MF1, P_MF2, P_MF3, P_MF4,
 P_OMEGA, P_VS, P_MESH_ANGLE, P_MESH_RATE) = range(28)
N_P = 28

# SEG columns: from (rad), to (rad), kind, lift_from (rad), lift_to (rad)
SEG_DWELL, SEG_MODTRAP = 0.0, 1.0

# FX rows: code, a, b, c
FX_RIPPLE = 1.0      # amplitude rad, order, phase rad
FX_UNBALANCE = 2.0   # torque N m, phase rad
FX_LOAD = 3.0        # torque N m, from rad, span rad (camshaft angle of the cycle)
FX_BUMP = 4.0        # height rad, centre rad, width rad
FX_MESH = 5.0        # element (1, 2, 4), amplitude rad, teeth

# modified trapezoid, normalized: s(0) = 0, s(1) = 1; peak s'' = _A (= 4.888)
_W = 4.0 * math.pi
_A = 1.0 / (1.0 / _W + 0.125)


@njit(cache=True, error_model="numpy")
def modtrap(x: float) -> tuple[float, float, float]:
    """Normalized modified trapezoid at x in [0, 1]: (s, s', s'')."""
    A, w = _A, _W
    v2 = A / w + 0.25 * A             # s' at x = 3/8 (and 5/8)
    s1 = A / (8.0 * w) - A / (w * w)  # s at 1/8
    s2 = s1 + A / (4.0 * w) + A / 32.0
    s3 = s2 + 0.25 * v2 + 2.0 * A / (w * w)
    s4 = s3 + 0.25 * v2 - A / 32.0
    if x < 0.125:
        return (A / w) * (x - math.sin(w * x) / w), (A / w) * (1.0 - math.cos(w * x)), \
            A * math.sin(w * x)
    if x < 0.375:
        u = x - 0.125
        return s1 + (A / w) * u + 0.5 * A * u * u, A / w + A * u, A
    if x < 0.625:
        u = x - 0.375
        return s2 + v2 * u + (A / (w * w)) * (1.0 - math.cos(w * u)), \
            v2 + (A / w) * math.sin(w * u), A * math.cos(w * u)
    if x < 0.875:
        u = x - 0.625
        return s3 + v2 * u - 0.5 * A * u * u, v2 - A * u, -A
    u = x - 0.875
    return s4 + (A / w) * u - (A / (w * w)) * (1.0 - math.cos(w * u)), \
        A / w - (A / w) * math.sin(w * u), -A * math.cos(w * u)


@njit(cache=True, error_model="numpy")
def cam(a2: float, SEG: np.ndarray, FX: np.ndarray) -> tuple[float, float, float]:
    """Cam law at camshaft angle a2 (rad): B (rad), tau_c = dB/da2, dtau_c (1/rad)."""
    x = a2 - TWO_PI * math.floor(a2 / TWO_PI)
    n = SEG.shape[0]
    i = 0
    while i < n - 1 and x >= SEG[i, 1]:
        i += 1
    lo, hi = SEG[i, 0], SEG[i, 1]
    l0, l1 = SEG[i, 3], SEG[i, 4]
    if SEG[i, 2] == SEG_DWELL:
        B, tc, dtc = l0, 0.0, 0.0
    else:
        L = hi - lo
        u = (x - lo) / L
        u = min(max(u, 0.0), 1.0)
        s, ds, dds = modtrap(u)
        B = l0 + (l1 - l0) * s
        tc = (l1 - l0) * ds / L
        dtc = (l1 - l0) * dds / (L * L)
    for r in range(FX.shape[0]):
        if FX[r, 0] == FX_BUMP:
            h, c, w = FX[r, 1], FX[r, 2], FX[r, 3]
            d = a2 - c
            d = d - TWO_PI * math.floor((d + math.pi) / TWO_PI)  # in [-pi, pi)
            if abs(d) < 0.5 * w:
                k = TWO_PI / w
                B += 0.5 * h * (1.0 + math.cos(k * d))
                tc += -0.5 * h * k * math.sin(k * d)
                dtc += -0.5 * h * k * k * math.cos(k * d)
    return B, tc, dtc


@njit(cache=True, error_model="numpy")
def sat(x: float) -> float:
    """tanh(x), exactly +-1 in double precision beyond |x| = 20 (skips the call there)."""
    if x > 20.0:
        return 1.0
    if x < -20.0:
        return -1.0
    return math.tanh(x)


@njit(cache=True, error_model="numpy")
def element(delta: float, ddelta: float, k: float, c: float, g: float, mfb: float,
            v_s: float) -> float:
    """Torque (N m) of an element: spring-damper, or backlash g with traverse friction mfb.

    In contact (|delta| > g/2) k*(delta -+ g/2) + c*ddelta, clamped to 0 where it would
    pull; inside the backlash mfb*tanh(ddelta/v_s). g = 0: plain k*delta + c*ddelta.
    """
    if g <= 0.0:
        return k * delta + c * ddelta
    half = 0.5 * g
    if delta > half:
        T = k * (delta - half) + c * ddelta
        return T if T > 0.0 else 0.0
    if delta < -half:
        T = k * (delta + half) + c * ddelta
        return T if T < 0.0 else 0.0
    if mfb > 0.0:
        return mfb * sat(ddelta / v_s)
    return 0.0


@njit(cache=True, error_model="numpy")
def input_motion(t: float, P: np.ndarray, FX: np.ndarray) -> tuple[float, float]:
    """alpha0 (rad) and dalpha0 (rad/s) at time t (s)."""
    om = P[P_OMEGA]
    a0 = om * t
    v0 = om
    for r in range(FX.shape[0]):
        if FX[r, 0] == FX_RIPPLE:
            amp, order, ph = FX[r, 1], FX[r, 2], FX[r, 3]
            a0 += amp * math.sin(order * om * t + ph)
            v0 += amp * order * om * math.cos(order * om * t + ph)
    return a0, v0


@njit(cache=True, error_model="numpy")
def rhs(t: float, y: np.ndarray, P: np.ndarray, SEG: np.ndarray, FX: np.ndarray,
        dy: np.ndarray) -> None:
    """dy/dt of the 10-state ODE at (t, y), written into dy; friction tanh(v/v_s)."""
    a1, a2, b3, g4, g5 = y[0], y[1], y[2], y[3], y[4]
    v1, v2, v3, v4, v5 = y[5], y[6], y[7], y[8], y[9]
    q, taub, vs = P[P_Q], P[P_TAUB], P[P_VS]
    a0, v0 = input_motion(t, P, FX)
    B, tc, _ = cam(a2, SEG, FX)
    d1, dd1 = a0 - a1, v0 - v1
    d2, dd2 = a1 - a2, v1 - v2
    d3, dd3 = B - b3, tc * v2 - v3
    d4, dd4 = taub * b3 - g4, taub * v3 - v4
    d5, dd5 = g4 - g5, v4 - v5
    T6 = 0.0   # extra torque on J5
    for r in range(FX.shape[0]):
        code = FX[r, 0]
        if code == FX_MESH:
            el, amp, teeth = int(FX[r, 1]), FX[r, 2], FX[r, 3]
            if el == 1:
                ang, rate = a0, v0
            elif el == 2:
                ang, rate = a1, v1
            else:
                ang, rate = b3, v3            # the follower pulley itself
                if P[P_MESH_ANGLE] < 0.5:
                    ang, rate = taub * b3, taub * v3  # its angle reduced to the rocker axis
            e = amp * math.sin(teeth * ang)
            de = amp * teeth * math.cos(teeth * ang) * rate if P[P_MESH_RATE] > 0.5 else 0.0
            if el == 1:
                d1 += e
                dd1 += de
            elif el == 2:
                d2 += e
                dd2 += de
            else:
                d4 += e
                dd4 += de
        elif code == FX_UNBALANCE:
            T6 -= FX[r, 1] * math.sin(g5 + FX[r, 2])
        elif code == FX_LOAD:
            x = a2 - FX[r, 2]
            x = x - TWO_PI * math.floor(x / TWO_PI)
            if x < FX[r, 3]:
                T6 -= FX[r, 1] * sat(v5 / vs)
    k3 = P[P_K3H] if d3 >= 0.0 else P[P_K3L]
    T1 = element(d1, dd1, P[P_K1], q * P[P_K1], P[P_G1], P[P_MFB1], vs)
    T2 = element(d2, dd2, P[P_K2], q * P[P_K2], P[P_G2], P[P_MFB2], vs)
    T3 = element(d3, dd3, k3, q * k3, P[P_G3], 0.0, vs)
    T4 = element(d4, dd4, P[P_K4], q * P[P_K4], P[P_G4], P[P_MFB4], vs)
    T5 = element(d5, dd5, P[P_K5], q * P[P_K5], 0.0, 0.0, vs)
    dy[0], dy[1], dy[2], dy[3], dy[4] = v1, v2, v3, v4, v5
    dy[5] = (T1 - T2 - P[P_MF1] * sat(v1 / vs)) / P[P_J1]
    dy[6] = (T2 - tc * T3 - P[P_MF2] * sat(v2 / vs)) / P[P_J2]
    dy[7] = (T3 - taub * T4 - P[P_MF3] * sat(v3 / vs)) / P[P_J3]
    dy[8] = (T4 - T5 - P[P_MF4] * sat(v4 / vs)) / P[P_J4]
    dy[9] = (T5 + T6) / P[P_J5]


@njit(cache=True, error_model="numpy")
def _rk4(t, y, h, P, SEG, FX, k1, k2, k3, k4, tmp, out):
    """One classical RK4 step of size h from (t, y) into out; k1 = f(t, y) given."""
    for i in range(10):
        tmp[i] = y[i] + 0.5 * h * k1[i]
    rhs(t + 0.5 * h, tmp, P, SEG, FX, k2)
    for i in range(10):
        tmp[i] = y[i] + 0.5 * h * k2[i]
    rhs(t + 0.5 * h, tmp, P, SEG, FX, k3)
    for i in range(10):
        tmp[i] = y[i] + h * k3[i]
    rhs(t + h, tmp, P, SEG, FX, k4)
    for i in range(10):
        out[i] = y[i] + h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0


@njit(cache=True, error_model="numpy")
def _crossing(a, va, b, vb, h, thr):
    """Instant in [0, h] where the cubic Hermite through (a, va), (b, vb) reaches thr."""
    s = (thr - a) / (b - a) if b != a else 0.5
    s = min(max(s, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(30):
        s2, s3 = s * s, s * s * s
        H = ((2 * s3 - 3 * s2 + 1) * a + (s3 - 2 * s2 + s) * h * va + (-2 * s3 + 3 * s2) * b
             + (s3 - s2) * h * vb) - thr
        dH = ((6 * s2 - 6 * s) * a + (3 * s2 - 4 * s + 1) * h * va + (-6 * s2 + 6 * s) * b
              + (3 * s2 - 2 * s) * h * vb)
        if H > 0:
            hi = s
        else:
            lo = s
        sn = s - H / dH if dH != 0 else 0.5 * (lo + hi)
        if not (lo <= sn <= hi):
            sn = 0.5 * (lo + hi)
        if abs(sn - s) < 1e-14:
            s = sn
            break
        s = sn
    return s * h


@njit(cache=True, error_model="numpy")
def advance(y: np.ndarray, t0: float, h: float, n: int, P: np.ndarray, SEG: np.ndarray,
            FX: np.ndarray, ts: np.ndarray, out: np.ndarray, tacho_off: float,
            cross: np.ndarray) -> int:
    """n RK4 steps of size h from (t0, y); y is overwritten with the end state.

    ts: sorted sample instants in [t0, t0 + n*h]; out[j, :10] = state, out[j, 10:] =
    accelerations at ts[j] (a partial RK4 step from the grid point before it).
    cross: instants where alpha2 rises through tacho_off + 2*pi*k; returns how many.
    """
    k1 = np.empty(10)
    k2 = np.empty(10)
    k3 = np.empty(10)
    k4 = np.empty(10)
    tmp = np.empty(10)
    yn = np.empty(10)
    ys = np.empty(10)
    ds = np.empty(10)
    j = 0
    ns = ts.shape[0]
    nc = 0
    thr = tacho_off + TWO_PI * (math.floor((y[1] - tacho_off) / TWO_PI) + 1.0)
    for i in range(n):
        t = t0 + i * h
        rhs(t, y, P, SEG, FX, k1)
        while j < ns and ts[j] < t + h:
            dt = ts[j] - t
            if dt <= 0.0:
                for m in range(10):
                    ys[m] = y[m]
                    ds[m] = k1[m]
            else:
                _rk4(t, y, dt, P, SEG, FX, k1, k2, k3, k4, tmp, ys)
                rhs(ts[j], ys, P, SEG, FX, ds)
            for m in range(10):
                out[j, m] = ys[m]
            for m in range(5):
                out[j, 10 + m] = ds[5 + m]
            j += 1
        _rk4(t, y, h, P, SEG, FX, k1, k2, k3, k4, tmp, yn)
        if yn[1] >= thr:
            kb = math.floor((yn[1] - tacho_off) / TWO_PI)
            if nc < cross.shape[0]:
                cross[nc] = t + _crossing(y[1], y[6], yn[1], yn[6], h, tacho_off + TWO_PI * kb)
                nc += 1
            thr = tacho_off + TWO_PI * (kb + 1.0)
        elif yn[1] < thr - TWO_PI:  # the camshaft ran backwards through a threshold
            thr -= TWO_PI
        for m in range(10):
            y[m] = yn[m]
    # samples exactly at the end
    tend = t0 + n * h
    while j < ns and ts[j] <= tend + 1e-12:
        rhs(tend, y, P, SEG, FX, ds)
        for m in range(10):
            out[j, m] = y[m]
        for m in range(5):
            out[j, 10 + m] = ds[5 + m]
        j += 1
    return nc


@njit(cache=True, error_model="numpy")
def accelerations(t: float, y: np.ndarray, P: np.ndarray, SEG: np.ndarray,
                  FX: np.ndarray) -> np.ndarray:
    """The five accelerations (rad/s^2) at (t, y)."""
    dy = np.empty(10)
    rhs(t, y, P, SEG, FX, dy)
    return dy[5:].copy()
