"""ked_params + ked_sim through the SetParameters service, exactly what `ros2 param set` calls."""

import math
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from ked_twin.nodes.messages import read_labelled_array, to_time
from ked_twin.nodes.param_node import ParamNode
from ked_twin.nodes.sim_node import SimNode

from .rosutil import call, ros_context, spinning, wait_for

pytestmark = pytest.mark.ros


def value(v) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)


def set_param(client, name, v):
    res = call(client, SetParameters.Request(parameters=[ParamMsg(name=name, value=value(v))]))
    return res.results[0]


class CycleProbe(Node):
    def __init__(self):
        super().__init__("probe")
        self.cycles = []
        self.create_subscription(Float64MultiArray, "/twin/cycle",
                                 lambda m: self.cycles.append(read_labelled_array(m)), 50)
        self.set_client = self.create_client(SetParameters, "/ked_params/set_parameters")

    def mean_speed(self, k=-1):
        return float(np.mean(self.cycles[k]["camshaft_speed_rpm"]))


@pytest.fixture
def ros():
    with ros_context():
        yield


def test_speed_change_and_refusals(ros):
    params, sim, probe = ParamNode(), SimNode(), CycleProbe()
    with spinning(params, sim, probe):
        wait_for(lambda: len(probe.cycles) >= 2, 20, "first simulated cycles")
        assert abs(probe.mean_speed() - 160.0) < 5.0
        # an integer, as `ros2 param set /ked_params camshaft_speed_rpm 400` sends it
        r = set_param(probe.set_client, "camshaft_speed_rpm", 400)
        assert r.successful, r.reason
        assert params.get_parameter("camshaft_speed_rpm").value == 400.0
        n0 = len(probe.cycles)
        # 240 rpm of ramp at 200 rpm/s, then a few cycles of 0.15 s
        wait_for(lambda: len(probe.cycles) > n0 + 3 and abs(probe.mean_speed() - 400) < 12,
                 20, "the published camshaft speed to reach 400 rpm")
        for bad in (700.0, -5.0, 0.0, math.nan, math.inf, "fast", True):
            r = set_param(probe.set_client, "camshaft_speed_rpm", bad)
            assert not r.successful and r.reason, bad
        assert params.get_parameter("camshaft_speed_rpm").value == 400.0
        time.sleep(0.3)  # any stray event would have reached the sim by now
        assert sim.runner.rpm == pytest.approx(400.0)
        assert sim.runner.target_omega == pytest.approx(400.0 * math.pi / 30)
        r = set_param(probe.set_client, "flywheel_inertia", 1e9)
        assert not r.successful
        r = set_param(probe.set_client, "model.J1", 1.0)
        assert not r.successful  # read-only


def test_flywheel_tripled_cuts_speed_oscillation(ros):
    """Paper: +-18 % -> +-2.7 % at 160 rpm. A fast /clock lets 60 s of machine time pass."""
    sim_time = [Parameter("use_sim_time", value=True)]
    params = ParamNode()
    sim = SimNode(parameter_overrides=[*sim_time, Parameter("sample_rate_hz", value=50.0)])
    probe = CycleProbe()
    clock_node = Node("test_clock")
    pub = clock_node.create_publisher(Clock, "/clock", 10)
    t_model = [1.0]

    def tick():  # about 20x real time: 0.2 s of machine time every 10 ms of wall time
        t_model[0] += 0.2
        pub.publish(Clock(clock=to_time(t_model[0])))

    clock_node.create_timer(0.01, tick)

    def swing(cycles):
        sp = np.concatenate([c["camshaft_speed_rpm"] for c in cycles])
        return (sp.max() - sp.min()) / 2 / 160.0

    with spinning(params, sim, probe, clock_node):
        wait_for(lambda: len(probe.cycles) >= 40, 60, "15 s of machine time")
        before = swing(probe.cycles[-10:])
        n0 = len(probe.cycles)
        assert set_param(probe.set_client, "flywheel_inertia", 3 * 0.0922).successful
        wait_for(lambda: sim.runner.sim.p[1] == pytest.approx(3 * 0.0922), 5, "J2 tripled")
        wait_for(lambda: len(probe.cycles) >= n0 + 120, 120, "45 s more machine time")
        after = swing(probe.cycles[-10:])
    assert 0.08 < before < 0.25
    assert after < before / 2.5


def test_burst_of_1000_changes(ros):
    """1000 SetParameters requests in about a second, valid and not, on both runtime parameters:
    each answered, the sim ends on the last good values and never takes a bad one."""
    params, sim, probe = ParamNode(), SimNode(), CycleProbe()
    taken = {"camshaft_speed_rpm": [], "flywheel_inertia": []}

    def spy(name, orig):
        def f(v):
            taken[name].append(v)
            orig(v)
        return f

    sim.runner.set_speed = spy("camshaft_speed_rpm", sim.runner.set_speed)
    sim.runner.set_J2 = spy("flywheel_inertia", sim.runner.set_J2)
    draws = {"camshaft_speed_rpm": ((100.0, 450.0), [math.nan, 900.0, -1.0, math.inf]),
             "flywheel_inertia": ((0.05, 0.5), [math.nan, 20.0, 0.0, -math.inf])}
    with spinning(params, sim, probe):
        assert probe.set_client.wait_for_service(timeout_sec=10)
        wait_for(lambda: sim._fetched, 10, "the sim to reach ked_params")
        rng = np.random.default_rng(3)
        futures, good = [], {n: [] for n in draws}
        for k in range(1000):
            name = list(draws)[k % 2]
            (lo, hi), bads = draws[name]
            bad = k % 3 == 0
            v = bads[k % 4] if bad else float(rng.uniform(lo, hi))
            if not bad:
                good[name].append(v)
            req = SetParameters.Request(parameters=[ParamMsg(name=name, value=value(v))])
            futures.append((bad, probe.set_client.call_async(req)))
        wait_for(lambda: all(f.done() for _, f in futures), 60, "1000 answers")
        for bad, f in futures:
            assert f.result().results[0].successful != bad
        for name in draws:
            wait_for(lambda n=name: taken[n] and taken[n][-1] == good[n][-1], 20,
                     f"the last good {name} in the sim")
    for name, ((lo, hi), _) in draws.items():
        assert all(math.isfinite(v) and lo <= v <= hi for v in taken[name])
        assert params.get_parameter(name).value == good[name][-1]


def test_a_clock_jump_is_followed_not_computed(ros):
    """A /clock that jumps a day ahead (a bag's clock, a process suspended and resumed): the sim
    follows it from its state within a callback or two, keeps publishing cycles, and never
    tries to compute the day (which would leave the node deaf, to a signal too, for hours)."""
    sim = SimNode(parameter_overrides=[Parameter("use_sim_time", value=True),
                                       Parameter("sample_rate_hz", value=50.0)])
    probe = CycleProbe()
    clock_node = Node("test_clock")
    pub = clock_node.create_publisher(Clock, "/clock", 10)
    t_model = [1.0]

    def tick():
        t_model[0] += 0.05
        pub.publish(Clock(clock=to_time(t_model[0])))

    clock_node.create_timer(0.01, tick)
    with spinning(sim, probe, clock_node):
        wait_for(lambda: len(probe.cycles) >= 3, 60, "cycles before the jump")
        t_model[0] += 86400.0
        n0 = len(probe.cycles)
        wait_for(lambda: len(probe.cycles) >= n0 + 3, 20, "cycles after the jump")
        machine_t = sim.runner.t
    assert machine_t < 3600.0  # the day was not simulated
