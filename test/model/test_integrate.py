"""The finite-difference model against the reference, the paper's figures and MODEL.md's map."""

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from ked_twin.model.integrate import C, cycle_change, make_sim, steady_state
from ked_twin.model.machine import nominal
from ked_twin.model.reference import run_reference

M = nominal()


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


@pytest.fixture(scope="module")
def steady():
    return {rpm: steady_state(M, rpm) for rpm in (160.0, 400.0)}


def _reference_cycle(ss, rpm, v_s=1e-3):
    sim = make_sim(M, rpm)
    sim.set_state(ss.x0, 0.0)
    return run_reference(sim, sim.period, t_eval=ss.cycle[:, 0], v_s=v_s)


@pytest.mark.parametrize("rpm", [160.0, 400.0])
def test_matches_solve_ivp_reference(steady, rpm):
    ss = steady[rpm]
    assert ss.periodic
    a = ss.cycle[:, C["ddgamma5"]]
    ref = _reference_cycle(ss, rpm)[:, C["ddgamma5"]]
    assert rms(a) == pytest.approx(rms(ref), rel=5e-3)
    assert cycle_change(a, ref) < 0.03  # pointwise too, not only in RMS


@pytest.mark.parametrize("rpm", [160.0, 400.0])
def test_step_convergence(steady, rpm):
    fine = steady_state(M, rpm, steps_per_period=32)
    assert rms(fine.cycle[:, C["ddgamma5"]]) == pytest.approx(
        rms(steady[rpm].cycle[:, C["ddgamma5"]]), rel=5e-3)


def test_friction_regularization_does_not_matter(steady):
    """The reference's tanh friction: halving and doubling v_s leaves the RMS within 0.5 %."""
    ss = steady[160.0]
    base = rms(_reference_cycle(ss, 160.0, 1e-3)[:, C["ddgamma5"]])
    for v_s in (5e-4, 2e-3):
        a = _reference_cycle(ss, 160.0, v_s)[:, C["ddgamma5"]]
        assert rms(a) == pytest.approx(base, rel=5e-3)
    # and the set-valued friction of the integrator is the v_s -> 0 limit of the same law
    assert rms(ss.cycle[:, C["ddgamma5"]]) == pytest.approx(base, rel=5e-3)


def _speed_swing(ss, rpm):
    """Camshaft speed envelope in % of nominal, over every recorded cycle."""
    sp = np.concatenate([c[:, C["dalpha2"]] for c in ss.cycles]) * 30 / np.pi
    return 100 * (sp.min() / rpm - 1), 100 * (sp.max() / rpm - 1)


def test_camshaft_speed_at_160_and_flywheel(steady):
    lo, hi = _speed_swing(steady[160.0], 160.0)
    assert lo == pytest.approx(-13.2, abs=0.5) and hi == pytest.approx(11.6, abs=0.5)  # MODEL.md
    # J2 tripled: no repeating cycle (MODEL.md says so too), so judge the envelope of 30 cycles
    ss3 = steady_state(M.with_(J2=3 * M.J2), 160.0, check_cycles=30)
    lo3, hi3 = _speed_swing(ss3, 160.0)
    assert -6.0 < lo3 < -2.0 and 2.0 < hi3 < 4.0
    assert (hi - lo) > 2.5 * (hi3 - lo3)  # the paper: +-18 % -> +-2.7 %


def test_rocker_acceleration_peaks(steady):
    assert np.abs(steady[160.0].cycle[:, C["ddgamma5"]]).max() == pytest.approx(2100, rel=0.05)
    assert np.abs(steady[400.0].cycle[:, C["ddgamma5"]]).max() == pytest.approx(15500, rel=0.05)


def test_cam_backlash_raises_peaks(steady):
    ss = steady_state(M.with_(g3=0.002), 400.0)
    assert np.abs(ss.cycle[:, C["ddgamma5"]]).max() > 1.5 * np.abs(
        steady[400.0].cycle[:, C["ddgamma5"]]).max()


def test_rigid_drive_oscillates_around_the_theoretical_curve(steady):
    """Fig. 8: camshaft at exactly nominal speed: the low-passed acceleration is the cam's."""
    rpm = 160.0
    om = rpm * np.pi / 30
    rigid = steady_state(M.with_(rigid_drive=True), rpm)
    assert np.allclose(rigid.cycle[:, C["dalpha2"]], om)

    def lowpass_error(ss):
        rec = ss.cycle
        fs = 1 / (rec[1, 0] - rec[0, 0])
        a = rec[:, C["ddgamma5"]]
        _, _, dtc = M.cam_law.evaluate(om * rec[:, 0])
        theory = M.tau_b * dtc * om**2
        sos = butter(4, 60.0, fs=fs, output="sos")
        def lp(x):
            return sosfiltfilt(sos, np.tile(x, 3))[x.size:2 * x.size]

        return rms(lp(a) - lp(theory)) / rms(theory)

    assert lowpass_error(rigid) < 0.05
    assert lowpass_error(steady[rpm]) > 3 * lowpass_error(rigid)


# MODEL.md's reference map, every speed: settles at these, rattles at 100, 220, 350 (140 slowly).
# The twin's answer is the steadiest branch model.branches finds (a machine runs on one of them)
DISAGREE = {325.0: "borderline: over 8 check cycles (the branch map) no branch repeats (4.8 %), "
                   "over 6 one does; the reference settles",
            350.0: "ours repeats (0.2 %); the reference changes by 5 %: the rattling band sits a "
                   "few rpm higher in ours (and in the independent plant)"}
MAP = ([(r, True) for r in (120.0, 140.0, 160.0, 175.0, 200.0, 235.0, 250.0, 260.0, 280.0,
                            300.0, 325.0, 400.0, 425.0)]
       + [(r, False) for r in (100.0, 220.0, 350.0)])


@pytest.mark.parametrize("rpm,repeats", [
    pytest.param(r, rep, marks=pytest.mark.xfail(strict=r != 325.0, reason=DISAGREE[r]))
    if r in DISAGREE else (r, rep) for r, rep in MAP])
def test_model_md_map(rpm, repeats):
    from ked_twin.analysis.evaluation import STEPS
    from ked_twin.model.branches import find_branches

    best = find_branches(M, rpm, spp=STEPS)[0]
    assert best.periodic == repeats, (best.origin, best.change)
    if not repeats:
        assert best.change > 0.04


def test_a_carried_jacobian_lands_on_the_fresh_solves_cycle():
    """A fit's shooting starts from its branch's Jacobian: the machine with an unbalance from
    the nominal orbit reaches the cycle a solve with fresh Jacobians reaches, and so does one
    started from a Jacobian that is plainly wrong (a step with it does not help, and a fresh
    one is computed)."""
    from ked_twin.analysis.evaluation import STEPS
    from ked_twin.model import effects as fx
    from ked_twin.model.integrate import cycle_jacobian

    rpm = 251.3
    base = steady_state(M, rpm, steps_per_period=STEPS)
    J = cycle_jacobian(M, rpm, base.x0, steps_per_period=STEPS)
    m2, p, tab = fx.apply(M, rpm, (fx.Effect("rocker_unbalance", {"torque": 1.0, "phase": 2.0}),))
    kw = dict(p=p, tab=tab, x0=base.x0, max_newton=6, check_cycles=2, steps_per_period=STEPS)
    fresh = steady_state(m2, rpm, **kw)
    acc = fresh.cycle[:, C["ddgamma5"]]
    assert fresh.change < 2e-3  # the scheme's own cycle-to-cycle jitter is 1-2e-3 here
    assert cycle_change(acc, base.cycle[:, C["ddgamma5"]]) > 0.02  # the unbalance shows
    for jac in (J, 50.0 * np.eye(10)):
        ss = steady_state(m2, rpm, jacobian=jac, **kw)
        assert ss.change < 1e-3
        assert cycle_change(ss.cycle[:, C["ddgamma5"]], acc) < 2e-3


def test_a_stalled_warm_start_stops_at_the_schemes_jitter(monkeypatch):
    """With stall_tol, a warm-started solve whose cycles repeat to the scheme's own jitter
    and that a step with the carried-over Jacobian no longer improves stops there: fewer
    cycles run (no fresh Jacobian, no long line search), and the cycle is the one the full
    effort reaches, within that jitter."""
    from ked_twin.analysis.evaluation import STEPS
    from ked_twin.model import effects as fx
    from ked_twin.model.integrate import Sim, cycle_jacobian

    rpm = 251.3
    base = steady_state(M, rpm, steps_per_period=STEPS)
    J = cycle_jacobian(M, rpm, base.x0, steps_per_period=STEPS)
    m2, p, tab = fx.apply(M, rpm, (fx.Effect("rocker_unbalance", {"torque": 1.0, "phase": 2.0}),))
    runs = []
    real = Sim.run

    def counted(self, n, stride=1):
        runs.append(n)
        return real(self, n, stride)

    monkeypatch.setattr(Sim, "run", counted)
    out = {}
    for stall in (0.0, 3e-3):
        runs.clear()
        # a Newton tolerance below the jitter: every step after the first stalls
        ss = steady_state(m2, rpm, p=p, tab=tab, x0=base.x0, max_newton=6, check_cycles=2,
                          steps_per_period=STEPS, jacobian=J, newton_tol=1e-5, stall_tol=stall)
        out[stall] = (len(runs), ss.change, ss.cycle[:, C["ddgamma5"]])
    assert out[3e-3][0] < out[0.0][0], (out[3e-3][0], out[0.0][0])
    assert out[3e-3][1] < 3e-3
    assert cycle_change(out[3e-3][2], out[0.0][2]) < 3e-3
