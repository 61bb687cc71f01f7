"""CycleStream: cycles only when covered, resync on a restart or a looping player; fuzzed."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ked_twin.analysis.stream import CycleStream


def feed(stream, t, a, pulses):
    events = sorted([(x, 0, y) for x, y in zip(t, a, strict=True)] + [(p, 1, 0.0) for p in pulses])
    out = []
    for x, kind, y in events:
        (stream.add_sample(x, y) if kind == 0 else stream.add_pulse(x))
        out += stream.ready()
    return out


def test_started_mid_cycle_begins_at_next_pulse():
    t = np.arange(0.37, 3.0, 1e-3)
    cycles = feed(CycleStream(), t, np.sin(t), [0.0, 0.5, 1.0, 1.5, 2.0, 2.5])
    assert [(c[0], c[1]) for c in cycles] == [(0.5, 1.0), (1.0, 1.5), (1.5, 2.0), (2.0, 2.5)]
    for t0, t1, tt, _ in cycles:
        assert tt[0] <= t0 and tt[-1] >= t1


def test_time_jumping_back_resyncs():
    s = CycleStream()
    t = np.arange(0.0, 2.05, 1e-3)
    first = feed(s, t, np.cos(t), [0.1, 0.6, 1.1, 1.6])
    again = feed(s, t, np.cos(t), [0.1, 0.6, 1.1, 1.6])  # a looping player starts over
    assert len(first) == len(again) == 3
    assert s.resyncs == 1


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(allow_nan=True, allow_infinity=True),
                          st.floats(allow_nan=True, allow_infinity=True),
                          st.booleans()), max_size=300))
def test_any_input_never_raises_and_cycles_are_covered(events):
    s = CycleStream()
    for x, y, is_pulse in events:
        (s.add_pulse(x) if is_pulse else s.add_sample(x, y))
        for t0, t1, t, a in s.ready():
            assert t0 < t1 and t[0] <= t0 and t[-1] >= t1 and np.isfinite(a).all()


def test_quiet_tachometer_holds_no_samples():
    s = CycleStream()
    s.add_pulse(0.0)
    for k in range(20000):  # 20 s of samples and no second pulse
        s.add_sample(k * 1e-3, 1.0)
        s.ready()
    assert len(s._t) <= 5000  # at most max_cycle_s worth, not everything


def test_refusals_are_counted_by_kind():
    from ked_twin.analysis import stream as s_

    s = CycleStream(absurd=1e4)
    for t, a in [(0.0, 1.0), (0.001, float("nan")), (0.002, 1e9), (0.003, 2.0), (0.0025, 3.0),
                 (0.003, 4.0), (float("inf"), 1.0)]:
        s.add_sample(t, a)
    s.add_pulse(0.0)
    s.add_pulse(0.0)
    assert s.faults == {s_.NON_FINITE: 2, s_.ABSURD: 1, s_.BACKWARDS: 1, s_.DUPLICATE: 1,
                        s_.BAD_PULSE: 1}
    assert s.rejected == 6 and s.resyncs == 0
