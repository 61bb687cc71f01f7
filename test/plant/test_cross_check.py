"""The plant against the twin, point by point: two readings of one spec must agree.

The plant (ked_twin.plant) shares no code with the twin (ked_twin.model); here the twin is
only a reference to compare with: the right-hand side at random states (every effect, a few
pairs), the cam law, the sensor, the simplified linear model.
"""

import math
import zlib

import numpy as np
import pytest

from ked_twin.model import dynamics as twin_dynamics
from ked_twin.model import effects as twin_effects
from ked_twin.model import modal as twin_modal
from ked_twin.model.machine import nominal
from ked_twin.plant import plant
from ked_twin.plant.spec import load

V_S = 1e-3
RTOL = 1e-8   # relative to the state's largest acceleration's thousandth, or the value itself

EFFECTS = {
    "cam_backlash": {"g3": 0.0015},
    "input_speed_ripple": {"amplitude": 0.008, "order": 3, "phase": 0.7},
    "rocker_unbalance": {"torque": 0.8, "phase": -1.0},
    "sensor_gravity": {"phase": 0.4},
    "process_load": {"torque": 1.2, "from_deg": 230.0, "to_deg": 270.0},
    "cam_profile_error": {"height": 0.0015, "center_deg": 120.0, "width_deg": 15.0},
    "belt_meshing": {"amplitude": 0.0008, "teeth": 24, "element": 4},
    "flywheel_change": {"J2": 0.2},
    "belt_stiffness_loss": {"k4": 3300.0},
    "friction_increase": {"Mf2": 2.0},
}
CASES = [[(n, p)] for n, p in EFFECTS.items()] + [
    [("belt_meshing", {"amplitude": -0.001, "teeth": 30, "element": 1})],
    [("belt_meshing", {"amplitude": 0.0012, "teeth": 18, "element": 2})],
    [("process_load", {"torque": 2.0, "from_deg": 330.0, "to_deg": 20.0})],  # wraps 360
    [("cam_backlash", EFFECTS["cam_backlash"]), ("rocker_unbalance", EFFECTS["rocker_unbalance"])],
    [("cam_profile_error", EFFECTS["cam_profile_error"]),
     ("process_load", EFFECTS["process_load"])],
    [("input_speed_ripple", EFFECTS["input_speed_ripple"]), ("belt_stiffness_loss", {"k4": 2500.0}),
     ("friction_increase", {"Mf2": 1.0})],
]


def _ids(case):
    return "+".join(n for n, _ in case) + (f"_el{int(case[0][1]['element'])}"
                                          if case[0][0] == "belt_meshing" else "")


def random_state(rng, m, rpm, mesh_el=None):
    """(t, y): deflections inside and outside each backlash, rates near and far from zero."""
    Om = 2 * math.pi * rpm / 60
    g = {1: m.g1, 2: m.g2, 3: max(m.g3, 0.0015), 4: m.g4, 5: 0.0}
    scale = {1: 0.01, 2: 0.01, 3: 4e-4, 4: 2e-3, 5: 4e-4}
    d = {}
    for i in range(1, 6):
        if g[i] > 0 and rng.random() < 0.35:
            d[i] = rng.uniform(-0.6, 0.6) * g[i]
        else:
            d[i] = rng.normal(0.0, scale[i])
    a2 = rng.uniform(0.0, 4 * math.pi)
    B, tc, _ = (x[0] for x in plant.cam_law(m, [a2]))
    a1 = a2 + d[2]
    t = (a1 + d[1]) / Om
    b3 = B - d[3]
    g4 = m.tau_b * b3 - d[4]
    g5 = g4 - d[5]
    small = rng.random() < 0.25
    v2 = Om * (1 + rng.normal(0, 0.15)) * (rng.uniform(0, 2e-3) if small else 1.0)

    def rel(s):
        return rng.normal(0, 2e-3) if rng.random() < 0.35 else rng.normal(0, s)

    v1 = v2 + rel(0.5)
    v3 = tc * v2 - rel(0.5)
    v4 = m.tau_b * v3 - rel(1.0)
    v5 = v4 - rel(1.0)
    return t, np.array([a1, a2, b3, g4, g5, v1, v2, v3, v4, v5])


def _rel_err(a, b):
    return float(np.max(np.abs(a - b) / (np.abs(b) + 1e-3 * np.max(np.abs(b)) + 1e-12)))


@pytest.mark.parametrize("case", CASES, ids=_ids)
def test_rhs_equals_the_twins(case):
    rng = np.random.default_rng(zlib.crc32(_ids(case).encode()))
    pm, tm = load(), nominal()
    twin_effs = tuple(twin_effects.Effect(n, dict(p)) for n, p in case)
    as_dicts = [{"name": n, "parameters": dict(p)} for n, p in case]
    mesh_el = int(case[0][1]["element"]) if case[0][0] == "belt_meshing" else None
    worst = 0.0
    for k in range(150):
        rpm = rng.uniform(50.0, 600.0)
        t, y = random_state(rng, pm, rpm, mesh_el)
        _, p, nodes = twin_effects.apply(tm, rpm, twin_effs)
        ref = twin_dynamics.rhs_regularized(t, y, p, twin_dynamics.cam_coefficients(nodes),
                                            V_S)[5:]
        # effects as the twin's objects (.name, .parameters) and as dicts: the same
        got = plant.accelerations(pm, rpm, twin_effs if k % 2 else as_dicts, t, y, v_s=V_S)
        worst = max(worst, _rel_err(got, ref))
    assert worst < RTOL, f"plant and twin differ by {worst:.2e} (relative)"


def test_meshing_rate_inside_the_backlash():
    """The meshing error's rate is part of ddelta inside the backlash too (the traverse
    friction slides on it), in the plant and in the twin alike."""
    pm = load()
    eff = [{"name": "belt_meshing", "parameters": {"amplitude": 1e-4, "teeth": 24,
                                                    "element": 4}}]
    b3 = 0.1
    y = np.array([0.51, 0.5, b3, 3 * b3, 3 * b3 - 1e-3, 20.0, 20.0, 1e-4, 3e-4, 3e-4])
    # delta4 = 0, e = 1e-4*sin(2.4): inside the backlash; de = 1e-4*24*cos(2.4)*1e-4
    with_rate = plant.accelerations(pm, 200.0, eff, 0.3, y)
    without = plant.accelerations(pm, 200.0, eff, 0.3, y, meshing_rate=False)
    de = 1e-4 * 24 * math.cos(24 * b3) * 1e-4
    expect = pm.Mfb4 * (math.tanh(de / V_S) - 0.0) / pm.J4  # ddelta4 = 0 without the rate
    assert with_rate[3] - without[3] == pytest.approx(expect, rel=1e-6)
    _, p, nodes = twin_effects.apply(nominal(), 200.0, twin_effects.Effect(
        "belt_meshing", eff[0]["parameters"]))
    twin = twin_dynamics.rhs_regularized(0.3, y, p, twin_dynamics.cam_coefficients(nodes), V_S)
    assert twin[5:] == pytest.approx(with_rate, rel=1e-9, abs=1e-9)


def test_cam_law_equals_the_twins():
    pm, tm = load(), nominal()
    rng = np.random.default_rng(3)
    edges = np.radians([s.from_deg for s in pm.cam_law])
    a = np.concatenate([rng.uniform(-10.0, 20.0, 4000), edges, edges + 1e-9, edges - 1e-9])
    B, tc, dtc = plant.cam_law(pm, a)
    B2, tc2, dtc2 = tm.cam_law.evaluate(a)
    assert np.max(np.abs(B - B2)) < 1e-12
    assert np.max(np.abs(tc - tc2)) < 1e-12
    assert np.max(np.abs(dtc - dtc2)) < 1e-9


def test_cam_law_on_its_own():
    """tau_c = dB/dalpha2, dtau_c = dtau_c/dalpha2, C2 at the joints, MODEL.md's range."""
    pm = load()
    a = np.linspace(0.0, 2 * math.pi, 72001)
    B, tc, dtc = plant.cam_law(pm, a)
    h = a[1] - a[0]
    assert np.max(np.abs(np.gradient(B, h) - tc)[1:-1]) < 1e-6
    assert np.max(np.abs(np.gradient(tc, h) - dtc)[1:-1]) < 1e-3 * np.max(np.abs(dtc))
    assert np.max(np.abs(np.diff(dtc))) < 1e-2 * np.max(np.abs(dtc))  # no jump: C2
    assert tc.min() == pytest.approx(-2 * 0.6348 / math.radians(88), rel=1e-6)  # -0.8266
    assert tc.max() == pytest.approx(2 * 0.3848 / math.radians(60), rel=1e-6)   # 0.7349
    assert B[0] == B[-1] == 0.0
    # the bump of cam_profile_error: height at the centre, nothing outside the window
    bump = [{"name": "cam_profile_error",
             "parameters": {"height": 0.002, "center_deg": 80.0, "width_deg": 10.0}}]
    Bb, _, _ = plant.cam_law(pm, np.radians([80.0, 74.9, 85.1, 440.0]), bump)
    B0, _, _ = plant.cam_law(pm, np.radians([80.0, 74.9, 85.1, 440.0]))
    assert Bb - B0 == pytest.approx([0.002, 0.0, 0.0, 0.002], abs=1e-15)


def test_sensor_equals_the_twins():
    pm = load()
    rng = np.random.default_rng(4)
    g5, dd5 = rng.uniform(0, 2, 50), rng.normal(0, 3000, 50)
    for effs in ([], [("sensor_gravity", {"phase": 0.4})]):
        twin = twin_effects.measure(twin_effects.Effect(*effs[0]) if effs else None, g5, dd5,
                                    nominal().R_a)
        ap = plant.apply(pm, [{"name": n, "parameters": p} for n, p in effs])
        assert np.allclose(plant.sensor(ap, g5, dd5), twin, rtol=1e-12, atol=1e-12)


def test_linear_model_equals_the_twins_and_table_1():
    pm, tm = load(), nominal()
    for k3 in ("low", "high"):
        for tau_c in (0.2, 0.45, 0.8266):
            mine = plant.linear_frequencies(pm, k3, tau_c)
            theirs, _ = twin_modal.natural_frequencies(tm, k3, tau_c)
            assert mine == pytest.approx(theirs, rel=1e-9)
    lo, hi = plant.linear_frequencies(pm, "low"), plant.linear_frequencies(pm, "high")
    # the paper's Table 1 (MODEL.md): 5.6-6.0, 13.8-14.2, 131.7-163.7, 367.5-422.5, 938.6-939.4
    for f, (a, b) in zip(np.minimum(lo, hi), [(5.6, 6.0), (13.8, 14.2), (131.7, 163.7),
                                              (367.5, 422.5), (938.6, 939.4)], strict=True):
        assert 0.95 * a <= f <= 1.05 * b
    assert lo[2] >= 0.95 * 131.7
    assert hi[2] <= 1.05 * 163.7
