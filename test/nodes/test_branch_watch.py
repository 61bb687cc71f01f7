"""The sim says when its twin has no repeating cycle or has left the machine's branch: the
ROS-free watch on real twin runs (model.runner), and ked_sim's /diagnostics after a ramp."""

import math
import time
from types import SimpleNamespace

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node

from ked_twin.model import dynamics as d
from ked_twin.model.machine import nominal
from ked_twin.model.runner import Runner
from ked_twin.nodes.branch_watch import REPEATS, BranchWatch, steadiest_start

from .rosutil import wait_for


def run(watch: BranchWatch, r: Runner, seconds: float, target: float | None = None):
    if target is not None:
        r.set_speed(target)
    t_end = r.t + seconds
    while r.t < t_end:
        _rows, cycles = r.advance(0.05)
        settled = abs(r.sim.p[d.OMEGA] - r.target_omega) < 1e-9
        for c in cycles:
            per = c.per_angle(watch.n)
            watch.feed(per["rocker_accel"], per["camshaft_speed_rpm"], settled)


def status(watch: BranchWatch, r: Runner):
    return watch.status(r.target_omega * 30 / math.pi, float(r.sim.p[d.J2]), ramping=False)


def test_a_twin_on_its_steady_cycle_repeats():
    m = nominal()
    r = Runner(m, 160.0)
    r.sim.set_state(steadiest_start(m, 160.0), 0.0)
    w = BranchWatch(m, 720, search=lambda *_a: pytest.fail("no search while it repeats"))
    run(w, r, 2.0)
    st = status(w, r)
    assert st.level == "OK" and "repeats" in st.message, st
    assert max(w.changes) < REPEATS


def test_a_ramp_to_400_leaves_the_branch_and_says_so():
    """The issue's case: 160 -> 400 rpm through the drive's ramp lands on a response that does
    not repeat, where the machine at 400 rpm has a repeating branch."""
    m = nominal()
    r = Runner(m, 160.0)
    r.sim.set_state(steadiest_start(m, 160.0), 0.0)
    w = BranchWatch(m, 720)
    run(w, r, 4.0, target=400.0)
    assert w.status(400.0, m.J2, ramping=True).level == "OK"  # a ramp is not judged
    st = wait_for(lambda: (s := status(w, r)) and "branches_found" in s.values and s, 60,
                  "the branches at 400 rpm")
    assert st.level == "WARN", st
    change = float(st.values["cycle_change_pct"])
    assert change > 100 * REPEATS and f"differ by {change:.0f} %" in st.message
    assert "left the machine's branch" in st.message and "repeating one" in st.message
    lo, hi = st.values["cycle_speed_min_rpm"], st.values["cycle_speed_max_rpm"]
    assert hi - lo > 80  # it swings (the steady 400 rpm cycle stays within about +-12 %)


def test_no_repeating_branch_is_said_too():
    m = nominal()
    grid = np.arange(720) * (2 * np.pi / 720)
    rows = np.zeros((720, 14))
    rows[:, 2], rows[:, 11] = grid, np.sin(grid)
    rattle = SimpleNamespace(origin="run-up from rest", periodic=False, change=0.09,
                             steady=SimpleNamespace(cycles=[rows]))
    w = BranchWatch(m, 720, search=lambda *_a: [rattle])
    for k in range(5):
        w.feed(np.sin(grid) * (1 + 0.1 * (k % 2)), np.full(720, 220.0))
    st = wait_for(lambda: (s := w.status(220.0, m.J2, False)) and "branches_found" in s.values
                  and s, 10, "the fake search")
    assert st.level == "WARN"
    assert "no branch found at 220 rpm repeats (steadiest: run-up from rest, change 9.0 %)" \
        in st.message


@pytest.mark.ros
def test_sim_node_warns_on_diagnostics_after_the_ramp():
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.srv import SetParameters

    from ked_twin.nodes.param_node import ParamNode
    from ked_twin.nodes.sim_node import SimNode

    from .rosutil import call, ros_context, spinning
    from .test_param_sim import value

    seen: list = []
    with ros_context():
        params, sim, probe = ParamNode(), SimNode(), Node("diag_probe")
        probe.create_subscription(DiagnosticArray, "/diagnostics", lambda m: seen.extend(
            (time.monotonic(), s) for s in m.status if s.name == "ked_sim"), 50)
        set_c = probe.create_client(SetParameters, "/ked_params/set_parameters")
        with spinning(params, sim, probe):
            wait_for(lambda: any("repeats" in s.message for _t, s in seen), 20,
                     "the twin repeating at 160 rpm")
            assert all(s.level == DiagnosticStatus.OK for _t, s in seen)
            r = call(set_c, SetParameters.Request(parameters=[
                ParamMsg(name="camshaft_speed_rpm", value=value(400.0))])).results[0]
            assert r.successful
            wait_for(lambda: any("left the machine's branch" in s.message for _t, s in seen),
                     40, "the sim to say it left the branch")
    st = next(s for _t, s in seen if "left the machine's branch" in s.message)
    assert st.level == DiagnosticStatus.WARN
    assert {kv.key for kv in st.values} >= {"cycle_change_pct", "steadier_branch"}
