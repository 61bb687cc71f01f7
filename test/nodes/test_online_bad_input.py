"""The bad-input corpus replayed live (bag_player, a real process) into the comparator.

Each case ends in a WARN or ERROR diagnostic that names the trouble, or in correct handling;
the comparator keeps running (its input status keeps coming) and no compared cycle carries a
confident wrong error.
"""

from __future__ import annotations

import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from ked_twin.analysis import screen
from ked_twin.analysis import stream as st
from ked_twin.nodes.comparator_node import BAD_MESSAGES, ComparatorNode
from test.analysis.bad_bags import make

from .rosutil import reliable_sensors, ros_context, spinning, wait_for
from .test_replay import play

pytestmark = pytest.mark.ros
WARN, ERROR = DiagnosticStatus.WARN, DiagnosticStatus.ERROR

# case: (status name, level, words in its message or keys, player args)
CASES = {
    "nan_samples": ("ked_comparator/input", WARN, st.NON_FINITE, ()),
    "stamps_backwards": ("ked_comparator/input", WARN, st.BACKWARDS, ()),
    "duplicated_stamps": ("ked_comparator/input", WARN, st.DUPLICATE, ()),
    "gap": ("ked_comparator/input", WARN, screen.GAP, ()),
    "missing_pulse": ("ked_comparator/input", WARN, screen.TACHO_GLITCH, ()),
    "extra_pulse": ("ked_comparator/input", WARN, screen.TACHO_GLITCH, ()),
    "malformed_messages": ("ked_comparator/input", WARN, BAD_MESSAGES, ()),
    "dead_sensor": ("ked_comparator", ERROR, "not a cam motion", ()),
    "wrong_units": ("ked_comparator", ERROR, "not a cam motion", ()),
    "no_tacho": ("ked_comparator/input", ERROR, "tachometer silent", ("--loop",)),
    "no_accel": ("ked_comparator/input", ERROR, "accelerometer silent", ("--loop",)),
    "wrong_type": ("ked_comparator/input", ERROR, "accelerometer silent",
                   ("--loop", "--wait-for-subscribers", "1")),
}
HANDLED = ["daq_rate_change", "speed_change", "tacho_jitter"]


class DiagProbe(Node):
    def __init__(self):
        super().__init__("diag_probe")
        self.seen: list[tuple[float, DiagnosticStatus]] = []
        self.create_subscription(DiagnosticArray, "/diagnostics", self._on, 100)

    def _on(self, m: DiagnosticArray) -> None:
        self.seen += [(time.monotonic(), s) for s in m.status]

    def find(self, name, level, words):
        return [s for _, s in self.seen if s.name == name and s.level == level
                and (words in s.message or any(words in kv.key for kv in s.values))]

    def input_statuses_since(self, t):
        return [s for ts, s in self.seen if s.name == "ked_comparator/input" and ts > t]


def replay(bag, probe, args, until, timeout=40.0):
    """Play bag (to its end, or while `until` is false when looping); then check the comparator
    still reports."""
    proc = play(bag, *args)
    try:
        if "--loop" not in args:
            proc.wait(timeout=timeout)
        wait_for(until, timeout, "the expected outcome")
    finally:
        if proc.poll() is None:
            proc.kill()
        _out, err = proc.communicate(timeout=10)
    assert "Traceback" not in err, err
    t = time.monotonic()
    wait_for(lambda: probe.input_statuses_since(t), 5, "the comparator's next input status")


@pytest.mark.parametrize("case", list(CASES))
def test_bad_input_gets_a_diagnostic_and_the_node_runs_on(tmp_path, case):
    name, level, words, args = CASES[case]
    bag = make(case, tmp_path)
    with ros_context():
        comp, probe = ComparatorNode(parameter_overrides=reliable_sensors()), DiagProbe()
        with spinning(comp, probe):
            replay(bag, probe, args, lambda: probe.find(name, level, words))
            if level == WARN:  # the rest of the recording is still compared
                wait_for(lambda: comp.cycles_compared >= 2, 20, "the sound cycles")
    for c in comp.results:  # what was compared is right: the machine is nominal
        assert c.nrmse < 0.05 or case in ("dead_sensor", "wrong_units"), (case, c.nrmse, c.rpm)


@pytest.mark.parametrize("case", HANDLED)
def test_handled_input_is_compared_at_its_own_speed(tmp_path, case):
    from test.analysis.bad_bags import good

    bag = make(case, tmp_path)
    n = len(good().tacho) - 1 + (5 if case == "speed_change" else 0)
    with ros_context():
        comp, probe = ComparatorNode(parameter_overrides=reliable_sensors()), DiagProbe()
        with spinning(comp, probe):
            replay(bag, probe, (), lambda: comp.cycles_compared >= n - 1)
    assert not probe.find("ked_comparator", ERROR, "")
    bound = 0.1 if case in ("daq_rate_change", "tacho_jitter") else 0.05
    assert all(c.nrmse < bound for c in comp.results), [c.nrmse for c in comp.results]
    if case == "speed_change":
        assert {round(c.rpm / 30) for c in comp.results} == {10, 11}  # 300 and 330 rpm


@pytest.mark.parametrize("case", ["too_short", "only_dwell"])
def test_short_recordings_compare_nothing(tmp_path, case):
    """One whole cycle (or none) cannot be told from a glitch: nothing is compared."""
    bag = make(case, tmp_path)
    with ros_context():
        comp, probe = ComparatorNode(parameter_overrides=reliable_sensors()), DiagProbe()
        with spinning(comp, probe):
            replay(bag, probe, (), lambda: comp.received_accel > 0)
            time.sleep(1.0)  # what was cut would be compared by now
    assert comp.cycles_compared == 0
    assert not probe.find("ked_comparator", ERROR, "")
