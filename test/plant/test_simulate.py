"""The plant's recordings: what a recording holds, the sensor, the steady state, accuracy."""

import math

import numpy as np
import pytest

from ked_twin.plant import plant
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate, steady_cycle
from ked_twin.plant.spec import load

from .test_recordings import read_bag, split


def _nrmse(a, b):
    return float(np.sqrt(np.mean((a - b) ** 2) / np.mean(b**2)))


def test_recording_holds_whole_cycles_at_its_speed(tmp_path):
    cfg = PlantConfig(rpm=300.0, cycles=4, fs=2500.0, seed=1, noise_std=0.3)
    rec = simulate(cfg)
    assert rec.converged and rec.cycle_to_cycle < cfg.tol and rec.notes == []
    assert rec.tacho.size == 5                             # 4 whole cycles, not one more
    assert rec.t[0] < rec.tacho[0] and rec.tacho[-1] < rec.t[-1]
    assert rec.tacho[0] - rec.t[0] < 60.0 / 300.0 and rec.t[-1] - rec.tacho[-1] < 60.0 / 300
    assert 60.0 / np.diff(rec.tacho) == pytest.approx(300.0, rel=5e-4)  # 5 us jitter
    assert rec.fs == pytest.approx(2500.0, rel=1e-3)
    assert rec.t[0] > plant.EPOCH
    assert np.std(rec.a_t - rec.clean) == pytest.approx(0.3, rel=0.1)
    # the bag holds what the recording holds
    t, a, tacho = read_bag(write_bag(rec, tmp_path / "bag"))
    assert t.size == rec.t.size and tacho.size == rec.tacho.size
    assert np.allclose(a, rec.a_t) and np.allclose(tacho, rec.tacho, rtol=0, atol=2e-9)
    # what ros2 bag play reads to offer the recorded QoS and to know the distribution
    from rosbags.interfaces import QosReliability
    from rosbags.rosbag2 import Reader

    with Reader(tmp_path / "bag") as r:
        assert r.ros_distro == "jazzy"
        for c in r.connections:
            (q,) = c.ext.offered_qos_profiles
            assert q.reliability == QosReliability.BEST_EFFORT and q.depth == 5


def test_seed_and_effect_forms():
    e_obj = type("E", (), {"name": "rocker_unbalance",
                           "parameters": {"torque": 0.8, "phase": -1.0}})()
    e_dict = {"name": "rocker_unbalance", "parameters": {"torque": 0.8, "phase": -1.0}}
    a = simulate(PlantConfig(rpm=400.0, cycles=2, seed=3), [e_obj])
    b = simulate(PlantConfig(rpm=400.0, cycles=2, seed=3), e_dict)
    c = simulate(PlantConfig(rpm=400.0, cycles=2, seed=4), [e_dict])
    assert np.array_equal(a.a_t, b.a_t) and np.array_equal(a.tacho, b.tacho)
    assert not np.array_equal(a.a_t[:100], c.a_t[:100])
    n = simulate(PlantConfig(rpm=400.0, cycles=2, seed=3))
    assert _nrmse(n.clean[:500], a.clean[:500]) > 0.01  # the effect is there
    with pytest.raises(ValueError, match="unknown name"):
        simulate(PlantConfig(rpm=400.0, cycles=2), [{"name": "gremlin", "parameters": {}}])
    with pytest.raises(ValueError, match="parameters must be"):
        simulate(PlantConfig(rpm=400.0, cycles=2), [{"name": "rocker_unbalance",
                                                     "parameters": {"torque": 1.0}}])
    with pytest.raises(ValueError, match="unknown parameter"):
        load(k6=1.0)


def test_two_speeds_with_a_pause():
    cfg = PlantConfig(segments=((400.0, 3), (300.0, 2)), pause_s=1.0, fs=2500.0, seed=2)
    rec = simulate(cfg)
    parts = split(rec.t, rec.tacho)
    assert len(parts) == 2
    gap = rec.t[parts[1][0].start] - rec.t[parts[0][0].stop - 1]
    assert gap == pytest.approx(1.0, abs=1e-3)
    for (_, pulses), (rpm, cycles) in zip(parts, cfg.parts(), strict=True):
        assert pulses.size == cycles + 1
        assert 60.0 / np.diff(pulses) == pytest.approx(rpm, rel=5e-4)  # 5 us trigger jitter
    assert rec.rpm == (400.0, 300.0) and len(rec.warmup_cycles) == 2


def test_tacho_offset_moves_the_pulse_not_the_machine():
    """A tachometer mounted tacho_offset_deg on fires at alpha2 = 2*pi*k + offset: the cycle
    it starts is the same machine's, seen from that camshaft angle on."""
    off = math.radians(10.0)
    s0 = steady_cycle(400.0, n=8192)
    s1 = steady_cycle(400.0, n=16, tacho_offset_deg=10.0)
    assert min(s0.alpha2[0], 2 * math.pi - s0.alpha2[0]) < 1e-9
    assert s1.alpha2[0] == pytest.approx(off, abs=1e-9)
    # the pulse's own sample can read 2 pi - 1e-15 (it did on an EPYC): angles in [-pi, pi)
    a2 = np.mod(s0.alpha2 + math.pi, 2 * math.pi) - math.pi
    k = int(np.argmax(a2 >= off))  # where the offset pulse falls in s0's cycle
    assert k > 0
    frac = (off - a2[k - 1]) / (a2[k] - a2[k - 1])
    t_off = s0.t[k - 1] + frac * (s0.t[k] - s0.t[k - 1])
    at = steady_cycle(400.0, t=np.array([t_off]))
    assert at.alpha2[0] == pytest.approx(off, abs=1e-6)
    assert at.ddgamma5[0] == pytest.approx(s1.ddgamma5[0], abs=1e-3 * np.abs(s0.ddgamma5).max())
    rec = simulate(PlantConfig(rpm=400.0, cycles=2, seed=6, tacho_offset_deg=10.0))
    assert 60.0 / np.diff(rec.tacho) == pytest.approx(400.0, rel=5e-4)


def test_steady_state_repeats_under_plain_integration():
    """The accepted state is a cycle of the plain integration, not an artefact of MPE."""
    sh, st = plant.steady_state(400.0)
    assert st.converged and st.cycle_to_cycle < 5e-4
    y = st.y.copy()
    grid = np.arange(256) * (sh.T / 256)
    first = sh.cycle(y, grid)[0][:, 14]
    for _ in range(6):
        last = sh.cycle(y, grid)[0][:, 14]
    assert _nrmse(last, first) < 5e-4


def test_no_steady_cycle_is_said():
    """At 220 rpm the nominal machine rattles (MODEL.md: 18 % cycle to cycle)."""
    sc = steady_cycle(220.0, n=64, max_warmup_cycles=40)
    assert not sc.converged and sc.cycle_to_cycle > 0.02
    rec = simulate(PlantConfig(rpm=220.0, cycles=1, max_warmup_cycles=40))
    assert not rec.converged


def test_step_and_regularization_do_not_change_the_result():
    """Halving the RK4 step, and halving v_s (MODEL.md: show the result does not depend on
    the regularization), change the steady cycle by far less than any effect."""
    ref = steady_cycle(400.0, n=1024)
    half = steady_cycle(400.0, n=1024, step_factor=0.5)
    vs = steady_cycle(400.0, n=1024, v_s=5e-4)
    assert _nrmse(half.ddgamma5, ref.ddgamma5) < 3e-4
    assert _nrmse(vs.ddgamma5, ref.ddgamma5) < 5e-3


def test_model_md_reference_numbers():
    """MODEL.md: at 160 rpm the camshaft speed swings -13.2 % .. +11.6 % and the rocker
    acceleration peaks at 2100 rad/s^2; 15500 rad/s^2 at 400 rpm."""
    s160 = steady_cycle(160.0, n=4096)
    om = 2 * math.pi * 160.0 / 60.0
    assert s160.dalpha2.min() / om - 1 == pytest.approx(-0.132, abs=0.003)
    assert s160.dalpha2.max() / om - 1 == pytest.approx(0.116, abs=0.003)
    assert np.abs(s160.ddgamma5).max() == pytest.approx(2100.0, rel=0.03)
    s400 = steady_cycle(400.0, n=4096)
    assert np.abs(s400.ddgamma5).max() == pytest.approx(15500.0, rel=0.03)


def test_sensor_gravity_in_the_recording():
    g = {"name": "sensor_gravity", "parameters": {"phase": 0.3}}
    a = steady_cycle(400.0, [g], n=256)
    b = steady_cycle(400.0, n=256)
    assert np.allclose(a.ddgamma5, b.ddgamma5)  # the dynamics are untouched
    assert np.allclose(a.a_t - load().R_a * a.ddgamma5, 9.81 * np.cos(a.gamma5 + 0.3))
