"""Cycle screening: a glitched tachometer or a hole in the samples is skipped, a speed step is
followed, and a signal that is no cam motion is named."""

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.analysis import screen
from ked_twin.analysis.screen import GAP, TACHO_GLITCH, CycleScreen


def run(pulses, fs=2000.0, holes=()):
    """{cycle start: reason} of the cycles left out, and the starts compared, in their order."""
    t = np.arange(pulses[0] - 0.01, pulses[-1] + 0.01, 1.0 / fs)
    for a, b in holes:
        t = t[(t < a) | (t > b)]
    s = CycleScreen()
    compared, left_out = [], {}
    for t0, t1 in itertools.pairwise(pulses):
        sel = (t >= t0 - 0.002) & (t <= t1 + 0.002)
        ok, bad = s.feed((t0, t1, t[sel], np.zeros(sel.sum())))
        compared += [round(c[0], 6) for c in ok]
        left_out.update({round(c[0], 6): why for c, why in bad})
    return compared, left_out, s


def starts(pulses, skip=()):
    return [round(p, 6) for i, p in enumerate(pulses[:-1]) if i not in skip]


def test_missing_pulse_left_out_the_rest_compared_in_order():
    p = list(np.arange(9) * 0.2)
    del p[4]
    compared, left_out, _ = run(p)
    assert left_out == {0.6: TACHO_GLITCH}
    assert compared == starts(p, skip={3})


def test_extra_pulse_leaves_out_both_halves():
    p = sorted([*list(np.arange(8) * 0.2), 0.67])
    compared, left_out, _ = run(p)
    assert left_out == {0.6: TACHO_GLITCH, 0.67: TACHO_GLITCH}
    assert compared == starts(p, skip={3, 4})


def test_extra_pulse_at_half_a_cycle_is_no_new_speed():
    p = sorted([*list(np.arange(8) * 0.2), 0.7])
    _, left_out, s = run(p)
    assert left_out == {0.6: TACHO_GLITCH, 0.7: TACHO_GLITCH} and s.speed_steps == 0


def test_glitch_in_the_first_cycle_seen_is_never_compared():
    p = [0.0, 0.4, 0.6, 0.8, 1.0, 1.2]  # the pulse at 0.2 missing
    compared, left_out, _ = run(p)
    assert left_out == {0.0: TACHO_GLITCH}
    assert compared == starts(p, skip={0})


def test_glitch_before_any_reference_left_out_the_others_compared():
    p = [0.0, 0.2, 0.4, 0.8, 1.0, 1.2]  # the pulse at 0.6 missing, third cycle seen
    compared, left_out, _ = run(p)
    assert left_out == {0.4: TACHO_GLITCH}
    assert compared == starts(p, skip={2})


def test_speed_step_compares_every_cycle_after_it():
    p = list(np.cumsum([0.0] + [0.2] * 4 + [0.15] * 6))  # 300 -> 400 rpm at once
    compared, left_out, s = run(p)
    assert left_out == {} and compared == starts(p)
    assert s.speed_steps == 1


def test_gap_of_dropped_samples_left_out():
    p = list(np.arange(6) * 0.2)
    compared, left_out, _ = run(p, holes=[(0.45, 0.46)])
    assert left_out == {0.4: GAP}
    assert compared == starts(p, skip={2})


def test_half_rate_is_no_gap():
    t = np.concatenate([np.arange(0.0, 0.1, 1e-3), np.arange(0.1, 0.2, 2e-3)])
    s = CycleScreen()
    assert s.feed((0.0, 0.19, t, t))[1] == []


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.05, 5.0), min_size=1, max_size=40))
def test_every_cycle_compared_once_or_left_out_once(lengths):
    s = CycleScreen()
    t0, seen = 0.0, []
    for L in lengths:
        ok, bad = s.feed((t0, t0 + L, np.linspace(t0, t0 + L, 50), None))
        seen += [c[0] for c in ok] + [c[0] for c, _ in bad]
        assert all(why == TACHO_GLITCH for _, why in bad)
        t0 += L
    assert len(set(seen)) == len(seen)
    assert len(seen) >= len(lengths) - 2 * s.settle - 1  # at most a few still held


def test_not_cam_motion_names_dead_sensor_and_wrong_units():
    twin = np.sin(np.linspace(0, 6, 100)) * 1000.0
    assert screen.not_cam_motion(twin * 1.3, twin, 300.0) is None
    assert "0.1 times" in screen.not_cam_motion(twin / 9.81, twin, 300.0)
    assert "dead sensor" in screen.not_cam_motion(np.zeros(100) + 0.5, twin, 300.0)
    assert screen.not_cam_motion(twin * 1000.0, twin, 300.0) is not None


def _cam_like(n=256):
    x = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    # a rise and a return of different lengths: no shift turns the cycle into minus itself
    return 1000.0 * (np.sin(3 * x) * (x < 2.0) - 0.6 * np.sin(2 * x) * (x > 3.5)), x


def _model_at(cycle):
    n = cycle.size

    def at(offset):
        return np.roll(cycle, -round(offset / (2 * np.pi) * n))
    return at


def test_reversed_sensor_named_only_when_minus_the_twin_fits():
    twin, _ = _cam_like()
    rng = np.random.default_rng(3)
    noisy = twin + rng.normal(0.0, 20.0, twin.size)
    assert screen.reversed_sensor(_model_at(twin), noisy) is None
    why = screen.reversed_sensor(_model_at(twin), -noisy)
    assert why is not None and "reversed sensor" in why
    # inverted and seen from a tachometer 20 deg off: still a reversal
    assert screen.reversed_sensor(_model_at(twin), -np.roll(noisy, 14)) is not None
    # noise, or a cycle like neither sign: no claim
    assert screen.reversed_sensor(_model_at(twin), rng.normal(0.0, 500.0, twin.size)) is None
    assert screen.reversed_sensor(_model_at(twin), np.zeros(twin.size)) is None


def test_cycle_whose_minus_is_its_own_shift_is_no_reversal():
    x = np.linspace(0.0, 2 * np.pi, 256, endpoint=False)
    twin = 1000.0 * np.sin(2 * x)  # minus it is it, a quarter turn on: the sign cannot be told
    assert screen.reversed_sensor(_model_at(twin), -twin) is None
