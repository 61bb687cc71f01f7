"""Every parameter of every node, through the services `ros2 param` calls: each runtime one
takes a good value (an integer for a double too) and refuses out of range, NaN, inf and wrong
types with a reason, keeping its value; each start-up one is read-only. The list comes from the
nodes themselves (ListParameters, DescribeParameters), so a new parameter is covered too."""

from __future__ import annotations

import math

import pytest
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterEvent, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python

from ked_twin.nodes.comparator_node import ComparatorNode
from ked_twin.nodes.param_node import ParamNode
from ked_twin.nodes.sim_node import SimNode

from .rosutil import call, ros_context, spinning, wait_for
from .test_param_sim import value as scalar_value

pytestmark = pytest.mark.ros
NODES = {"ked_params": ParamNode, "ked_comparator": ComparatorNode, "ked_sim": SimNode}
RUNTIME = {"ked_params": {"camshaft_speed_rpm", "flywheel_inertia"},
           "ked_comparator": {"warn_nrmse", "error_nrmse", "augmented_config_path"},
           "ked_sim": set()}
ROS_OWN = {"use_sim_time", "start_type_description_service"}  # rclpy's, not ours


def value(v):
    if isinstance(v, list):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=v)
    return scalar_value(v)


class Ctl(Node):
    def __init__(self, target: str):
        super().__init__("param_probe")
        mk = lambda srv, name: self.create_client(srv, f"/{target}/{name}")  # noqa: E731
        self.ls, self.desc = mk(ListParameters, "list_parameters"), mk(DescribeParameters,
                                                                       "describe_parameters")
        self.get_c, self.set_c = mk(GetParameters, "get_parameters"), mk(SetParameters,
                                                                         "set_parameters")

    def set(self, name, v):
        return call(self.set_c, SetParameters.Request(
            parameters=[ParamMsg(name=name, value=value(v))])).results[0]

    def get(self, name):
        return parameter_value_to_python(
            call(self.get_c, GetParameters.Request(names=[name])).values[0])


def bad_values(d) -> list:
    if d.type == ParameterType.PARAMETER_DOUBLE:
        r = d.floating_point_range[0]
        return [r.to_value * 2 + 1.0, r.from_value - 1.0, math.nan, math.inf, -math.inf, "x",
                True, [1.0, 2.0]]
    if d.type == ParameterType.PARAMETER_STRING:
        return [3.0, True, "/no/such/directory/machine.yaml"]
    return ["x"]


@pytest.mark.parametrize("node_name", list(NODES))
def test_every_parameter_refuses_bad_values_with_a_reason(node_name, tmp_path):
    with ros_context():
        node, ctl = NODES[node_name](), Ctl(node_name)
        with spinning(node, ctl):
            names = call(ctl.ls, ListParameters.Request()).result.names
            descs = call(ctl.desc, DescribeParameters.Request(names=names)).descriptors
            ours = {d.name: d for d in descs if d.name not in ROS_OWN}
            runtime = {n for n, d in ours.items() if not d.read_only}
            assert runtime == RUNTIME[node_name]
            for name, d in ours.items():
                before = ctl.get(name)
                tries = bad_values(d) if not d.read_only else [before]
                for v in tries:
                    r = ctl.set(name, v)
                    assert not r.successful and r.reason, (name, v)
                    assert ctl.get(name) == before, (name, v)
                if d.read_only:
                    continue
                if d.type == ParameterType.PARAMETER_DOUBLE:  # an integer, as the CLI sends
                    rng = d.floating_point_range[0]
                    good = int(min(max(round(before), math.floor(rng.from_value) + 1),
                                   rng.to_value))
                    if name == "warn_nrmse":
                        good = 0
                    r = ctl.set(name, good)
                    assert r.successful, (name, good, r.reason)
                    assert ctl.get(name) == float(good)
                else:
                    r = ctl.set(name, str(tmp_path / "augmented.yaml"))
                    assert r.successful, r.reason
            if node_name == "ked_comparator":
                assert ctl.set("error_nrmse", 0.3).successful
                assert ctl.set("warn_nrmse", 0.25).successful
                r = ctl.set("warn_nrmse", 0.4)
                assert not r.successful and "must not exceed" in r.reason
                assert ctl.get("warn_nrmse") == 0.25


def test_sim_ignores_a_stray_bad_parameter_event():
    """A rogue publisher on /parameter_events posing as ked_params: the sim keeps its values."""
    with ros_context():
        sim, rogue = SimNode(), Node("rogue")
        pub = rogue.create_publisher(ParameterEvent, "/parameter_events", 10)
        with spinning(sim, rogue):
            wait_for(lambda: pub.get_subscription_count() > 0, 10, "the sim's subscription")
            rpm0, j0 = sim.runner.target_omega, float(sim.runner.sim.p[1])
            for name, v in (("camshaft_speed_rpm", math.nan), ("camshaft_speed_rpm", 1e6),
                            ("flywheel_inertia", -1.0), ("flywheel_inertia", "heavy")):
                pub.publish(ParameterEvent(node="/ked_params", changed_parameters=[
                    ParamMsg(name=name, value=value(v))]))
            pub.publish(ParameterEvent(node="/ked_params", changed_parameters=[
                ParamMsg(name="camshaft_speed_rpm", value=value(250.0))]))
            wait_for(lambda: sim.runner.target_omega == pytest.approx(250.0 * math.pi / 30), 10,
                     "the good value after the bad ones")
            assert rpm0 != sim.runner.target_omega
            assert float(sim.runner.sim.p[1]) == j0
