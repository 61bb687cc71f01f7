"""Direct unit tests of the analysis core and the running twin, on synthetic inputs whose
answers are known by construction: residual signature, cycle comparison, scoring, the
tachometer-offset helpers and model.runner.Runner."""

import itertools
import math

import numpy as np
import pytest

from ked_twin.analysis.compare import TwinCycle, align_to_tacho, compare_cycle, complete_cycles
from ked_twin.analysis.offset import correlation_length, estimate
from ked_twin.analysis.residual import describe, signature
from ked_twin.analysis.scoring import (
    ANGLE_TOL_DEG,
    REL_TOL,
    off_by_uncertainty,
    param_error,
    score,
)
from ked_twin.model import dynamics as d
from ked_twin.model.integrate import COLS, C
from ked_twin.model.machine import nominal
from ked_twin.model.runner import Runner

M = nominal()
TWO_PI = 2.0 * math.pi
N = 720
GRID = np.arange(N) * (TWO_PI / N)   # camshaft angle of each instant of a cycle
DEG = np.degrees(GRID)


def rms(x):
    return float(np.sqrt(np.mean(np.asarray(x) ** 2)))


# --------------------------------------------------------------------------------------------
# residual.py
# --------------------------------------------------------------------------------------------

def test_signature_order_amplitude_is_exact():
    """A sin(k alpha2) has order k on top, with amplitude A (one-sided spectrum); with k = 6 a
    30 deg sector spans half a period, so each holds 1/12 of the energy; relative_rms =
    rms(residual)/rms(measured)."""
    A, k = 3.0, 6
    res = A * np.sin(k * GRID)
    meas = 40.0 * np.sin(2 * GRID)
    g5 = 0.3 * np.sin(GRID)
    sig = signature(res, meas, 160.0, GRID, g5)
    assert sig["top_orders"][0]["order"] == k
    assert sig["top_orders"][0]["amplitude_rad_s2"] == pytest.approx(A, rel=1e-9)
    assert sig["top_orders"][1]["amplitude_rad_s2"] < 1e-9
    shares = np.array(list(sig["where_cam_angle_deg"].values()))
    np.testing.assert_allclose(shares, 1 / 12, atol=1e-4)
    assert sig["rms_rad_s2"] == pytest.approx(A / math.sqrt(2), rel=1e-9)
    assert sig["relative_rms"] == pytest.approx(A / 40.0, rel=1e-9)
    # order 6 at 160 rpm is 16 Hz: all of the power in the 0-20 Hz band
    assert sig["bands"]["0-20 Hz"] == pytest.approx(1.0, abs=1e-9)


def test_signature_known_order_and_location():
    """An order-7 ripple plus a narrow pulse at 105 deg: order 7 on top, 90-120 deg the sector
    with the most energy, the peak at 105 deg, and describe() says so."""
    pulse = 5.0 * np.exp(-0.5 * ((DEG - 105.0) / 3.0) ** 2)
    res = np.sin(7 * GRID) + pulse
    meas = 50.0 * np.sin(2 * GRID) + res
    g5 = 0.3 * np.sin(GRID)
    sig = signature(res, meas, 160.0, GRID, g5)
    assert sig["top_orders"][0]["order"] == 7
    where = sig["where_cam_angle_deg"]
    assert max(where, key=where.get) == "90-120"
    assert where["90-120"] > 0.35          # ~ (266 + 30) / (266 + 360) by hand
    assert sig["peak_at_cam_angle_deg"] == pytest.approx(105.0, abs=0.6)
    text = describe(sig)
    assert "cam angle 90-120 deg" in text
    assert "orders 7," in text


def test_signature_band_and_correlation():
    """Order 60 at 160 rpm is 160 Hz (the 100-200 Hz band); a residual 2 sin(gamma5) with a
    large rocker swing correlates +1 with sin(gamma5) and describe() names it; one following
    sign(dgamma5) is found when dgamma5 is passed."""
    sig = signature(np.sin(60 * GRID), np.sin(2 * GRID), 160.0, GRID, 0.3 * np.sin(GRID))
    assert sig["bands"]["100-200 Hz"] == pytest.approx(1.0, abs=1e-9)
    assert sig["top_orders"][0]["order"] == 60

    g5 = 2.5 * np.sin(GRID + 0.4)
    sig = signature(2.0 * np.sin(g5), np.sin(2 * GRID), 160.0, GRID, g5)
    assert sig["correlation"]["sin(gamma5)"] == pytest.approx(1.0, abs=1e-12)
    assert abs(sig["correlation"]["gamma5"]) < 0.99
    assert "follows sin(gamma5) (r = +1.00)" in describe(sig)

    dg5 = np.cos(GRID + 0.4)
    sig = signature(-1.5 * np.sign(dg5), np.sin(2 * GRID), 160.0, GRID, g5, dg5)
    assert sig["correlation"]["sign(dgamma5)"] == pytest.approx(-1.0, abs=1e-12)
    assert "follows sign(dgamma5) (r = -1.00)" in describe(sig)

    rng = np.random.default_rng(3)
    sig = signature(rng.normal(size=N), np.sin(2 * GRID), 160.0, GRID, g5, dg5)
    assert "follows no function of the rocker's state" in describe(sig)


def test_signature_impulsive():
    """A single shock (one sample) is impulsive; Gaussian noise of the same rms is not."""
    shock = np.zeros(N)
    shock[200] = 30.0
    assert signature(shock, np.sin(2 * GRID), 160.0, GRID, np.sin(GRID))["impulsive"]
    rng = np.random.default_rng(5)
    noise = rng.normal(scale=rms(shock), size=N)
    assert not signature(noise, np.sin(2 * GRID), 160.0, GRID, np.sin(GRID))["impulsive"]


# --------------------------------------------------------------------------------------------
# compare.py
# --------------------------------------------------------------------------------------------

def _wave(x):
    """A smooth periodic cycle shape of x in [0, 1)."""
    return np.sin(TWO_PI * x) + 0.3 * np.cos(3 * TWO_PI * x + 0.2)


def test_compare_cycle_nrmse_of_a_scaled_measurement():
    """measured = 1.1 x twin: residual = 0.1 twin, so NRMSE = 0.1/1.1 = 0.0909...; the measured
    cycle (162 rpm, starting at t0 = 0.8 s) is stretched onto the twin's (160 rpm)."""
    rpm_twin, rpm_meas = 160.0, 162.0
    T, Tm = 60.0 / rpm_twin, 60.0 / rpm_meas
    tau = np.arange(3600) * (T / 3600)
    twin = TwinCycle(rpm=rpm_twin, tau=tau, ddgamma5=1000.0 * _wave(tau / T), periodic=True,
                     change=0.0)
    t0 = 0.8
    t = np.linspace(0.0, 2.0, 40001)
    meas = 1100.0 * _wave(np.mod(t - t0, Tm) / Tm)
    cmp = compare_cycle(t, meas, t0, t0 + Tm, twin)
    assert cmp.nrmse == pytest.approx(0.1 / 1.1, rel=1e-4)
    assert cmp.rpm == pytest.approx(rpm_meas, rel=1e-12)
    assert cmp.t_start == t0
    assert cmp.rms_error == pytest.approx(100.0 * rms(_wave(np.arange(720) / 720)), rel=1e-4)
    np.testing.assert_allclose(cmp.residual, cmp.measured - cmp.twin)
    np.testing.assert_allclose(cmp.residual, 0.1 * cmp.twin, atol=0.05)
    assert cmp.peak_error == pytest.approx(np.max(np.abs(0.1 * cmp.twin)), rel=1e-3)
    # a twin identical to the measurement gives zero error
    same = compare_cycle(t, 1000.0 * _wave(np.mod(t - t0, Tm) / Tm), t0, t0 + Tm, twin)
    assert same.nrmse < 1e-4


def test_twin_cycle_at_is_periodic():
    T = 60.0 / 200.0
    tau = np.arange(1000) * (T / 1000)
    tc = TwinCycle(rpm=200.0, tau=tau, ddgamma5=_wave(tau / T), periodic=True, change=0.0)
    x = np.array([0.01, 0.123, 0.25])
    np.testing.assert_allclose(tc.at(x + 3 * T), tc.at(x), atol=1e-12)
    np.testing.assert_allclose(tc.at(x), _wave(x / T), atol=1e-4)


def test_complete_cycles():
    """Only the pulse pairs whose whole cycle the samples cover (ends inclusive)."""
    t = np.linspace(0.1, 1.0, 901)
    tacho = np.array([0.0, 0.1, 0.3, 0.6, 0.9, 1.2])
    assert complete_cycles(t, tacho) == [(0.1, 0.3), (0.3, 0.6), (0.6, 0.9)]
    assert complete_cycles(np.array([]), tacho) == []
    assert complete_cycles(t, np.array([0.5])) == []


def test_align_to_tacho():
    """A cycle recorded from alpha2 = 1 rad at constant speed: the tachometer instant is where
    alpha2 crosses 2 pi, t_c = (2 pi - 1)/Omega; tau counts from it, cam = Omega tau."""
    rpm = 150.0
    Om = rpm * TWO_PI / 60.0
    T = 60.0 / rpm
    n = 1000
    rec = np.zeros((n, len(COLS)))
    rec[:, C["t"]] = 5.0 + np.arange(n) * (T / n)
    rec[:, C["alpha2"]] = 1.0 + Om * (rec[:, C["t"]] - 5.0)
    rec[:, C["ddgamma5"]] = np.arange(n)
    tau, rows, cam = align_to_tacho(rec, rpm)
    t_c = (TWO_PI - 1.0) / Om
    assert np.all(np.diff(tau) > 0) and tau[0] >= 0 and tau[-1] < T
    np.testing.assert_allclose(cam, np.mod(Om * tau, TWO_PI), atol=1e-9)
    first = int(rows[0, C["ddgamma5"]])  # the first row at or after the crossing
    assert (first - 1) * (T / n) < t_c <= first * (T / n) + 1e-12


# --------------------------------------------------------------------------------------------
# scoring.py
# --------------------------------------------------------------------------------------------

def test_param_error_angles_wrap():
    """Angles compare modulo 360 deg, within 10 deg (a phase in rad, a window edge in deg)."""
    ok, _ = param_error("rocker_unbalance", "phase", 0.05, TWO_PI - 0.05, M)   # 5.7 deg
    assert ok
    ok, _ = param_error("rocker_unbalance", "phase", 0.05, 0.05 + math.pi, M)
    assert not ok
    ok, _ = param_error("rocker_unbalance", "phase", 1.0, 1.0 + math.radians(9.9) - TWO_PI, M)
    assert ok
    ok, _ = param_error("rocker_unbalance", "phase", 1.0, 1.0 - math.radians(10.1) + 2 * TWO_PI,
                        M)
    assert not ok
    assert param_error("process_load", "from_deg", 355.0, 3.0, M)[0]          # 8 deg
    assert not param_error("process_load", "to_deg", 355.0, 6.0, M)[0]        # 11 deg
    assert param_error("process_load", "to_deg", 10.0, 10.0 - 720.0, M)[0]
    assert ANGLE_TOL_DEG == 10.0


def test_param_error_drifts_relative_to_their_change():
    """A drift (J2, k4, Mf2) is judged on its change from the nominal machine: 9 % of the
    change passes, 11 % fails, even where that is a small fraction of the value itself."""
    assert REL_TOL == 0.10
    for name, field, true in (("flywheel_change", "J2", 0.2), ("belt_stiffness_loss", "k4", 2000.0),
                              ("friction_increase", "Mf2", 2.0)):
        change = true - getattr(M, field)
        assert param_error(name, field, true, true + 0.09 * change, M)[0]
        assert not param_error(name, field, true, true + 0.11 * change, M)[0]
        assert not param_error(name, field, true, true - 0.11 * change, M)[0]
    # J2 0.2 vs 0.2125: 6 % of the value, but 11.6 % of the change from 0.0922
    assert not param_error("flywheel_change", "J2", 0.2, 0.2125, M)[0]
    # g3 (nominal 0) and the parameters of added effects: relative to the true value
    assert param_error("cam_backlash", "g3", 2e-3, 2.18e-3, M)[0]
    assert not param_error("cam_backlash", "g3", 2e-3, 2.22e-3, M)[0]
    assert param_error("input_speed_ripple", "amplitude", 0.01, 0.0109, M)[0]
    assert not param_error("input_speed_ripple", "amplitude", 0.01, 0.0111, M)[0]
    assert param_error("cam_profile_error", "height", -2e-3, -2.15e-3, M)[0]
    assert not param_error("cam_profile_error", "height", -2e-3, -1.7e-3, M)[0]


def test_param_error_integers_exact():
    assert param_error("input_speed_ripple", "order", 3, 3, M)[0]
    assert not param_error("input_speed_ripple", "order", 3, 4, M)[0]
    assert not param_error("belt_meshing", "teeth", 40, 41, M)[0]
    assert not param_error("belt_meshing", "element", 4, 2, M)[0]
    assert not param_error("rocker_unbalance", "torque", 1.0, math.nan, M)[0]  # missing


def _report(effects, after=0.015, spread=(0.0,)):
    return {"effects": [{"name": n, "parameters": p} for n, p in effects],
            "error_after": {"nrmse": after}, "error_before": {"nrmse": 0.2},
            "cycle_to_cycle_spread": list(spread)}


def test_score():
    key = {"effects": [{"name": "rocker_unbalance", "parameters": {"torque": 1.0, "phase": 0.5}}]}
    good = _report([("rocker_unbalance", {"torque": 1.05, "phase": 0.5 + TWO_PI})])
    s = score(good, key, M)
    assert s["pass"] and s["named"] and s["parameters"] and s["error"]
    assert s["found"] == s["expected"] == ["rocker_unbalance"]
    assert s["error_before"] == 0.2 and s["error_after"] == 0.015
    # a parameter off
    s = score(_report([("rocker_unbalance", {"torque": 1.2, "phase": 0.5})]), key, M)
    assert s["named"] and not s["parameters"] and not s["pass"]
    # a wrong or an extra effect
    s = score(_report([("process_load", {"torque": 1.0, "from_deg": 0, "to_deg": 20})]), key, M)
    assert not s["named"] and not s["pass"]
    s = score(_report([("rocker_unbalance", {"torque": 1.0, "phase": 0.5}),
                       ("friction_increase", {"Mf2": 1.0})]), key, M)
    assert not s["named"] and s["parameters"] and not s["pass"]
    # the error: at most 0.02, or 1.5 x the recording's cycle-to-cycle spread if larger
    ok = [("rocker_unbalance", {"torque": 1.0, "phase": 0.5})]
    assert not score(_report(ok, after=0.025, spread=[0.01]), key, M)["error"]
    assert score(_report(ok, after=0.025, spread=[0.01, 0.02]), key, M)["error"]
    assert not score(_report(ok, after=0.031, spread=[0.02]), key, M)["error"]
    # nothing in the recording, nothing reported
    assert score(_report([]), {"effects": []}, M)["pass"]


def test_score_says_how_many_uncertainties_off_the_key():
    """The parameter furthest off the key in its own reported uncertainties: angles the short
    way round, integers and parameters without an uncertainty left out; not part of the pass."""
    key = {"effects": [{"name": "rocker_unbalance", "parameters": {"torque": 1.0, "phase": 0.1}},
                       {"name": "belt_meshing", "parameters": {"amplitude": 1e-3, "teeth": 24,
                                                               "element": 4}}]}
    rep = _report([("rocker_unbalance", {"torque": 1.02, "phase": TWO_PI + 0.05}),
                   ("belt_meshing", {"amplitude": 1e-3, "teeth": 25, "element": 4})])
    rep["effects"][0]["uncertainty"] = {"torque": 0.01, "phase": 0.01}
    rep["effects"][1]["uncertainty"] = {"amplitude": 0.0, "teeth": 0.0, "element": 0.0}
    s = score(rep, key, M)
    assert s["worst_off_in_u"] == pytest.approx(5.0)  # the phase: 0.05 rad the short way
    assert not s["parameters"]  # the teeth are off, which no uncertainty excuses
    rep["effects"][0]["uncertainty"] = {"torque": 0.04, "phase": 0.1}
    assert score(rep, key, M)["worst_off_in_u"] == pytest.approx(0.5)  # now the torque
    del rep["effects"][0]["uncertainty"]
    assert math.isnan(score(rep, key, M)["worst_off_in_u"])
    s = score(_report([("process_load", {"torque": 1.0, "from_deg": 358.0, "to_deg": 20.0})]),
              {"effects": [{"name": "process_load",
                            "parameters": {"torque": 1.0, "from_deg": 2.0, "to_deg": 20.0}}]}, M)
    assert math.isnan(s["worst_off_in_u"])
    assert off_by_uncertainty("process_load", "from_deg", 2.0, 358.0, 2.0) == pytest.approx(2.0)


# --------------------------------------------------------------------------------------------
# offset.py
# --------------------------------------------------------------------------------------------

def _direct_correlation_length(r):
    """The first lag where the (non-circular) autocorrelation falls below half of lag 0."""
    r = r - r.mean()
    ac0 = float(np.dot(r, r))
    for k in range(1, r.size):
        if np.dot(r[:-k], r[k:]) / ac0 < 0.5:
            return float(k)
    return float(r.size)


def test_correlation_length():
    """White noise: 1 grid point; one period of a sine over n points: ~0.15 n (where
    (1 - x) cos(2 pi x) ~ 1/2), exactly the direct lag sum's first lag below one half."""
    rng = np.random.default_rng(0)
    assert correlation_length(rng.normal(size=2000)) == 1.0
    s = np.sin(GRID)
    length = correlation_length(s)
    assert length == _direct_correlation_length(s)
    assert 0.10 * N < length < 0.2 * N
    smooth = np.convolve(rng.normal(size=4000), np.ones(40) / 40, mode="valid")
    length = correlation_length(smooth)
    assert length == _direct_correlation_length(smooth)
    assert 12 <= length <= 28   # a 40-point boxcar: 20 by hand
    assert correlation_length(np.ones(100)) == 1.0


def test_offset_estimate_recovers_a_known_shift():
    """target = model seen from a pulse 0.3 rad late, plus white noise of sigma 0.01: the
    estimate is 0.3 within 4 of its standard uncertainty, which is sigma/sqrt(sum J^2)."""
    def model_at(phi):
        return _wave((GRID + phi) / TWO_PI)

    sigma = 0.01
    rng = np.random.default_rng(1)
    target = model_at(0.3) + rng.normal(scale=sigma, size=N)
    phi, u, sse = estimate(model_at, target)
    J = (model_at(0.3 + 1e-6) - model_at(0.3 - 1e-6)) / 2e-6
    u_hand = sigma / math.sqrt(float(np.sum(J**2)))
    assert u == pytest.approx(u_hand, rel=0.3)
    assert abs(phi - 0.3) < 4 * u_hand
    assert sse == pytest.approx(N * sigma**2, rel=0.2)
    # an offset near pi comes back in (-pi, pi]
    phi, _, _ = estimate(model_at, model_at(-3.0))
    assert phi == pytest.approx(-3.0, abs=1e-4)


# --------------------------------------------------------------------------------------------
# model/runner.py
# --------------------------------------------------------------------------------------------

def test_runner_chunks_keep_time_and_state_continuous():
    """Chunks join without a gap: global time steps by dt across chunk boundaries, each chunk
    starts from the state the last one ended at (q+ = q + dt v+), and at constant speed the
    carried drive phase is Omega t."""
    r = Runner(M, 160.0)
    dt = r.sim.dt
    chunks = [r.advance(0.05)[0] for _ in range(6)]
    t = np.concatenate([c[:, 0] for c in chunks])
    assert t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), dt, rtol=1e-9)
    assert r.t == pytest.approx(t[-1] + dt, rel=1e-12)
    for a, b in itertools.pairwise(chunks):
        for q, v in (("alpha1", "dalpha1"), ("alpha2", "dalpha2"), ("beta3", "dbeta3"),
                     ("gamma4", "dgamma4")):
            assert b[0, C[q]] == pytest.approx(a[-1, C[q]] + dt * a[-1, C[v]], abs=1e-12)
    Om = 160.0 * TWO_PI / 60.0
    assert r.sim.p[d.A0] == pytest.approx(Om * r.t, rel=1e-12)
    assert r.rpm == pytest.approx(160.0)
    # the camshaft follows the drive: its angle stays within a small elastic lag of Omega t
    assert chunks[-1][-1, C["alpha2"]] == pytest.approx(Om * t[-1], abs=0.05)


@pytest.mark.parametrize(("rpm0", "rpm1", "ramp"), [(160.0, 180.0, 200.0), (160.0, 150.0, 100.0)])
def test_runner_speed_change_ramps(rpm0, rpm1, ramp):
    """After set_speed the drive moves toward the target at the ramp rate (rpm/s), chunk after
    chunk, and stops exactly on it; its phase is the integral of that piecewise-linear speed."""
    r = Runner(M, rpm0, ramp_rpm_s=ramp)
    r.set_speed(rpm1)
    span = round(0.02 / r.sim.dt) * r.sim.dt
    rpm, phase = rpm0, 0.0
    speeds = []
    for _ in range(10):
        r.advance(0.02)
        step = math.copysign(min(ramp * span, abs(rpm1 - rpm)), rpm1 - rpm)
        phase += (rpm + 0.5 * step) * TWO_PI / 60.0 * span
        rpm += step
        speeds.append(r.rpm)
        assert r.rpm == pytest.approx(rpm, abs=1e-9)
    assert speeds[0] == pytest.approx(rpm0 + math.copysign(ramp * span, rpm1 - rpm0))
    assert speeds[-1] == pytest.approx(rpm1, abs=1e-9)
    assert np.all(np.diff(speeds) * np.sign(rpm1 - rpm0) >= -1e-9)
    assert r.sim.p[d.A0] == pytest.approx(phase, rel=1e-12)
    assert r.sim.p[d.OMEGA_DOT] == 0.0
    # steady at the new speed: completed cycles last 60/rpm1
    cycles = []
    for _ in range(4):
        cycles += r.advance(0.5)[1]
    assert len(cycles) >= 4
    for c in cycles[-2:]:
        assert c.rpm == pytest.approx(rpm1, rel=0.01)


def test_runner_rejects_bad_speeds():
    r = Runner(M, 160.0)
    for bad in (0.0, -10.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            r.set_speed(bad)


def test_runner_loses_no_pulse_between_chunks():
    """A tachometer instant between one advance's last row and the next one's first is found
    (chunks of one step each put every pulse there), at the instant one long run finds."""
    whole = Runner(M, 400.0)
    rows, cycles = whole.advance(0.31)
    expected = whole.tacho_instants(rows)
    assert expected.size == 2 and len(cycles) == 1
    stepped = Runner(M, 400.0)
    found, done = [], []
    for _ in range(rows.shape[0]):
        r, c = stepped.advance(stepped.sim.dt)
        found += list(stepped.tacho_instants(r))
        done += c
    np.testing.assert_allclose(found, expected, rtol=0, atol=0.01 * whole.sim.dt)
    assert len(done) == 1 and done[0].rows.shape[0] == cycles[0].rows.shape[0]
