"""The five equations of motion of MODEL.md, with the hooks effects plug into.

State: q = [alpha1, alpha2, beta3, gamma4, gamma5] (rad), v = dq/dt (rad/s).
The machine, the speed and every hook are packed once into a float vector `p` (indices
below) and the cam law into a table; the compiled kernels only read those, so an effect
changes numbers in `p` or in the table, never the integrator.

Hooks (all zero in the nominal machine):
- input: alpha0 = base + RIP_A * sin(RIP_N * base + RIP_PH), base = A0 + Omega*t + OMEGA_DOT*t^2/2
  (A0 and OMEGA_DOT let a running twin continue its drive phase across chunks and ramp speed)
- torque on J5 depending on its angle: -UNB_T * sin(gamma5 + UNB_PH)
- a Coulomb-type torque on J5 inside a camshaft-angle window: bound PL_T, [PL_FROM, PL_TO) rad
- a transmission error on belt element TE_EL (1, 2 or 4): delta += TE_A * sin(TE_N * upstream angle)
- the cam law: any change is made to the table nodes (cam_law.CamLaw.table), then
  `cam_coefficients` turns them into the kernel's table
VS is not a hook but the friction law's creep scale (`creep_scale` below; integrate.py uses it):
0 gives the bare set-valued law.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from .elements import backlash_torque, cam_torque, smooth_sign
from .machine import Machine

TWO_PI = 2.0 * math.pi

(J1, J2, J3, J4, J5, K1, K2, K3L, K3H, K4, K5, Q, TAUB, G1, G2, G3, G4, MFB1, MFB2, MFB4,
 MF1, MF2, MF3, MF4, OMEGA, RIGID, RIP_A, RIP_N, RIP_PH, UNB_T, UNB_PH, PL_T, PL_FROM, PL_TO,
 TE_A, TE_N, TE_EL, A0, OMEGA_DOT, VS, NP) = range(41)

V_S = 1e-3  # rad/s: the creep velocity scale of friction (MODEL.md's reference v_s)


def rpm_to_omega(rpm: float) -> float:
    """Camshaft speed rpm -> Omega rad/s."""
    return rpm * TWO_PI / 60.0


def pack(m: Machine, rpm: float) -> np.ndarray:
    """The parameter vector of machine m driven at rpm (nominal hooks: all zero)."""
    p = np.zeros(NP)
    for idx, name in ((J1, "J1"), (J2, "J2"), (J3, "J3"), (J4, "J4"), (J5, "J5"), (K1, "k1"),
                      (K2, "k2"), (K3L, "k3_low"), (K3H, "k3_high"), (K4, "k4"), (K5, "k5"),
                      (Q, "q"), (TAUB, "tau_b"), (G1, "g1"), (G2, "g2"), (G3, "g3"), (G4, "g4"),
                      (MFB1, "Mfb1"), (MFB2, "Mfb2"), (MFB4, "Mfb4"), (MF1, "Mf1"),
                      (MF2, "Mf2"), (MF3, "Mf3"), (MF4, "Mf4")):
        p[idx] = getattr(m, name)
    p[OMEGA] = rpm_to_omega(rpm)
    p[RIGID] = 1.0 if m.rigid_drive else 0.0
    p[VS] = creep_scale(m, rpm)
    return p


@functools.lru_cache(maxsize=1024)
def creep_scale(m: Machine, rpm: float) -> float:
    """The friction law's v_s (rad/s) for machine m at rpm: V_S where some belt's traverse
    friction can carry every torque that belt transmits, else 0 (the set-valued law).

    A belt whose torque stays below its traverse friction Mfb can ride inside its backlash for
    ever under the set-valued law, anywhere (a continuum of steady states); creep takes it onto
    its loaded flank, as a real belt and MODEL.md's reference do. Where every belt's torque
    exceeds its Mfb once a cycle, the dynamics throw it onto a flank each cycle and the
    set-valued law is exact and cheaper. The torques are the rigid mechanism's (inertia and
    bearing friction at constant camshaft speed); for the nominal machine the line is ~83 rpm.
    The law changes there at one speed (and where a fitted friction or inertia moves a torque
    across it): the model is continuous on either side, not across."""
    a = np.linspace(0.0, TWO_PI, 3600, endpoint=False)
    _, tc, dtc = m.cam_law.evaluate(a)
    om = rpm_to_omega(rpm)
    ddb3 = dtc * om * om
    moving = np.sign(tc)
    T4 = (m.J4 + m.J5) * m.tau_b * ddb3 + m.Mf4 * moving
    T3 = m.J3 * ddb3 + m.tau_b * T4 + m.Mf3 * moving
    T2 = tc * T3 + m.Mf2
    T1 = T2 + m.Mf1
    belts = ((T4, m.g4, m.Mfb4),) if m.rigid_drive else (  # a rigid drive has belt 4 only
        (T1, m.g1, m.Mfb1), (T2, m.g2, m.Mfb2), (T4, m.g4, m.Mfb4))
    for T, g, mfb in belts:
        if g > 0.0 and mfb > 0.0 and float(np.max(np.abs(T))) <= mfb:
            return V_S
    return 0.0


def cam_coefficients(nodes: np.ndarray) -> np.ndarray:
    """Per-interval quintic Hermite coefficients (n, 6) from nodes (n, 3) of B, tau_c, dtau_c.

    On interval i, B = sum_k c[i, k] * s^k with s in [0, 1): B, dB/dalpha and d2B/dalpha2 match
    the nodes at both ends, so B is C2 and tau_c is exactly dB/dalpha2 of the interpolant.
    """
    n = nodes.shape[0]
    h = TWO_PI / n
    f0, d0, c0 = nodes[:, 0], nodes[:, 1] * h, nodes[:, 2] * h * h
    f1, d1, c1 = (np.roll(nodes[:, 0], -1), np.roll(nodes[:, 1], -1) * h,
                  np.roll(nodes[:, 2], -1) * h * h)
    return np.ascontiguousarray(np.column_stack([
        f0, d0, 0.5 * c0,
        -10 * f0 - 6 * d0 - 1.5 * c0 + 0.5 * c1 - 4 * d1 + 10 * f1,
        15 * f0 + 8 * d0 + 1.5 * c0 - c1 + 7 * d1 - 15 * f1,
        -6 * f0 - 3 * d0 - 0.5 * c0 + 0.5 * c1 - 3 * d1 + 6 * f1,
    ]))


@njit(cache=True, inline="always", error_model="numpy")
def cam_eval(coef: np.ndarray, a2: float) -> tuple[float, float]:
    """B(alpha2) and tau_c(alpha2) from the coefficient table (Horner: a short dependency chain)."""
    n = coef.shape[0]
    x = (a2 - TWO_PI * math.floor(a2 * (1.0 / TWO_PI))) * (n / TWO_PI)
    i = int(x)
    if i >= n:
        i = n - 1
    s = x - i
    c = coef[i]
    B = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    dB = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
    return B, dB * (n / TWO_PI)


@njit(cache=True, inline="always", error_model="numpy")
def input_motion(p: np.ndarray, t: float) -> tuple[float, float, float]:
    """alpha0, dalpha0, ddalpha0 of the drive at time t (s)."""
    acc = p[OMEGA_DOT]
    base = p[A0] + (p[OMEGA] + 0.5 * acc * t) * t
    dbase = p[OMEGA] + acc * t
    amp = p[RIP_A]
    if amp == 0.0:
        return base, dbase, acc
    n = p[RIP_N]
    ph = n * base + p[RIP_PH]
    s, c = math.sin(ph), math.cos(ph)
    return (base + amp * s, dbase * (1.0 + amp * n * c),
            acc * (1.0 + amp * n * c) - amp * n * n * dbase * dbase * s)


@njit(cache=True, inline="always", error_model="numpy")
def _te(p: np.ndarray, el: int, angle: float, rate: float) -> tuple[float, float]:
    """Transmission error added to delta and ddelta of belt element el."""
    if p[TE_A] == 0.0 or int(p[TE_EL]) != el:
        return 0.0, 0.0
    ph = p[TE_N] * angle
    return p[TE_A] * math.sin(ph), p[TE_A] * p[TE_N] * math.cos(ph) * rate


@njit(cache=True, inline="always", error_model="numpy")
def in_window(p: np.ndarray, a2: float) -> bool:
    """True when the camshaft angle lies in the process-load window."""
    if p[PL_T] == 0.0:
        return False
    a = a2 % TWO_PI
    lo, hi = p[PL_FROM], p[PL_TO]
    if lo <= hi:
        return lo <= a < hi
    return a >= lo or a < hi


@njit(cache=True, inline="always", error_model="numpy")
def window_share(p: np.ndarray, a2: float, step: float) -> float:
    """Share of the camshaft's step from a2 by step (rad) inside the process-load window: an
    edge acts inside the step it falls in, so the response moves smoothly with the window
    (a fit's gradient sees it) instead of by whole steps."""
    if p[PL_T] == 0.0:
        return 0.0
    if step <= 0.0:
        return 1.0 if in_window(p, a2) else 0.0
    a = a2 % TWO_PI
    lo, hi = p[PL_FROM], p[PL_TO]
    if hi < lo:
        hi += TWO_PI
    inside = 0.0
    for k in range(-1, 2):
        inside += max(0.0, min(a + step, hi + k * TWO_PI) - max(a, lo + k * TWO_PI))
    return min(inside / step, 1.0)


@njit(cache=True, inline="always", error_model="numpy")
def smooth_forces(p: np.ndarray, tab: np.ndarray, t: float, a1: float, a2: float, b3: float,
                  g4: float, g5: float, v1: float, v2: float, v3: float, v4: float,
                  v5: float) -> tuple[float, ...]:
    """Elastic, viscous and position-dependent torques on each inertia (N m), from scalars.

    Friction is left out: the caller resolves it (set-valued in the integrator, regularized in
    the reference). Returns (F1..F5, gap1, gap2, gap4, dalpha0, T3, T4, T5, r1, r2, r4); gap_i
    says element i is traversing its backlash, where its traverse friction acts on the sliding
    rate ddelta_i, and r_i is the part of that rate a meshing error adds (its delta gains the
    error, so its rate does too). With the rigid drive,
    alpha1 = alpha2 = alpha0 whatever is passed.
    """
    a0, da0, _ = input_motion(p, t)
    q_ = p[Q]
    if p[RIGID] != 0.0:
        a1 = a2 = a0
        v1 = v2 = da0
    e, r1 = _te(p, 1, a0, da0)
    T1, gap1 = backlash_torque(a0 - a1 + e, da0 - v1 + r1, p[K1], q_ * p[K1], p[G1])
    e, r2 = _te(p, 2, a1, v1)
    T2, gap2 = backlash_torque(a1 - a2 + e, v1 - v2 + r2, p[K2], q_ * p[K2], p[G2])
    B, tc = cam_eval(tab, a2)
    T3 = cam_torque(B - b3, tc * v2 - v3, p[K3L], p[K3H], q_, p[G3])
    tb = p[TAUB]
    e, r4 = _te(p, 4, b3, v3)
    T4, gap4 = backlash_torque(tb * b3 - g4 + e, tb * v3 - v4 + r4, p[K4], q_ * p[K4], p[G4])
    T5 = p[K5] * (g4 - g5) + q_ * p[K5] * (v4 - v5)
    F5 = T5 - p[UNB_T] * math.sin(g5 + p[UNB_PH]) if p[UNB_T] != 0.0 else T5
    return (T1 - T2, T2 - tc * T3, T3 - tb * T4, T4 - T5, F5, gap1, gap2, gap4, da0, T3, T4, T5,
            r1, r2, r4)


@njit(cache=True, error_model="numpy")
def rhs_regularized(t: float, y: np.ndarray, p: np.ndarray, tab: np.ndarray,
                    v_s: float) -> np.ndarray:
    """dy/dt of y = [q, v] with every friction as Mf * tanh(v / v_s): the reference path's law."""
    q = y[:5]
    v = y[5:].copy()
    F = np.empty(5)
    a0, da0, dda0 = input_motion(p, t)
    if p[RIGID] != 0.0:
        v[0] = v[1] = da0
    F[0], F[1], F[2], F[3], F[4], gap1, gap2, gap4, da0, _, _, _, r1, r2, r4 = smooth_forces(
        p, tab, t, q[0], q[1], q[2], q[3], q[4], v[0], v[1], v[2], v[3], v[4])
    F[0] -= p[MF1] * smooth_sign(v[0], v_s)
    F[1] -= p[MF2] * smooth_sign(v[1], v_s)
    F[2] -= p[MF3] * smooth_sign(v[2], v_s)
    F[3] -= p[MF4] * smooth_sign(v[3], v_s)
    if gap1:
        F[0] += p[MFB1] * smooth_sign(da0 + r1 - v[0], v_s)
    if gap2:
        t2 = p[MFB2] * smooth_sign(v[0] - v[1] + r2, v_s)
        F[0] -= t2
        F[1] += t2
    if gap4:
        t4 = p[MFB4] * smooth_sign(p[TAUB] * v[2] - v[3] + r4, v_s)
        F[2] -= p[TAUB] * t4
        F[3] += t4
    if in_window(p, q[1] if p[RIGID] == 0.0 else a0):
        F[4] -= p[PL_T] * smooth_sign(v[4], v_s)
    dy = np.empty(10)
    dy[:5] = v
    dy[5] = F[0] / p[J1]
    dy[6] = F[1] / p[J2]
    dy[7] = F[2] / p[J3]
    dy[8] = F[3] / p[J4]
    dy[9] = F[4] / p[J5]
    if p[RIGID] != 0.0:
        dy[5] = dy[6] = dda0
    return dy
