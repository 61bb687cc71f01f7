"""The finite-difference stepper, steady state by shooting, batch runs.

Scheme: semi-implicit (symplectic) Euler, i.e. the central difference of the paper's
finite-difference method on positions: v+ = v + dt*(F(q, v) + R)/J, q+ = q + dt*v+. It is
stable for omega_max*dt < 2; the step is a fraction of the period of the highest natural
frequency of the simplified linear model (modal.py): dt = 1 / (STEPS_PER_PERIOD * f_max), then
shortened so a cycle holds a whole number of steps. The dampers see the velocity at t_n
(the half-step velocity plus half a step of the last acceleration), which makes the viscous
part second order.

Friction (Coulomb on J1..J4, traverse friction in the belt backlashes, the process-load hook)
is resolved implicitly in the new velocity, so it adds no step limit. The law is the set-valued
one (each friction impulse in [-Mf*dt, Mf*dt], stopping its relative velocity or saturating;
coupled contacts by projected Gauss-Seidel, exactly where that is slow) where every belt is
thrown onto a flank each cycle.
Where a belt's traverse friction can carry all it transmits (low speeds: dynamics.creep_scale),
that law lets it ride anywhere inside its backlash for ever, a continuum of steady states; there
friction creeps as MODEL.md's reference: R = -Mf*tanh(w/v_s) of the relative velocity after the
step (one inertia: scalar Newton; coupled contacts: Newton on the convex energy the implicit
step minimizes), which takes the belt onto its loaded flank as a real drive does.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from . import dynamics as d
from .dynamics import cam_eval, input_motion, smooth_forces, window_share
from .machine import Machine

STEPS_PER_PERIOD = 10  # steps per period of the highest natural frequency (see README)
# the friction contacts, by kind: traverse friction in backlash 1, 2, 4, the process-load window,
# Coulomb friction on J1..J4 (their last impulses start the next step's solve)
CONTACT_KINDS = ("backlash1", "backlash2", "backlash4", "window", "Mf1", "Mf2", "Mf3", "Mf4")
RESIDUAL_SCALE = np.array([1e-5] * 5 + [1e-3] * 5)  # rad, rad/s: a state that repeats
TWO_PI = 2.0 * math.pi

# Columns of a recorded trajectory.
COLS = ("t", "alpha1", "alpha2", "beta3", "gamma4", "gamma5",
        "dalpha1", "dalpha2", "dbeta3", "dgamma4", "dgamma5", "ddgamma5", "T3", "T4")
C = {name: i for i, name in enumerate(COLS)}
NCOL = len(COLS)


@njit(cache=True, inline="always", error_model="numpy")
def _add_contact(c, nc, kind, i_a, g_a, i_b, g_b, offset, bound, imp0, Jinv):
    """Append a friction contact: w = offset + g_a*v[i_a] + g_b*v[i_b], |impulse| <= bound;
    imp0 its impulse to start from, kind which one it is (CONTACT_KINDS)."""
    c[nc, 0], c[nc, 1], c[nc, 2], c[nc, 3], c[nc, 4], c[nc, 5] = i_a, g_a, i_b, g_b, offset, bound
    s = g_a * g_a * Jinv[i_a] + (g_b * g_b * Jinv[i_b] if i_b >= 0 else 0.0)
    c[nc, 6] = 1.0 / s
    c[nc, 7] = imp0
    c[nc, 8] = kind
    return nc + 1


@njit(cache=True, inline="always", error_model="numpy")
def _creep(w, b, vs):
    """The velocity u = w - b*tanh(u/vs) after a friction velocity change of at most b.

    vs = 0: the set-valued law in closed form (stop within the step or slide, losing b).
    u lies between 0 and w; Newton starts from the larger of the set-valued answer and the
    linearized law's, both on the near side of u, and approaches it from there monotonically
    (tanh is concave on that side)."""
    if w > b:
        u = w - b
    elif w < -b:
        u = w + b
    else:
        u = 0.0
    if vs <= 0.0 or abs(u) > 20.0 * vs:
        return u
    lin = w * vs / (vs + b)
    if abs(lin) > abs(u):
        u = lin
    for _it in range(60):
        th = math.tanh(u / vs)
        du = (u + b * th - w) / (1.0 + b / vs * (1.0 - th * th))
        u -= du
        if abs(du) <= 1e-11 * vs:
            break
    return u


@njit(cache=True, inline="always", error_model="numpy")
def _single(a, Ji, kp, kw, n):
    """(v, slides) of one inertia under its own friction contacts (no coupling): the v that
    minimizes Ji/2 (v - a)^2 + sum_k kw[k] |v - kp[k]| over its n <= 2 kinks kp (where a
    contact's relative velocity is zero; kw: its bound), and whether v lies off every kink
    (sliding: dv/da = 1) or sticks at one (dv/da = 0)."""
    if n == 0:
        return a, True
    c0, w0 = kp[0], kw[0]
    if n == 1:
        v = a + w0 / Ji
        if v < c0:
            return v, True
        v = a - w0 / Ji
        if v > c0:
            return v, True
        return c0, False
    c1, w1 = kp[1], kw[1]
    if c1 < c0:
        c0, w0, c1, w1 = c1, w1, c0, w0
    v = a + (w0 + w1) / Ji  # below both kinks
    if v < c0:
        return v, True
    v = a + (w1 - w0) / Ji  # between them
    if v <= c0:
        return c0, False
    if v < c1:
        return v, True
    v = a - (w0 + w1) / Ji  # above both
    if v <= c1:
        return c1, False
    return v, True


@njit(cache=True, inline="always", error_model="numpy")
def _coupled_pair(c, j, vfree, J, work):
    """Contact j (a belt's traverse friction, coupling inertias i_a and i_b) solved exactly
    with each inertia's own contacts (in work, as _single takes them): its impulse P in
    [-bound, bound] opposes its relative velocity w, which is zero where |P| < bound. Each
    inertia's velocity is _single's answer under P, so w(P) is continuous, piecewise linear
    and nondecreasing, with at most five pieces: a Newton step on the piece it stands on
    lands on the root if the root is there, a bisection of the bracket otherwise.
    Returns (P, v_a, v_b)."""
    ia, ga, ib, gb, off, bnd = int(c[j, 0]), c[j, 1], int(c[j, 2]), c[j, 3], c[j, 4], c[j, 5]
    na, nb = int(work[ia, 4]), int(work[ib, 4])
    lo, hi = -bnd, bnd
    va, _ = _single(vfree[ia] + ga * lo / J[ia], J[ia], work[ia, 0:2], work[ia, 2:4], na)
    vb, _ = _single(vfree[ib] + gb * lo / J[ib], J[ib], work[ib, 0:2], work[ib, 2:4], nb)
    w_lo = off + ga * va + gb * vb
    if w_lo >= 0.0:  # slides the positive way even against the full bound
        return lo, va, vb
    va, _ = _single(vfree[ia] + ga * hi / J[ia], J[ia], work[ia, 0:2], work[ia, 2:4], na)
    vb, _ = _single(vfree[ib] + gb * hi / J[ib], J[ib], work[ib, 0:2], work[ib, 2:4], nb)
    w_hi = off + ga * va + gb * vb
    if w_hi <= 0.0:
        return hi, va, vb
    P = lo - w_lo * (hi - lo) / (w_hi - w_lo)
    for _it in range(60):
        va, sa = _single(vfree[ia] + ga * P / J[ia], J[ia], work[ia, 0:2], work[ia, 2:4], na)
        vb, sb = _single(vfree[ib] + gb * P / J[ib], J[ib], work[ib, 0:2], work[ib, 2:4], nb)
        w = off + ga * va + gb * vb
        if w == 0.0:
            break
        if w > 0.0:
            hi = P
        else:
            lo = P
        slope = (ga * ga / J[ia] if sa else 0.0) + (gb * gb / J[ib] if sb else 0.0)
        Pn = P - w / slope if slope > 0.0 else 0.5 * (lo + hi)
        if not lo < Pn < hi:
            Pn = 0.5 * (lo + hi)
        if abs(Pn - P) <= 1e-14 * bnd:
            break
        P = Pn
    return P, va, vb


PGS_SWEEPS = 4  # projected Gauss-Seidel sweeps before the exact solve takes over


@njit(cache=True, inline="always", error_model="numpy")
def _solve_contacts(c, nc, v, vfree, J, Jinv, work):
    """The friction contacts under the set-valued law: each impulse in [-bound, bound],
    stopping its relative velocity or saturating against it. The new velocities go into v,
    each contact's impulse into c[:, 7]; they are the minimum of
    J/2 |v - vfree|^2 + sum_j bound_j |w_j(v)|, strictly convex in v, so unique.

    Projected Gauss-Seidel from the impulses in c[:, 7] (v holding them) settles most steps in
    one or two sweeps; where a belt coupling two inertias sticks while they rattle it converges
    linearly (62 sweeps a step in a rattling cycle at 124.7 rpm), and after PGS_SWEEPS the
    exact solve (_exact_contacts) takes over."""
    for _it in range(PGS_SWEEPS):
        dmax = 0.0
        for j in range(nc):
            ia = int(c[j, 0])
            ib = int(c[j, 2])
            w = c[j, 4] + c[j, 1] * v[ia]
            if ib >= 0:
                w += c[j, 3] * v[ib]
            pn = c[j, 7] - c[j, 6] * w
            bnd = c[j, 5]
            if pn > bnd:
                pn = bnd
            elif pn < -bnd:
                pn = -bnd
            dp = pn - c[j, 7]
            if dp != 0.0:
                c[j, 7] = pn
                v[ia] += c[j, 1] * dp * Jinv[ia]
                if ib >= 0:
                    v[ib] += c[j, 3] * dp * Jinv[ib]
                a = abs(dp) / bnd
                if a > dmax:
                    dmax = a
        if dmax < 1e-10:
            return
    _exact_contacts(c, nc, v, vfree, J, work)


@njit(cache=True, inline="always", error_model="numpy")
def _exact_contacts(c, nc, v, vfree, J, work):
    """_solve_contacts' problem solved exactly. The kernel's contacts act on one inertia each
    (Coulomb on J1..J4, belt 1's traverse, the process-load window) or couple two (belt 2's
    traverse: J1 with J2; belt 4's: J3 with J4), never one inertia in two couplings: each
    inertia is solved in closed form under its own contacts (_single), each coupling by a
    one-dimensional search over its impulse (_coupled_pair)."""
    for i in range(5):
        work[i, 4] = work[i, 5] = work[i, 6] = 0.0  # kinks; a coupling's impulse; coupled
        v[i] = vfree[i]
    for j in range(nc):
        if c[j, 2] < 0.0:  # on one inertia: w = offset + g v is zero at v = -offset / g
            ia = int(c[j, 0])
            k = int(work[ia, 4])
            work[ia, k] = -c[j, 4] / c[j, 1]
            work[ia, 2 + k] = c[j, 5] * abs(c[j, 1])
            work[ia, 4] = k + 1
    for j in range(nc):
        if c[j, 2] >= 0.0:
            ia, ib = int(c[j, 0]), int(c[j, 2])
            P, v[ia], v[ib] = _coupled_pair(c, j, vfree, J, work)
            c[j, 7] = P
            work[ia, 5], work[ib, 5] = c[j, 1] * P, c[j, 3] * P  # what it adds to each
            work[ia, 6] = work[ib, 6] = 1.0
    for i in range(5):
        if work[i, 6] == 0.0:
            v[i], _ = _single(vfree[i], J[i], work[i, 0:2], work[i, 2:4], int(work[i, 4]))
    # the impulses of the one-inertia contacts: a sliding one's is its bound against w; a
    # sticking one takes the rest of J (v - vfree) minus the coupling's share
    for i in range(5):
        rest = J[i] * (v[i] - vfree[i]) - work[i, 5]
        stuck = -1
        for j in range(nc):
            if c[j, 2] < 0.0 and int(c[j, 0]) == i:
                w = c[j, 4] + c[j, 1] * v[i]
                if w == 0.0 and stuck < 0:
                    stuck = j
                else:
                    c[j, 7] = -c[j, 5] if w > 0.0 else (c[j, 5] if w < 0.0 else 0.0)
                    rest -= c[j, 1] * c[j, 7]
        if stuck >= 0:
            c[stuck, 7] = rest / c[stuck, 1]


@njit(cache=True, inline="always", error_model="numpy")
def _logcosh(x):
    a = abs(x)
    return a + math.log1p(math.exp(-2.0 * a)) - 0.6931471805599453


@njit(cache=True, inline="always", error_model="numpy")
def _relative_velocity(c, j, v):
    """Contact j's relative velocity w = offset + g_a*v[i_a] + g_b*v[i_b] at velocities v."""
    ib = int(c[j, 2])
    return c[j, 4] + c[j, 1] * v[int(c[j, 0])] + (c[j, 3] * v[ib] if ib >= 0 else 0.0)


@njit(cache=True, inline="always", error_model="numpy")
def _creep_energy(c, nc, v, vfree, J, vs):
    """What the implicit step with creep minimizes over the new velocities v."""
    e = 0.0
    for i in range(5):
        e += 0.5 * J[i] * (v[i] - vfree[i]) ** 2
    for j in range(nc):
        e += c[j, 5] * vs * _logcosh(_relative_velocity(c, j, v) / vs)
    return e


@njit(cache=True, inline="always", error_model="numpy")
def _solve_creep(c, nc, v, vfree, J, vs, work):
    """The coupled contacts under the creep law: J (v - vfree) = sum_j a_j P_j with
    P_j = -bound_j tanh(w_j / vs), by Newton on the convex energy it is the minimum of
    (5 unknowns; a line search keeps every long step downhill). It starts from the impulses in
    c[:, 7] (the last step's: one or two iterations while a contact sticks) and leaves the
    new ones there and the velocities in v."""
    H = work[:, :5]
    g = work[:, 5]
    vt = work[:, 6]
    for i in range(5):
        v[i] = vfree[i]
    for j in range(nc):
        ia = int(c[j, 0])
        ib = int(c[j, 2])
        v[ia] += c[j, 1] * c[j, 7] / J[ia]
        if ib >= 0:
            v[ib] += c[j, 3] * c[j, 7] / J[ib]
    for _it in range(40):
        for i in range(5):
            g[i] = J[i] * (v[i] - vfree[i])
            for k in range(5):
                H[i, k] = 0.0
            H[i, i] = J[i]
        for j in range(nc):
            ia = int(c[j, 0])
            ib = int(c[j, 2])
            ga, gb = c[j, 1], c[j, 3]
            th = math.tanh(_relative_velocity(c, j, v) / vs)
            f = c[j, 5] * th
            h = c[j, 5] / vs * (1.0 - th * th)
            g[ia] += ga * f
            H[ia, ia] += ga * ga * h
            if ib >= 0:
                g[ib] += gb * f
                H[ib, ib] += gb * gb * h
                H[ia, ib] += ga * gb * h
                H[ib, ia] += ga * gb * h
        # LDL^T of H in place (L below the diagonal, D on it), then the Newton step into vt
        for i in range(5):
            for k in range(i):
                acc = H[i, k]
                for m in range(k):
                    acc -= H[i, m] * H[k, m] * H[m, m]
                H[i, k] = acc / H[k, k]
            acc = H[i, i]
            for m in range(i):
                acc -= H[i, m] * H[i, m] * H[m, m]
            H[i, i] = acc
        for i in range(5):
            acc = -g[i]
            for m in range(i):
                acc -= H[i, m] * vt[m]
            vt[i] = acc
        slope = 0.0
        for i in range(4, -1, -1):
            acc = vt[i] / H[i, i]
            for m in range(i + 1, 5):
                acc -= H[m, i] * vt[m]
            vt[i] = acc
            slope += g[i] * vt[i]
        dw = 0.0  # the largest change of a contact's relative velocity
        for j in range(nc):
            ib = int(c[j, 2])
            x = abs(c[j, 1] * vt[int(c[j, 0])] + (c[j, 3] * vt[ib] if ib >= 0 else 0.0))
            if x > dw:
                dw = x
        t = 1.0
        if dw > 0.5 * vs:  # beyond where tanh is nearly linear: keep the step downhill
            e0 = _creep_energy(c, nc, v, vfree, J, vs)
            for _ls in range(40):
                for i in range(5):
                    H[i, 0] = v[i] + t * vt[i]  # H's first column is free again: the trial v
                if _creep_energy(c, nc, H[:, 0], vfree, J, vs) <= e0 + 1e-4 * t * slope:
                    break
                t *= 0.5
        for i in range(5):
            v[i] += t * vt[i]
        if t * dw <= 1e-4 * vs:  # quadratic convergence: what is left is ~1e-8 vs
            break
    for j in range(nc):
        c[j, 7] = -c[j, 5] * math.tanh(_relative_velocity(c, j, v) / vs)


@njit(cache=True, inline="always", error_model="numpy")
def _coupled_friction(p, dt, da0, gap1, gap2, gap4, window, rigid, v, J, Jinv, vfree, contacts,
                      r1, r2, r4, work, last):
    """Friction contacts coupling inertias (traverse friction in a backlash, process load);
    r_i: the sliding rate a meshing error adds in backlash i.

    vfree holds the velocities before any friction; they are resolved together with the Coulomb
    friction of the inertias into v: by Newton under creep (from `last`, each kind's impulse of
    the last step, which it updates), by _solve_contacts under the bare set-valued law.
    """
    creep = p[d.VS] > 0.0
    nc = 0
    first = 2 if rigid else 0
    if not rigid:
        if gap1 and p[d.MFB1] > 0.0:
            nc = _add_contact(contacts, nc, 0, 0, -1.0, -1, 0.0, da0 + r1, p[d.MFB1] * dt,
                              last[0] if creep else 0.0, Jinv)
        if gap2 and p[d.MFB2] > 0.0:
            nc = _add_contact(contacts, nc, 1, 0, 1.0, 1, -1.0, r2, p[d.MFB2] * dt,
                              last[1] if creep else 0.0, Jinv)
    if gap4 and p[d.MFB4] > 0.0:
        nc = _add_contact(contacts, nc, 2, 2, p[d.TAUB], 3, -1.0, r4, p[d.MFB4] * dt,
                          last[2] if creep else 0.0, Jinv)
    if window > 0.0:
        nc = _add_contact(contacts, nc, 3, 4, 1.0, -1, 0.0, 0.0, p[d.PL_T] * dt * window,
                          last[3] if creep else 0.0, Jinv)
    if nc == 0:
        for k in range(8):
            last[k] = 0.0
        return False
    mfs = (p[d.MF1], p[d.MF2], p[d.MF3], p[d.MF4])
    for i in range(first, 4):
        if mfs[i] > 0.0:
            # warm start: the last step's impulse, or the closed-form one already in v
            nc = _add_contact(contacts, nc, 4 + i, i, 1.0, -1, 0.0, 0.0, mfs[i] * dt,
                              last[4 + i] if creep else (v[i] - vfree[i]) * J[i], Jinv)
    if creep:
        _solve_creep(contacts, nc, v, vfree, J, p[d.VS], work)
        for k in range(8):
            last[k] = 0.0
        for j in range(nc):
            last[int(contacts[j, 8])] = contacts[j, 7]
    else:
        _solve_contacts(contacts, nc, v, vfree, J, Jinv, work)
    return True


@njit(cache=True, error_model="numpy", nogil=True)
def _run(p, tab, q, v, t0, dt, n_steps, stride, out):
    """Advance (q, v) in place by n_steps from t0; record every stride-th state into out.

    The state lives in scalars inside the loop so that it stays in registers. It releases the
    GIL, so a node's executor keeps serving messages while a twin is computed in another thread.
    """
    J = np.array([p[d.J1], p[d.J2], p[d.J3], p[d.J4], p[d.J5]])
    Jinv = 1.0 / J
    rigid = p[d.RIGID] != 0.0
    has_window = p[d.PL_T] != 0.0
    b1, b2, b3f, b4 = (p[d.MF1] * dt / J[0], p[d.MF2] * dt / J[1], p[d.MF3] * dt / J[2],
                       p[d.MF4] * dt / J[3])
    vs_ = p[d.VS]
    contacts = np.empty((8, 9))
    work = np.empty((5, 8))
    last = np.zeros(8)
    vv = np.empty(5)
    vfree = np.empty(5)
    x1, x2, x3, x4, x5 = q[0], q[1], q[2], q[3], q[4]
    u1, u2, u3, u4, u5 = v[0], v[1], v[2], v[3], v[4]
    c1 = c2 = c3 = c4 = c5 = 0.0  # last step's acceleration: v at t_n = v(t_n-1/2) + dt/2 * acc
    hdt = 0.5 * dt
    k = 0
    for n in range(n_steps):
        t = t0 + n * dt
        if rigid:
            a0, da0, _ = input_motion(p, t)
            x1 = x2 = a0
            u1 = u2 = da0
        F1, F2, F3, F4, F5, gap1, gap2, gap4, da0, T3, T4, _T5, r1, r2, r4 = smooth_forces(
            p, tab, t, x1, x2, x3, x4, x5,
            u1 + hdt * c1, u2 + hdt * c2, u3 + hdt * c3, u4 + hdt * c4, u5 + hdt * c5)
        o1, o2, o3, o4, o5 = u1, u2, u3, u4, u5
        if not rigid:
            w1 = u1 + dt * F1 * Jinv[0]
            w2 = u2 + dt * F2 * Jinv[1]
        else:
            w1, w2 = u1, u2
        w3 = u3 + dt * F3 * Jinv[2]
        w4 = u4 + dt * F4 * Jinv[3]
        w5 = u5 + dt * F5 * Jinv[4]
        if not rigid:
            u1 = _creep(w1, b1, vs_)
            u2 = _creep(w2, b2, vs_)
        u3 = _creep(w3, b3f, vs_)
        u4 = _creep(w4, b4, vs_)
        u5 = w5
        window = window_share(p, x2, dt * u2) if has_window else 0.0
        if gap1 or gap2 or gap4 or window > 0.0:
            vfree[0], vfree[1], vfree[2], vfree[3], vfree[4] = w1, w2, w3, w4, w5
            vv[0], vv[1], vv[2], vv[3], vv[4] = u1, u2, u3, u4, u5
            if _coupled_friction(p, dt, da0, gap1, gap2, gap4, window, rigid, vv, J, Jinv, vfree,
                                 contacts, r1, r2, r4, work, last):
                u1, u2, u3, u4, u5 = vv[0], vv[1], vv[2], vv[3], vv[4]
        if stride > 0 and n % stride == 0 and k < out.shape[0]:
            out[k, 0] = t
            out[k, 1], out[k, 2], out[k, 3], out[k, 4], out[k, 5] = x1, x2, x3, x4, x5
            out[k, 6], out[k, 7], out[k, 8], out[k, 9], out[k, 10] = u1, u2, u3, u4, o5
            out[k, 11] = (u5 - o5) / dt
            out[k, 12] = T3
            out[k, 13] = T4
            k += 1
        c1, c2, c3, c4, c5 = ((u1 - o1) / dt, (u2 - o2) / dt, (u3 - o3) / dt, (u4 - o4) / dt,
                              (u5 - o5) / dt)
        x1 += dt * u1
        x2 += dt * u2
        x3 += dt * u3
        x4 += dt * u4
        x5 += dt * u5
    q[0], q[1], q[2], q[3], q[4] = x1, x2, x3, x4, x5
    v[0], v[1], v[2], v[3], v[4] = u1, u2, u3, u4, u5
    return k


@njit(cache=True, error_model="numpy", parallel=True, nogil=True)
def _run_batch(P, tab, X, t0, dt, n_steps):
    """Advance states X (m, 10) by n_steps, each with its own parameters P (m, NP), in parallel.

    The shooting Jacobian (ten perturbed cycles) and parameter sweeps use it.
    """
    m = X.shape[0]
    out = np.empty((0, NCOL))
    for j in prange(m):
        q = X[j, :5].copy()
        v = X[j, 5:].copy()
        _run(P[j], tab, q, v, t0, dt, n_steps, 0, out)
        X[j, :5] = q
        X[j, 5:] = v
    return X


@njit(cache=True, error_model="numpy")
def _kinematic_state(p, tab, t):
    """The rigid kinematic state at time t: every inertia where a rigid mechanism puts it."""
    a0, da0, _ = input_motion(p, t)
    B, tc = cam_eval(tab, a0)
    tb = p[d.TAUB]
    q = np.array([a0, a0, B, tb * B, tb * B])
    v = np.array([da0, da0, tc * da0, tb * tc * da0, tb * tc * da0])
    return q, v


@functools.lru_cache(maxsize=256)
def highest_frequency(m: Machine) -> float:
    """Highest natural frequency (Hz) of the simplified linear model, with k3_high."""
    from .modal import natural_frequencies

    return float(natural_frequencies(m, "high")[0][-1])


@dataclass
class Sim:
    """A machine at a speed, ready to step: parameters, cam table, the step and the state."""

    p: np.ndarray
    tab: np.ndarray
    dt: float
    q: np.ndarray
    v: np.ndarray
    t: float = 0.0

    @property
    def period(self) -> float:
        """Cycle period (s) of the drive: one camshaft revolution at the set speed."""
        return TWO_PI / self.p[d.OMEGA]

    def run(self, n_steps: int, stride: int = 1) -> np.ndarray:
        """Advance n_steps; return every stride-th state as rows of COLS."""
        n_out = (n_steps + stride - 1) // stride if stride > 0 else 0
        out = np.empty((n_out, NCOL))
        k = _run(self.p, self.tab, self.q, self.v, self.t, self.dt, n_steps, stride, out)
        self.t += n_steps * self.dt
        return out[:k]

    def state(self) -> np.ndarray:
        return np.concatenate([self.q, self.v])

    def set_state(self, x: np.ndarray, t: float | None = None) -> None:
        self.q[:] = x[:5]
        self.v[:] = x[5:]
        if t is not None:
            self.t = t


def steps_per_cycle(m: Machine, rpm: float, steps_per_period: float = STEPS_PER_PERIOD,
                    multiple_of: int = 1) -> int:
    """Whole number of steps in one cycle, with dt <= 1/(steps_per_period*f_max)."""
    T = 60.0 / rpm
    dt_max = 1.0 / (steps_per_period * highest_frequency(m))
    n = math.ceil(T / dt_max)
    return multiple_of * math.ceil(n / multiple_of)


def make_sim(m: Machine, rpm: float, p: np.ndarray | None = None, tab: np.ndarray | None = None,
             steps_per_period: float = STEPS_PER_PERIOD, multiple_of: int = 1) -> Sim:
    """A Sim of machine m at rpm, started from the rigid kinematic state at t = 0.

    p and tab (cam table nodes, CamLaw.table) default to the nominal ones of m; effects pass
    modified ones.
    """
    p = d.pack(m, rpm) if p is None else p
    tab = d.cam_coefficients(m.cam_law.table() if tab is None else tab)
    n = steps_per_cycle(m, rpm, steps_per_period, multiple_of)
    dt = (60.0 / rpm) / n
    q, v = _kinematic_state(p, tab, 0.0)
    return Sim(p=p, tab=tab, dt=dt, q=q, v=v)


def shift_per_cycle() -> np.ndarray:
    """What one cycle adds to the state: alpha1 and alpha2 turn once, the rest repeats."""
    s = np.zeros(10)
    s[0] = s[1] = TWO_PI
    return s


def cycle_change(a: np.ndarray, b: np.ndarray) -> float:
    """Cycle-to-cycle change: rms(a - b) / rms(b) of two cycles on the same grid."""
    d = a - b
    bb = np.ascontiguousarray(b)
    return float(math.sqrt(float(d @ d)) / max(math.sqrt(float(bb @ bb)), 1e-300))


@dataclass
class SteadyState:
    """The steady response of a machine at a speed, one cycle from t = 0 (alpha0 = 0)."""

    sim: Sim
    x0: np.ndarray            # state at the cycle start
    periodic: bool            # a repeating cycle exists and is reached
    change: float             # cycle-to-cycle change of the rocker acceleration (rms ratio)
    multipliers: np.ndarray   # Floquet multipliers of the cycle map (|mu| > 1: unstable)
    cycles: list[np.ndarray]  # recorded cycles (rows of COLS), one when periodic
    method: str               # "shooting" or "transient"

    @property
    def cycle(self) -> np.ndarray:
        """The last recorded cycle, every step, rows of COLS."""
        return self.cycles[-1]


def _cycle_map(sim: Sim, x: np.ndarray, n: int) -> np.ndarray:
    sim.set_state(x, 0.0)
    sim.run(n, 0)
    return sim.state()


_PERTURB = np.array([1e-7] * 5 + [1e-5] * 5)  # rad, rad/s: the Jacobian's finite differences


def _jacobian(sim: Sim, n: int, x: np.ndarray, r: np.ndarray) -> np.ndarray:
    """d(map(x) - x)/dx from ten perturbed cycles run side by side; r = map(x) - x."""
    Xp = x[None, :] + np.diag(_PERTURB)
    mapped = _run_batch(np.tile(sim.p, (10, 1)), sim.tab, Xp.copy(), 0.0, sim.dt, n)
    return ((mapped - shift_per_cycle() - Xp) - r[None, :]).T / _PERTURB[None, :]


def cycle_jacobian(m: Machine, rpm: float, x: np.ndarray, p: np.ndarray | None = None,
                   tab: np.ndarray | None = None,
                   steps_per_period: float = STEPS_PER_PERIOD) -> np.ndarray:
    """The cycle map's Jacobian minus I at the cycle-start state x (for steady_state's
    `jacobian`: the fits near one orbit share it)."""
    sim = make_sim(m, rpm, p, tab, steps_per_period)
    n = round(sim.period / sim.dt)
    x = np.asarray(x, dtype=float)
    return _jacobian(sim, n, x, _cycle_map(sim, x, n) - shift_per_cycle() - x)


def steady_state(m: Machine, rpm: float, p: np.ndarray | None = None,
                 tab: np.ndarray | None = None, tol: float = 1e-2, newton_tol: float = 1e-3,
                 warmup_cycles: int = 4, x0: np.ndarray | None = None,
                 max_newton: int = 12, check_cycles: int = 6,
                 steps_per_period: float = STEPS_PER_PERIOD, multiple_of: int = 1,
                 jacobian: np.ndarray | None = None, stall_tol: float = 0.0) -> SteadyState:
    """Find the periodic state by shooting (Newton on the one-cycle map), then verify it.

    The low modes are almost undamped, so waiting for the transient costs tens of seconds of
    machine time; Newton converges in a few cycle evaluations instead (from x0, a nearby
    periodic state, when given: a fit warm-starts from the nominal machine's). The map is only
    piecewise smooth (stick-slip, backlash), so Newton stops once consecutive cycles differ
    by less than newton_tol. The result is checked by running check_cycles more cycles: if they
    differ by more than tol (the orbit is unstable or absent: backlash rattle), `periodic` is
    False and `cycles` holds them all. tol defaults to 1 %: the scheme's own cycle-to-cycle
    noise is 0.1-0.4 % at 160 rpm with the default step, while rattling speeds change by 4-50 %.
    Under creep (p[VS] > 0) a belt can creep for many cycles whose accelerations hardly differ,
    so a start from rest also asks the state itself to repeat (RESIDUAL_SCALE) while it still
    closes in, accepts a step that halves that residual, and takes one step uphill where the
    line search fails (far from the orbit the creep direction is nearly neutral and Newton's
    first step overshoots; the next comes back).
    jacobian: the cycle map's Jacobian minus I near x0 (cycle_jacobian; a fit passes its
    branch's): Newton steps start from it, updated by Broyden, and ten perturbed cycles compute
    a fresh one only where a step with it does not halve the cycle change. The check reuses the
    two cycles the last step already ran. stall_tol: with a given jacobian, a cycle change
    below it that a step with the carried-over Jacobian no longer reduces is taken as the
    scheme's own jitter (a fresh Jacobian and a longer line search only stall there too).
    """
    sim = make_sim(m, rpm, p, tab, steps_per_period, multiple_of)
    n = round(sim.period / sim.dt)
    shift = shift_per_cycle()
    x = sim.state() if x0 is None else np.array(x0, dtype=float)
    for _ in range(warmup_cycles if x0 is None else 0):
        x = _cycle_map(sim, x, n) - shift
    J_used = None  # the last Newton matrix: its eigenvalues are the multipliers reported

    def change_from(x: np.ndarray) -> tuple[float, np.ndarray, tuple]:
        """(cycle change, the state one cycle on, (both cycles, the state after them))."""
        sim.set_state(x, 0.0)
        a = sim.run(n, 1)
        xn = sim.state() - shift
        sim.set_state(xn, 0.0)
        b = sim.run(n, 1)
        ran = ([a, b], sim.state() - shift)
        return cycle_change(b[:, C["ddgamma5"]], a[:, C["ddgamma5"]]), xn, ran

    def residual(x: np.ndarray, xn: np.ndarray) -> float:
        return float(np.max(np.abs(xn - x) / RESIDUAL_SCALE))

    best, x_next, ran = change_from(x)
    res = residual(x, x_next)
    kept = (res, x.copy(), best, x_next, ran)
    uphill = 1
    Jm = None if jacobian is None else np.array(jacobian, dtype=float)
    fresh = False  # Jm was computed at the current x (not carried over or updated)
    # whether the state's residual still halves with each step; a warm start (a fit, from the
    # branch's orbit) is taken as settled once its cycles repeat
    creep = sim.p[d.VS] > 0.0
    improving = creep and x0 is None
    newton = 0
    while newton < max_newton:
        # done when cycles repeat and the state does too, or has stopped closing in (the
        # scheme's own cycle-to-cycle jitter); cycles alone can repeat while a belt creeps
        if best < newton_tol and (res < 1.0 or not improving):
            break
        r = x_next - x
        if Jm is None:
            Jm, fresh = _jacobian(sim, n, x, r), True
        J_used = Jm
        dx = np.linalg.lstsq(Jm, -r, rcond=1e-10)[0]
        # the map is only piecewise smooth (stick-slip, backlash): damp the step until it helps,
        # the cycle's acceleration or the state's own residual (a belt creeping onto its flank
        # moves the state a long way before the cycle settles)
        lam = 1.0
        # a carried-over Jacobian gets one full step and one half: if neither helps it is
        # wrong here, and a fresh one is cheaper than the rest of the line search
        while lam > (0.05 if fresh else 0.3):
            ch, xn, rn_ran = change_from(x + lam * dx)
            rn = residual(x + lam * dx, xn)
            # a carried-over Jacobian must halve the change: a slow chord is worse than a
            # fresh Jacobian
            if ch < (1.0 if fresh else 0.5) * best or (creep and rn < 0.5 * res):
                improving = creep and rn < 0.5 * res
                s_ = lam * dx
                if jacobian is None:  # a fresh Jacobian at every step
                    Jm = None
                else:  # Broyden: what the step taught about the map, for the next step
                    Jm = Jm + np.outer((xn - x - s_) - r - Jm @ s_, s_) / float(s_ @ s_)
                fresh = False
                x, best, x_next, res, ran = x + s_, ch, xn, rn, rn_ran
                break
            lam *= 0.5
        else:
            if not fresh and best < stall_tol:  # the scheme's own jitter
                break
            if not fresh:  # a carried-over Jacobian misled the step: compute one here
                Jm = None
                continue
            if uphill == 0 or not creep:
                break
            # one full step uphill: where a belt is carried inside its backlash by friction,
            # the cycle map is nearly neutral far from the orbit and Newton's first step
            # overshoots; the next comes back onto the orbit
            uphill -= 1
            ch, xn, ran = change_from(x + dx)
            x, best, x_next, res = x + dx, ch, xn, residual(x + dx, xn)
            Jm, fresh = None, False
            improving = True
        newton += 1
        if res < kept[0]:
            kept = (res, x.copy(), best, x_next, ran)
    if creep and uphill == 0 and res > kept[0]:  # the uphill step never came back
        res, x, best, x_next, ran = kept
    x0 = x.copy()
    cycles = list(ran[0])  # the check's first two cycles from x: the last step ran them
    sim.set_state(ran[1], 0.0)
    for _ in range(max(check_cycles, 2) - 2):
        cycles.append(sim.run(n, 1))
        sim.set_state(sim.state() - shift, 0.0)
    acc = [c[:, C["ddgamma5"]] for c in cycles]
    change = max(cycle_change(acc[i], acc[i - 1]) for i in range(1, len(acc)))
    periodic = change < tol
    mult = np.full(10, np.nan) if J_used is None else np.linalg.eigvals(J_used + np.eye(10))
    return SteadyState(sim=sim, x0=x0, periodic=periodic, change=change, multipliers=mult,
                       cycles=cycles[-1:] if periodic else cycles, method="shooting")
