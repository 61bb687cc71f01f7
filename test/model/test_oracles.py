"""The pure core against independent, hand-derived references (the scipy style of oracle).

Each test builds its expectation from first principles (a closed form, a matrix assembled
here, EFFECTS.md's formula evaluated by hand) and compares it with what the package computes;
none compares the code with a number it printed itself.
"""

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.linalg import eigh

from ked_twin.model import dynamics as d
from ked_twin.model import effects
from ked_twin.model.effects import Effect
from ked_twin.model.integrate import (
    C,
    Sim,
    _add_contact,
    _creep,
    _exact_contacts,
    _solve_contacts,
    _solve_creep,
    steady_state,
)
from ked_twin.model.machine import nominal
from ked_twin.model.modal import natural_frequencies

M = nominal()
TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------------------------
# The simplified linear model (modal.py)
# --------------------------------------------------------------------------------------------

def _chain_matrices(J, k):
    """M, K of ground-k[0]-J[0]-k[1]-J[1]-...-k[4]-J[4] (fixed at the motor end, free at J5)."""
    n = len(J)
    K = np.zeros((n, n))
    for i in range(n):
        K[i, i] += k[i]                 # spring i joins J[i-1] (or the ground) and J[i]
        if i > 0:
            K[i - 1, i - 1] += k[i]
            K[i - 1, i] -= k[i]
            K[i, i - 1] -= k[i]
    return np.diag(np.asarray(J, float)), K


def _reduced(m, k3, tau_c):
    """Inertias and stiffnesses reduced to the rocker axis (MODEL.md's simplified model).

    Camshaft axis -> rocker axis: angle ratio tau_c*tau_b, so J and k divide by its square;
    follower axis -> rocker axis: ratio tau_b.
    """
    rc = (tau_c * m.tau_b) ** 2
    rf = m.tau_b**2
    J = [m.J1 / rc, m.J2 / rc, m.J3 / rf, m.J4, m.J5]
    k = [m.k1 / rc, m.k2 / rc, k3 / rf, m.k4, m.k5]
    return J, k


@pytest.mark.parametrize("k3_name", ["low", "high"])
@pytest.mark.parametrize("tau_c", [None, 0.3, 0.8])
def test_chain_frequencies_match_scipy_eigh(k3_name, tau_c):
    """modal.natural_frequencies = sqrt(eig(K, M))/2pi of the chain assembled here."""
    m = M
    k3 = m.k3_low if k3_name == "low" else m.k3_high
    tc = m.cam_law.tau_c_average if tau_c is None else tau_c
    Mm, K = _chain_matrices(*_reduced(m, k3, tc))
    w2, vecs = eigh(K, Mm)
    f_ref = np.sqrt(w2) / TWO_PI
    f, phi = natural_frequencies(m, k3_name, tau_c=tau_c)
    np.testing.assert_allclose(f, f_ref, rtol=1e-6)
    assert np.all(np.diff(f) > 0)
    # mode shapes: the same vectors up to sign, each scaled to a largest |component| of 1
    ref = vecs / np.abs(vecs).max(axis=0)
    for j in range(5):
        s = np.sign(ref[np.argmax(np.abs(ref[:, j])), j] * phi[np.argmax(np.abs(ref[:, j])), j])
        np.testing.assert_allclose(phi[:, j], s * ref[:, j], atol=1e-6)
        assert np.abs(phi[:, j]).max() == pytest.approx(1.0)


def test_chain_frequencies_numeric_k3():
    """A k3 given as a number is used as such (k3 between the two contact stiffnesses)."""
    k3 = 30000.0
    Mm, K = _chain_matrices(*_reduced(M, k3, M.cam_law.tau_c_average))
    f_ref = np.sqrt(eigh(K, Mm, eigvals_only=True)) / TWO_PI
    np.testing.assert_allclose(natural_frequencies(M, k3)[0], f_ref, rtol=1e-6)


def test_uniform_chain_closed_form():
    """A uniform fixed-free chain of N = 5 equal masses J and springs k:
    omega_j = 2 sqrt(k/J) sin((2j - 1) pi / (2 (2N + 1))), j = 1..N.

    With tau_c = 1/tau_b the camshaft axis is the rocker axis (ratio 1), so J1 = J2 = J,
    k1 = k2 = k there; the follower axis is scaled by tau_b^2: J3 = J tau_b^2, k3 = k tau_b^2.
    """
    J, k = 2e-3, 5000.0
    tb = M.tau_b
    m = M.with_(J1=J, J2=J, J3=J * tb**2, J4=J, J5=J, k1=k, k2=k, k3_high=k * tb**2, k4=k,
                k5=k)
    N = 5
    w = 2 * math.sqrt(k / J) * np.sin((2 * np.arange(1, N + 1) - 1) * math.pi / (2 * (2 * N + 1)))
    f, _ = natural_frequencies(m, "high", tau_c=1.0 / tb)
    np.testing.assert_allclose(f, w / TWO_PI, rtol=1e-9)


def test_two_dof_limit_closed_form():
    """k2, k4, k5 made rigid: J1+J2 on the camshaft and J3+J4+J5 on the rocker side move as two
    bodies, ground-ka-Ja-kb-Jb, whose frequencies solve
    Ja Jb w^4 - (Ja kb + Jb (ka + kb)) w^2 + ka kb = 0; the three other modes, whose springs
    are 1e6 times stiffer, go far higher."""
    tc = 0.5
    big = 1e6
    m = M.with_(k2=M.k2 * big, k4=M.k4 * big, k5=M.k5 * big)
    rc, rf = (tc * m.tau_b) ** 2, m.tau_b**2
    Ja, Jb = (m.J1 + m.J2) / rc, m.J3 / rf + m.J4 + m.J5
    ka, kb = m.k1 / rc, m.k3_high / rf
    a, b, c = Ja * Jb, -(Ja * kb + Jb * (ka + kb)), ka * kb
    disc = math.sqrt(b * b - 4 * a * c)
    w2 = np.array([(-b - disc) / (2 * a), (-b + disc) / (2 * a)])
    f, phi = natural_frequencies(m, "high", tau_c=tc)
    np.testing.assert_allclose(f[:2], np.sqrt(w2) / TWO_PI, rtol=1e-4)
    assert f[2] > 20 * f[1]
    # in the two low modes J1, J2 move together, and J3 (scaled to the rocker axis), J4, J5 too
    for j in range(2):
        assert phi[0, j] == pytest.approx(phi[1, j], abs=1e-4)
        assert phi[2, j] == pytest.approx(phi[3, j], abs=1e-4)
        assert phi[3, j] == pytest.approx(phi[4, j], abs=1e-4)


# --------------------------------------------------------------------------------------------
# Coulomb friction in the finite-difference kernel (integrate.py)
# --------------------------------------------------------------------------------------------

def test_set_valued_friction_closed_form():
    """_creep(v, b, 0): the bare set-valued law removes b from |v| and never reverses it."""
    for v, b in [(3.0, 1.0), (-3.0, 1.0), (0.5, 1.0), (-0.5, 1.0), (1.0, 1.0), (0.0, 0.2),
                 (2.0, 0.0)]:
        want = math.copysign(max(abs(v) - b, 0.0), v)
        assert _creep(v, b, 0.0) == pytest.approx(want, abs=1e-15)


@settings(max_examples=300, deadline=None)
@given(w=st.floats(-50.0, 50.0), b=st.floats(0.0, 10.0), vs=st.floats(1e-6, 1e-1))
def test_creep_solves_the_implicit_tanh_law(w, b, vs):
    """_creep(w, b, vs) = u with u = w - b tanh(u / vs): between 0 and w (friction never
    reverses a velocity), within b of w, and the set-valued answer once it slides fast."""
    u = _creep(w, b, vs)
    assert u == pytest.approx(w - b * math.tanh(u / vs), abs=1e-9 * max(1.0, abs(w)))
    assert min(0.0, w) - 1e-12 <= u <= max(0.0, w) + 1e-12
    assert abs(u - w) <= b + 1e-12
    if abs(w) > b + 25.0 * vs:
        assert u == pytest.approx(_creep(w, b, 0.0), abs=1e-12 * max(1.0, abs(w)))


def _isolated(**friction):
    """The nominal machine with every coupling made negligible: stiffnesses 1e-12 N m/rad, no
    damping, no backlash, no traverse friction, no Coulomb friction except `friction`."""
    tiny = 1e-12
    base = dict(k1=tiny, k2=tiny, k3_low=tiny, k3_high=tiny, k4=tiny, k5=tiny, q=0.0,
                g1=0.0, g2=0.0, g3=0.0, g4=0.0, Mfb1=0.0, Mfb2=0.0, Mfb4=0.0,
                Mf1=0.0, Mf2=0.0, Mf3=0.0, Mf4=0.0)
    return M.with_(**{**base, **friction})


def _coast(p, i, v0, dt, n, x2=0.0):
    """Run the kernel from q = (0, x2, 0, 0, 0) with only inertia i moving at v0; velocity after
    each step (from the positions: q+ = q + dt*v+), and the times that velocity belongs to."""
    tab = d.cam_coefficients(M.cam_law.table())
    q = np.zeros(5)
    q[1] = x2
    v = np.zeros(5)
    v[i] = v0
    sim = Sim(p=p, tab=tab, dt=dt, q=q, v=v)
    rows = sim.run(n, 1)
    col = ("alpha1", "alpha2", "beta3", "gamma4", "gamma5")[i]
    x = np.append(rows[:, C[col]], sim.q[i])
    return np.diff(x) / dt, rows[:, C["t"]] + dt, x


COAST_T_STOP = 0.05373  # s, not a whole number of steps


@pytest.mark.parametrize("i", [0, 1, 2, 3])
@pytest.mark.parametrize("v0", [3.0, -2.0])
def test_kernel_coulomb_coast_stops_at_J_v0_over_Mf(i, v0):
    """One inertia J_i (i = 1..4) coasting from v0 against its Coulomb friction Mf alone,
    under the bare set-valued law (p[VS] = 0).

    Checked against the continuous solution v(t) = v0 - sign(v0) Mf/J t, t_stop = J |v0| / Mf:
    - while it slides, the deceleration is exactly Mf/J (the kernel's velocity after each step
      equals v0 - sign(v0) Mf/J (t + dt) to 1e-9 of v0);
    - the first step ending at rest ends within one step after t_stop;
    - after that the velocity is exactly zero: no reversal, no creeping;
    - the distance travelled is J v0^2 / (2 Mf), to within one step's travel |v0| dt.
    """
    J = (M.J1, M.J2, M.J3, M.J4)[i]
    Mf = J * abs(v0) / COAST_T_STOP
    m = _isolated(**{f"Mf{i + 1}": Mf})
    p = d.pack(m, 160.0)
    p[d.VS] = 0.0  # the bare set-valued law (the twin's creep is tested below)
    dt = 1e-4
    n = int(1.5 * COAST_T_STOP / dt)
    u, t_end, x = _coast(p, i, v0, dt, n)
    moving = np.abs(u) > 0
    first_rest = int(np.argmin(moving))
    assert not moving[first_rest] and moving[:first_rest].all()
    assert COAST_T_STOP - 1e-12 <= t_end[first_rest] <= COAST_T_STOP + dt + 1e-12
    want = v0 - math.copysign(Mf / J, v0) * t_end[:first_rest]
    np.testing.assert_allclose(u[:first_rest], want, atol=1e-9 * abs(v0))
    assert np.all(u[first_rest:] == 0.0)
    assert np.all(np.sign(u) * np.sign(v0) >= 0)
    travel = x[-1] - x[0]
    assert travel == pytest.approx(math.copysign(J * v0**2 / (2 * Mf), v0), abs=abs(v0) * dt)


def test_kernel_process_load_window_friction_on_J5():
    """J5 (no bearing friction of its own) coasting inside the process-load window: the window's
    torque bound PL_T acts as Coulomb friction through the kernel's coupled solver (the bare
    set-valued law: projected Gauss-Seidel), so J5 stops at t = J5 v0 / PL_T, within one step,
    and stays stopped; outside the window the same J5 keeps its speed (nothing else acts on it)."""
    v0 = 2.0
    T = M.J5 * v0 / COAST_T_STOP
    m = _isolated()
    _, p, _ = effects.apply(m, 160.0, Effect("process_load",
                                             {"torque": T, "from_deg": 80.0, "to_deg": 120.0}))
    p[d.VS] = 0.0  # the bare set-valued law
    dt = 1e-4
    n = int(1.5 * COAST_T_STOP / dt)
    # inside: the camshaft stays at 100 deg (it is not moving and nothing pushes it)
    u, t_end, _ = _coast(p.copy(), 4, v0, dt, n, x2=math.radians(100.0))
    first_rest = int(np.argmax(np.abs(u) < 1e-12))
    assert COAST_T_STOP - 1e-12 <= t_end[first_rest] <= COAST_T_STOP + dt + 1e-12
    np.testing.assert_allclose(u[:first_rest], v0 - T / M.J5 * t_end[:first_rest],
                               atol=1e-9 * v0)
    assert np.all(np.abs(u[first_rest:]) < 1e-12)
    assert np.all(u > -1e-12)
    # outside (camshaft at 200 deg): no torque on J5 at all
    u, _, _ = _coast(p.copy(), 4, v0, dt, n, x2=math.radians(200.0))
    np.testing.assert_allclose(u, v0, rtol=1e-9)


@settings(max_examples=200, deadline=None)
@given(vfree=st.lists(st.floats(-0.05, 0.05), min_size=5, max_size=5),
       start=st.lists(st.floats(-3e-4, 3e-4), min_size=8, max_size=8),
       r=st.floats(-0.01, 0.01))
@example(vfree=[2.9166848561733484e-4, 0.0, 0.0, 0.0, 0.0],
         start=[1.7387581978779975e-4, -9.381916847841609e-06, 0.0, 3e-4, 0.0,
                7.594415651318175e-05, 0.0, 0.0],
         r=1.7387581978779975e-4)  # drawn once in CI: J2's residual 4.7e-13, 5e-9 vs
def test_coupled_creep_solves_every_contact_law(vfree, start, r):
    """_solve_creep on the coupled contacts the kernel builds (traverse friction in backlash
    1, 2 and 4, the process-load window, Coulomb on J1..J4), from any warm start: the new
    velocities satisfy J (v - vfree) = sum_j a_j P_j with every P_j = -bound_j tanh(w_j / v_s)
    of its relative velocity after the step, and the impulses it leaves are those P_j."""
    J = np.array([M.J1, M.J2, M.J3, M.J4, M.J5])
    Jinv = 1.0 / J
    dt, vs = 1e-4, d.V_S
    c = np.empty((8, 9))
    nc = 0
    for kind, (ia, ga, ib, gb, off, mf) in enumerate([
            (0, -1.0, -1, 0.0, 16.7 + r, M.Mfb1), (0, 1.0, 1, -1.0, r, M.Mfb2),
            (2, M.tau_b, 3, -1.0, r, M.Mfb4), (4, 1.0, -1, 0.0, 0.0, 0.5),
            (0, 1.0, -1, 0.0, 0.0, M.Mf1), (1, 1.0, -1, 0.0, 0.0, M.Mf2),
            (2, 1.0, -1, 0.0, 0.0, M.Mf3), (3, 1.0, -1, 0.0, 0.0, M.Mf4)]):
        nc = _add_contact(c, nc, kind, ia, ga, ib, gb, off, mf * dt, start[kind], Jinv)
    vf = np.array(vfree) + np.array([16.7, 16.7, 0.0, 0.0, 0.0])  # the drive near its speed
    v = np.zeros(5)
    _solve_creep(c, nc, v, vf, J, vs, np.empty((5, 8)))
    impulse = np.zeros(5)
    for j in range(nc):
        ia, ga, ib, gb, off, bnd = int(c[j, 0]), c[j, 1], int(c[j, 2]), c[j, 3], c[j, 4], c[j, 5]
        w = off + ga * v[ia] + (gb * v[ib] if ib >= 0 else 0.0)
        P = -bnd * math.tanh(w / vs)
        assert c[j, 7] == pytest.approx(P, abs=1e-9 * bnd)
        impulse[ia] += ga * P
        if ib >= 0:
            impulse[ib] += gb * P
    # the solver stops at a step of 1e-4 vs; with tanh's curvature (bound / vs^2) that leaves
    # the velocities up to a few 1e-9 vs from the root (5e-9 vs on J2 in one case drawn), so
    # they are held to 1e-7 vs: a solve with vs 1 % off still fails it
    np.testing.assert_allclose(J * (v - vf), impulse, atol=1e-7 * vs * float(J.max()))


# the contacts the kernel builds, by kind: (i_a, g_a, i_b, g_b, offset, friction torque)
def _kernel_contacts(r: float, mf: float) -> list[tuple]:
    return [(0, -1.0, -1, 0.0, 16.7 + r, M.Mfb1), (0, 1.0, 1, -1.0, r, M.Mfb2),
            (2, M.tau_b, 3, -1.0, r, M.Mfb4), (4, 1.0, -1, 0.0, 0.0, mf),
            (0, 1.0, -1, 0.0, 0.0, M.Mf1), (1, 1.0, -1, 0.0, 0.0, M.Mf2),
            (2, 1.0, -1, 0.0, 0.0, M.Mf3), (3, 1.0, -1, 0.0, 0.0, M.Mf4)]


def _pgs_reference(c, nc, vfree, Jinv, sweeps: int = 20_000):
    """Projected Gauss-Seidel in plain Python from zero impulses: a second, independent path to
    the set-valued law's velocities (it may still be short of them after its sweeps: where a
    sticking belt couples a light inertia to a heavy one it moves by 1e-7 of a bound a sweep)."""
    P = np.zeros(nc)
    v = np.array(vfree, dtype=float)
    for _ in range(sweeps):
        moved = 0.0
        for j in range(nc):
            ia, ga, ib, gb, off, bnd, inv_s = (int(c[j, 0]), c[j, 1], int(c[j, 2]), c[j, 3],
                                               c[j, 4], c[j, 5], c[j, 6])
            w = off + ga * v[ia] + (gb * v[ib] if ib >= 0 else 0.0)
            pn = min(max(P[j] - inv_s * w, -bnd), bnd)
            dp = pn - P[j]
            if dp:
                P[j] = pn
                v[ia] += ga * dp * Jinv[ia]
                if ib >= 0:
                    v[ib] += gb * dp * Jinv[ib]
                moved = max(moved, abs(dp) / bnd)
        if moved < 1e-15:
            break
    return v


def _set_valued_energy(c, nc, v, vfree, J) -> float:
    """What the set-valued step minimizes: J/2 |v - vfree|^2 + sum_j bound_j |w_j(v)|."""
    e = 0.5 * float(np.sum(J * (v - vfree) ** 2))
    for j in range(nc):
        ib = int(c[j, 2])
        w = c[j, 4] + c[j, 1] * v[int(c[j, 0])] + (c[j, 3] * v[ib] if ib >= 0 else 0.0)
        e += c[j, 5] * abs(w)
    return e


@settings(max_examples=300, deadline=None)
@given(vfree=st.lists(st.floats(-0.05, 0.05), min_size=5, max_size=5),
       kinds=st.sets(st.integers(0, 7), min_size=1), r=st.floats(-0.01, 0.01),
       scale=st.floats(0.1, 30.0), rigid=st.booleans())
@example(vfree=[0.0] * 5, kinds={0, 1, 2, 6, 7}, r=5.960464477539063e-08, scale=2.0,
         rigid=False)  # a sticking belt 4 drags J4 (plain Gauss-Seidel: 1e5 sweeps short)
def test_set_valued_contacts_are_solved_exactly(vfree, kinds, r, scale, rigid):
    """The bare set-valued law on any set of the contacts the kernel builds (the rigid drive
    leaves out those on J1 and J2), bounds from a tenth to thirty times the machine's, by the
    exact solve and by the kernel's (Gauss-Seidel, then the exact solve): J (v - vfree) is the
    sum of the impulses it leaves, each within its bound, opposing its contact's sliding, and a
    contact inside its bound does not slide (the conditions that make v the minimum of the
    convex step energy); and no plain Gauss-Seidel, swept from zero, reaches a lower energy."""
    J = np.array([M.J1, M.J2, M.J3, M.J4, M.J5])
    Jinv = 1.0 / J
    dt = 1e-4 * scale
    vf = np.array(vfree) + np.array([16.7, 16.7, 0.0, 0.0, 0.0])
    for solve in ("exact", "kernel"):
        c = np.empty((8, 9))
        nc = 0
        for kind, (ia, ga, ib, gb, off, mf) in enumerate(_kernel_contacts(r, 0.5)):
            if kind in kinds and not (rigid and ia < 2):
                nc = _add_contact(c, nc, kind, ia, ga, ib, gb, off, mf * dt, 0.0, Jinv)
        if nc == 0:
            return
        v = vf.copy()
        if solve == "exact":
            _exact_contacts(c, nc, v, vf, J, np.zeros((5, 8)))
        else:
            _solve_contacts(c, nc, v, vf, J, Jinv, np.zeros((5, 8)))
        bmax = float(np.max(c[:nc, 5]))
        vscale = bmax * float(Jinv.max())
        impulse = np.zeros(5)
        for j in range(nc):
            ia, ga, ib, gb, off, bnd = (int(c[j, 0]), c[j, 1], int(c[j, 2]), c[j, 3], c[j, 4],
                                        c[j, 5])
            P = c[j, 7]
            w = off + ga * v[ia] + (gb * v[ib] if ib >= 0 else 0.0)
            assert abs(P) <= bnd * (1.0 + 1e-12)
            assert P * w <= 1e-12 * bnd * vscale  # the impulse opposes the sliding
            if abs(P) < bnd * (1.0 - 1e-9):
                assert abs(w) <= 1e-9 * vscale  # inside its bound: it sticks
            impulse[ia] += ga * P
            if ib >= 0:
                impulse[ib] += gb * P
        np.testing.assert_allclose(J * (v - vf), impulse, atol=1e-9 * bmax)
        ref = _pgs_reference(c, nc, vf, Jinv)
        assert _set_valued_energy(c, nc, v, vf, J) <= (
            _set_valued_energy(c, nc, ref, vf, J) + 1e-9 * bmax * vscale)


@pytest.mark.parametrize("ratio", [0.2, 0.6, 0.9])
def test_kernel_creep_under_a_steady_load(ratio):
    """J5 held inside the process-load window (bound PL_T) against a steady torque T < PL_T: it
    creeps at the speed where the tanh law carries T, v = v_s atanh(T / PL_T), whatever the
    step (the coupled solver's Newton path). The torque: an unbalance at sin = -1, which the
    few microradians of creep leave unchanged to 1e-9."""
    PL = 0.05
    T = ratio * PL
    m = _isolated()
    _, p, _ = effects.apply(m, 160.0, Effect("process_load",
                                             {"torque": PL, "from_deg": 80.0, "to_deg": 120.0}))
    p[d.UNB_T], p[d.UNB_PH] = T, -math.pi / 2  # -T sin(gamma5 - pi/2) = T cos(gamma5) ~ T
    p[d.VS] = d.V_S
    want = p[d.VS] * math.atanh(ratio)
    for dt in (1e-4, 2.5e-5):
        u, _, _ = _coast(p.copy(), 4, 0.0, dt, int(0.05 / dt), x2=math.radians(100.0))
        assert u[-1] == pytest.approx(want, rel=1e-3)
        assert np.all(u >= 0.0)


def test_belts_carry_the_drive_on_their_teeth_at_low_speed():
    """At 20 rpm the traverse friction (Mfb 3 N m) could carry the whole drive (0.8 N m of
    bearing friction) with the belts anywhere inside their backlash: the set-valued law keeps
    them where the rigid start puts them, mid-gap, and the drive then has no 6 Hz mode at all.
    Creep takes them onto their loaded flanks, as a real belt and MODEL.md's reference: in the
    twin's steady state both belts are stretched beyond half their backlash, and the camshaft
    speed swings."""
    ss = steady_state(M, 20.0)
    assert ss.periodic
    a0 = 0.0  # the cycle starts at alpha0 = 0
    d1 = a0 - ss.x0[0]
    d2 = ss.x0[0] - ss.x0[1]
    assert d1 > M.g1 / 2 + 0.5 * M.Mf1 / M.k1 and d2 > M.g2 / 2 + 0.5 * M.Mf2 / M.k2
    speed = ss.cycle[:, C["dalpha2"]]
    assert (speed.max() - speed.min()) / speed.mean() > 0.01


# --------------------------------------------------------------------------------------------
# The effects of EFFECTS.md at hand-computed points
# --------------------------------------------------------------------------------------------

def test_input_speed_ripple():
    """alpha0 = Omega t + a sin(n Omega t + phase), its first and second time derivatives."""
    rpm, a, n, ph = 160.0, 0.01, 3, 0.7
    _, p, _ = effects.apply(M, rpm, Effect("input_speed_ripple",
                                           {"amplitude": a, "order": n, "phase": ph}))
    Om = rpm * TWO_PI / 60.0
    for t in (0.0, 0.0123, 0.2, 1.7):
        th = n * Om * t + ph
        a0, da0, dda0 = d.input_motion(p, t)
        assert a0 == pytest.approx(Om * t + a * math.sin(th), abs=1e-12)
        assert da0 == pytest.approx(Om + a * n * Om * math.cos(th), rel=1e-12)
        assert dda0 == pytest.approx(-a * (n * Om) ** 2 * math.sin(th), rel=1e-9, abs=1e-9)
    # at t = 0 with phase pi/2: alpha0 = a, speed exactly Omega (cos = 0)
    _, p, _ = effects.apply(M, rpm, Effect("input_speed_ripple",
                                           {"amplitude": a, "order": n, "phase": math.pi / 2}))
    a0, da0, _ = d.input_motion(p, 0.0)
    assert a0 == pytest.approx(a) and da0 == pytest.approx(Om)


def test_cam_profile_error_nodes():
    """B gains height (1 + cos(2 pi (alpha2 - c)/w))/2 for |alpha2 - c| < w/2 (mod 2 pi):
    height at the centre, height/2 at c +- w/4, 0 at and beyond the edges; tau_c gains its
    derivative -height pi/w sin(2 pi (alpha2 - c)/w)."""
    h, c, w = 2e-3, 100.0, 20.0
    _, _, nodes = effects.apply(M, 160.0, Effect("cam_profile_error",
                                                 {"height": h, "center_deg": c, "width_deg": w}))
    base = M.cam_law.table()
    n = base.shape[0]
    assert n == 3600  # 0.1 deg between nodes: node i sits at i/10 deg
    dB = nodes[:, 0] - base[:, 0]
    at = lambda deg: round(deg * 10) % n  # noqa: E731
    assert dB[at(c)] == pytest.approx(h, rel=1e-12)
    assert dB[at(c - w / 4)] == pytest.approx(h / 2, rel=1e-9)
    assert dB[at(c + w / 4)] == pytest.approx(h / 2, rel=1e-9)
    assert dB[at(c - w / 2)] == pytest.approx(0.0, abs=1e-15)
    assert dB[at(c + w / 2)] == pytest.approx(0.0, abs=1e-15)
    outside = np.ones(n, bool)
    outside[at(c - w / 2):at(c + w / 2) + 1] = False
    assert np.all(dB[outside] == 0.0)
    deg = np.arange(n) / 10.0
    inside = ~outside
    x = np.radians(deg[inside] - c)
    wr = math.radians(w)
    np.testing.assert_allclose(dB[inside], h * (1 + np.cos(TWO_PI * x / wr)) / 2, atol=1e-15)
    dtc = nodes[inside, 1] - base[inside, 1]
    np.testing.assert_allclose(dtc, -h * math.pi / wr * np.sin(TWO_PI * x / wr), atol=1e-12)
    # between the nodes, through the kernel's interpolant: B and tau_c at 96.37 deg
    tab, tab0 = d.cam_coefficients(nodes), d.cam_coefficients(base)
    a2 = math.radians(96.37)
    B1, tc1 = d.cam_eval(tab, a2)
    B0, tc0 = d.cam_eval(tab0, a2)
    x = a2 - math.radians(c)
    bump, slope = B1 - B0, tc1 - tc0
    assert bump == pytest.approx(h * (1 + math.cos(TWO_PI * x / wr)) / 2, abs=1e-9)
    assert slope == pytest.approx(-h * math.pi / wr * math.sin(TWO_PI * x / wr), abs=1e-7)


def test_cam_profile_error_wraps_past_360():
    """A bump centred at 355 deg, 20 deg wide, covers 345..5 deg: height/2 at 350 and at 0 deg."""
    h = -1e-3  # a dent
    nodes = effects.cam_bump_nodes(M.cam_law.table(), h, 355.0, 20.0)
    dB = nodes[:, 0] - M.cam_law.table()[:, 0]
    assert dB[3550] == pytest.approx(h)
    assert dB[3500] == pytest.approx(h / 2) and dB[0] == pytest.approx(h / 2)
    assert dB[3450] == pytest.approx(0.0, abs=1e-15) and dB[50] == pytest.approx(0.0, abs=1e-15)
    assert np.all(dB[51:3450] == 0.0)


def test_sensor_gravity_is_a_measurement_only():
    """a_t = R_a ddgamma5 + 9.81 cos(gamma5 + phase); the dynamics (p, cam table) unchanged."""
    ph = 0.4
    eff = Effect("sensor_gravity", {"phase": ph})
    g5 = np.array([0.0, -ph, math.pi / 3 - ph, 1.0])
    dd = np.array([100.0, -50.0, 0.0, 1234.5])
    want = M.R_a * dd + 9.81 * np.array([math.cos(ph), 1.0, 0.5, math.cos(1.0 + ph)])
    np.testing.assert_allclose(effects.measure(eff, g5, dd, M.R_a), want, rtol=1e-12)
    np.testing.assert_allclose(effects.measure(None, g5, dd, M.R_a), M.R_a * dd, rtol=1e-15)
    m1, p1, n1 = effects.apply(M, 160.0, eff)
    assert m1 == M
    assert np.array_equal(p1, d.pack(M, 160.0))
    assert np.array_equal(n1, M.cam_law.table())


@pytest.mark.parametrize(("name", "field", "value", "index"), [
    ("flywheel_change", "J2", 0.2, d.J2),
    ("belt_stiffness_loss", "k4", 1500.0, d.K4),
    ("friction_increase", "Mf2", 2.5, d.MF2),
    ("cam_backlash", "g3", 3e-3, d.G3),
])
def test_drifts_set_the_machine_parameter(name, field, value, index):
    """A drift changes that one parameter of the machine and of the packed vector, no other."""
    m1, p1, nodes = effects.apply(M, 160.0, Effect(name, {field: value}))
    assert getattr(m1, field) == value
    assert m1 == M.with_(**{field: value})
    p0 = d.pack(M, 160.0)
    changed = np.nonzero(p1 != p0)[0]
    assert list(changed) == [index] and p1[index] == value
    assert np.array_equal(nodes, M.cam_law.table())


def _forces(p, tab, t, q, v):
    return d.smooth_forces(p, tab, t, *q, *v)


@pytest.mark.parametrize("element", [1, 2, 4])
def test_belt_meshing_adds_to_the_element_deflection(element):
    """delta_i gains e = a sin(N theta) (theta: the angle of the element's driving pulley: the
    input alpha0 for 1, alpha1 for 2, beta3 for 4), so its rate gains a N cos(N theta) theta'.
    In contact (beyond the backlash, pushing), the element torque changes by
    k_i e + q k_i de/dt, exactly: checked on T_i and on the two inertias it joins."""
    rpm, a, N = 160.0, 5e-4, 19
    m = M
    _, p, _ = effects.apply(m, rpm, Effect("belt_meshing",
                                           {"amplitude": a, "teeth": N, "element": element}))
    p0 = d.pack(m, rpm)
    tab = d.cam_coefficients(m.cam_law.table())
    t = 0.0317
    Om = p0[d.OMEGA]
    a0 = Om * t
    tb = m.tau_b
    # a state where every element is 0.01 rad beyond its backlash, rates chosen by hand
    a1 = a0 - (m.g1 / 2 + 0.01)
    a2 = a1 - (m.g2 / 2 + 0.01)
    b3 = 0.21
    g4 = tb * b3 - (m.g4 / 2 + 0.01)
    q = (a1, a2, b3, g4, g4 - 0.001)
    v = (Om * 1.01, Om * 0.99, 0.8, tb * 0.8 - 0.05, tb * 0.8 - 0.04)
    F0 = _forces(p0, tab, t, q, v)
    F1 = _forces(p, tab, t, q, v)
    theta, rate, k, Ti = {1: (a0, Om, m.k1, None), 2: (a1, v[0], m.k2, None),
                          4: (b3, v[2], m.k4, 10)}[element]
    e = a * math.sin(N * theta)
    de = a * N * math.cos(N * theta) * rate
    dT = k * e + m.q * k * de
    assert abs(dT) > 1e-3  # the state is one where the error shows
    dF = np.array(F1[:5]) - np.array(F0[:5])
    want = np.zeros(5)
    if element == 1:
        want[0] = dT
    elif element == 2:
        want[0], want[1] = -dT, dT
    else:
        want[2], want[3] = -tb * dT, dT
        assert F1[Ti] - F0[Ti] == pytest.approx(dT, rel=1e-9)
    np.testing.assert_allclose(dF, want, rtol=1e-9, atol=1e-9)
    # the part of the sliding rate the error adds (r1, r2, r4)
    r = dict(zip((1, 2, 4), F1[12:15], strict=True))
    assert r[element] == pytest.approx(de, rel=1e-12)
    assert all(r[j] == 0.0 for j in r if j != element)


def test_belt_meshing_small_amplitude_element4_torque():
    """The brief's form: for a small amplitude at zero deflection rate, T4 changes by
    k4 amplitude sin(teeth beta3) (the damper sees only the error's own rate, v3 = 0 here)."""
    rpm, a, N = 160.0, 1e-5, 30
    _, p, _ = effects.apply(M, rpm, Effect("belt_meshing",
                                           {"amplitude": a, "teeth": N, "element": 4}))
    p0 = d.pack(M, rpm)
    tab = d.cam_coefficients(M.cam_law.table())
    b3 = 0.5
    q = (0.0, 0.0, b3, M.tau_b * b3 - (M.g4 / 2 + 0.005), 0.0)
    v = (0.0, 0.0, 0.0, 0.0, 0.0)
    dT4 = _forces(p, tab, 0.0, q, v)[10] - _forces(p0, tab, 0.0, q, v)[10]
    assert dT4 == pytest.approx(M.k4 * a * math.sin(N * b3), rel=1e-9)


def _rhs(p, q, v, v_s=1e-7, t=0.01):
    tab = d.cam_coefficients(M.cam_law.table())
    return d.rhs_regularized(t, np.array([*q, *v], float), p, tab, v_s)


def test_rocker_unbalance_on_J5():
    """-torque sin(gamma5 + phase) added on J5 alone: J5 * (change of ddgamma5)."""
    T, ph = 1.3, 0.9
    _, p, _ = effects.apply(M, 160.0, Effect("rocker_unbalance", {"torque": T, "phase": ph}))
    p0 = d.pack(M, 160.0)
    for g5 in (0.0, 0.3, -ph, math.pi / 2 - ph, 2.0):
        q = (0.1, 0.1, 0.05, 0.15, g5)
        v = (16.0, 16.8, 2.0, 6.0, 6.1)
        dd = _rhs(p, q, v) - _rhs(p0, q, v)
        assert dd[9] * M.J5 == pytest.approx(-T * math.sin(g5 + ph), abs=1e-9)
        assert np.all(dd[:9] == 0.0)
    q = (0.1, 0.1, 0.05, 0.15, math.pi / 2 - ph)
    v = (16.0, 16.8, 2.0, 6.0, 6.1)
    assert (_rhs(p, q, v) - _rhs(p0, q, v))[9] * M.J5 == pytest.approx(-T)


@pytest.mark.parametrize(("lo", "hi", "inside", "outside"), [
    (40.0, 130.0, [40.0, 41.0, 100.0, 129.9, 401.0], [39.9, 130.0, 200.0, 359.0, 0.0]),
    # wrapping past 360: from 300 to 30 deg
    (300.0, 390.0, [300.0, 350.0, 0.0, 10.0, 29.9, 370.0, -20.0],
     [30.0, 100.0, 299.9, 200.0, 391.0]),
    (300.0, 30.0, [300.0, 359.9, 0.5, 29.9], [30.0, 31.0, 180.0, 299.0]),
])
def test_process_load_window(lo, hi, inside, outside):
    """-torque sign(dgamma5) on J5 while the camshaft angle alpha2 is in [from, to) (mod 360
    deg), nothing outside; with tanh friction and a small v_s, tanh = sign to 1e-12."""
    T = 4.0
    _, p, _ = effects.apply(M, 160.0, Effect("process_load",
                                             {"torque": T, "from_deg": lo, "to_deg": hi}))
    p0 = d.pack(M, 160.0)
    for deg, expect_in in [(x, True) for x in inside] + [(x, False) for x in outside]:
        for v5 in (0.7, -0.4):
            q = (math.radians(deg) + 0.001, math.radians(deg), 0.05, 0.15, 0.2)
            v = (16.0, 16.8, 2.0, 6.0, v5)
            dd = _rhs(p, q, v) - _rhs(p0, q, v)
            want = -T * math.copysign(1.0, v5) if expect_in else 0.0
            assert dd[9] * M.J5 == pytest.approx(want, abs=1e-9), (deg, v5)
            assert np.all(dd[:9] == 0.0)
