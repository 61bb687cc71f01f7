"""Cycle screening: a glitched tachometer or a hole in the samples is skipped, a speed step is
followed, and a signal that is no cam motion is named."""

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.analysis import screen
from ked_twin.analysis.screen import GAP, TACHO_GLITCH, CycleScreen


def run(pulses, fs=2000.0, holes=()):
    """Reasons (None = compared) for each cycle between consecutive pulses."""
    t = np.arange(pulses[0] - 0.01, pulses[-1] + 0.01, 1.0 / fs)
    for a, b in holes:
        t = t[(t < a) | (t > b)]
    s = CycleScreen()
    return [s.check(t0, t1, t[(t >= t0 - 0.002) & (t <= t1 + 0.002)])
            for t0, t1 in itertools.pairwise(pulses)], s


def test_missing_pulse_skipped_then_compared_again():
    p = list(np.arange(8) * 0.2)
    del p[4]
    reasons, _ = run(p)
    assert reasons == [None, None, None, TACHO_GLITCH, None, None]


def test_extra_pulse_skips_both_halves():
    p = sorted([*list(np.arange(8) * 0.2), 0.67])
    reasons, _ = run(p)
    assert reasons == [None, None, None, TACHO_GLITCH, TACHO_GLITCH, None, None, None]


def test_speed_step_is_followed_after_settling():
    p = list(np.cumsum([0.0] + [0.2] * 4 + [0.15] * 6))  # 300 -> 400 rpm at once
    reasons, s = run(p)
    assert reasons == [None] * 4 + [TACHO_GLITCH] * 2 + [None] * 4
    assert s.speed_steps == 1


def test_gap_of_dropped_samples_skipped():
    reasons, _ = run(list(np.arange(5) * 0.2), holes=[(0.45, 0.46)])
    assert reasons == [None, None, GAP, None]


def test_half_rate_is_no_gap():
    t = np.concatenate([np.arange(0.0, 0.1, 1e-3), np.arange(0.1, 0.2, 2e-3)])
    assert CycleScreen().check(0.0, 0.19, t) is None


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.05, 5.0), min_size=1, max_size=40))
def test_any_cycle_lengths_give_a_reason_or_none(lengths):
    s = CycleScreen()
    t0 = 0.0
    for L in lengths:
        t = np.linspace(t0, t0 + L, 50)
        assert s.check(t0, t0 + L, t) in (None, TACHO_GLITCH)
        t0 += L


def test_not_cam_motion_names_dead_sensor_and_wrong_units():
    twin = np.sin(np.linspace(0, 6, 100)) * 1000.0
    assert screen.not_cam_motion(twin * 1.3, twin, 300.0) is None
    assert "0.1 times" in screen.not_cam_motion(twin / 9.81, twin, 300.0)
    assert "dead sensor" in screen.not_cam_motion(np.zeros(100) + 0.5, twin, 300.0)
    assert screen.not_cam_motion(twin * 1000.0, twin, 300.0) is not None
