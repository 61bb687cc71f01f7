"""Every parameter of every node, through the services `ros2 param` calls: each runtime one
takes a good value (an integer for a double too) and refuses out of range, NaN, inf and wrong
types with a reason, keeping its value; each start-up one is read-only. The list comes from the
nodes themselves (ListParameters, DescribeParameters), so a new parameter is covered too."""

from __future__ import annotations

import math
import time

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
RUNTIME = {"ked_params": {"camshaft_speed_rpm", "flywheel_inertia", "machine_config"},
           "ked_comparator": {"warn_nrmse", "error_nrmse", "augmented_config_path",
                              "auto_close_loop", "auto_window_cycles", "auto_hysteresis",
                              "auto_min_interval_s", "auto_min_improvement"},
           "ked_sim": {"camshaft_speed_rpm", "flywheel_inertia"}}
OWNED_ELSEWHERE = {"ked_sim": {"camshaft_speed_rpm", "flywheel_inertia"}}  # by /ked_params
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
            call(self.get_c, GetParameters.Request(names=[name]), tries=3).values[0])


def bad_values(d) -> list:
    if d.type == ParameterType.PARAMETER_DOUBLE:
        r = d.floating_point_range[0]
        return [r.to_value * 2 + 1.0, r.from_value - 1.0, math.nan, math.inf, -math.inf, "x",
                True, [1.0, 2.0]]
    if d.type == ParameterType.PARAMETER_STRING:
        return [3.0, True, "/no/such/directory/machine.yaml"]
    if d.type == ParameterType.PARAMETER_INTEGER and d.integer_range:
        r = d.integer_range[0]
        return [r.to_value + 1, r.from_value - 1, 2.5, "x", True]
    if d.type == ParameterType.PARAMETER_BOOL:
        return ["x", 1, 1.0]
    return ["x"]


def good_value(name: str, d, before, tmp_path):
    """A value the runtime parameter must take (an integer for a double, as the CLI sends)."""
    if d.type == ParameterType.PARAMETER_DOUBLE:
        rng = d.floating_point_range[0]
        return 0 if name == "warn_nrmse" else int(
            min(max(round(before), math.floor(rng.from_value) + 1), rng.to_value))
    if d.type == ParameterType.PARAMETER_INTEGER:
        return int(d.integer_range[0].from_value)
    if d.type == ParameterType.PARAMETER_BOOL:
        return not before
    if name == "machine_config":  # a machine file that loads
        from ked_twin.model.machine import DEFAULT_CONFIG
        return str(DEFAULT_CONFIG)
    return str(tmp_path / "augmented.yaml")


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
            elsewhere = OWNED_ELSEWHERE.get(node_name, set())
            for name, d in ours.items():
                before = ctl.get(name)
                tries = bad_values(d) if not d.read_only else [before]
                good = [before, float(before) * 1.1] if name in elsewhere else []
                for v in tries + good:  # good ones too where it is shown here, set on its owner
                    r = ctl.set(name, v)
                    assert not r.successful and r.reason, (name, v)
                    assert ctl.get(name) == before, (name, v)
                    if v in good:
                        assert "owned by /ked_params" in r.reason, r.reason
                if d.read_only or name in elsewhere:
                    continue
                good = good_value(name, d, before, tmp_path)
                r = ctl.set(name, good)
                assert r.successful, (name, good, r.reason)
                assert ctl.get(name) == good
                if d.type == ParameterType.PARAMETER_DOUBLE:
                    assert isinstance(ctl.get(name), float)
            if node_name == "ked_comparator":
                assert ctl.set("error_nrmse", 0.3).successful
                assert ctl.set("warn_nrmse", 0.25).successful
                r = ctl.set("warn_nrmse", 0.4)
                assert not r.successful and "must not exceed" in r.reason
                assert ctl.get("warn_nrmse") == 0.25


def test_sim_ignores_a_stray_bad_parameter_event():
    """A rogue publisher on /parameter_events posing as ked_params: the sim keeps its values,
    bad or good ones alike (it runs what ked_params holds), and takes a set on ked_params."""
    import rclpy.parameter

    with ros_context():
        params, sim, rogue = ParamNode(), SimNode(), Node("rogue")
        pub = rogue.create_publisher(ParameterEvent, "/parameter_events", 10)
        with spinning(params, sim, rogue):
            wait_for(lambda: pub.get_subscription_count() > 0 and sim._fetched, 10,
                     "the sim's subscription")
            rpm0, j0 = sim.runner.target_omega, float(sim.runner.sim.p[1])
            for name, v in (("camshaft_speed_rpm", math.nan), ("camshaft_speed_rpm", 1e6),
                            ("flywheel_inertia", -1.0), ("flywheel_inertia", "heavy"),
                            ("camshaft_speed_rpm", 250.0)):
                pub.publish(ParameterEvent(node="/ked_params", changed_parameters=[
                    ParamMsg(name=name, value=value(v))]))
            time.sleep(1.0)
            assert sim.runner.target_omega == rpm0
            assert float(sim.runner.sim.p[1]) == j0
            params.set_parameters([rclpy.parameter.Parameter("camshaft_speed_rpm", value=250.0)])
            wait_for(lambda: sim.runner.target_omega == pytest.approx(250.0 * math.pi / 30), 10,
                     "the value set on ked_params")
            assert float(sim.runner.sim.p[1]) == j0


def test_sim_shows_what_it_runs_and_names_the_owner():
    """/ked_sim camshaft_speed_rpm and flywheel_inertia follow what the twin runs (set on
    /ked_params); set on /ked_sim they are refused with the owner's name; /ked_params model.J2
    never disagrees with flywheel_inertia, and model.* cannot be set."""
    with ros_context():
        params, sim = ParamNode(), SimNode()
        on_params, on_sim = Ctl("ked_params"), Ctl("ked_sim")
        with spinning(params, sim, on_params, on_sim):
            wait_for(lambda: sim._fetched, 10, "the sim to reach ked_params")
            assert on_sim.get("camshaft_speed_rpm") == 160.0
            assert on_params.set("camshaft_speed_rpm", 400).successful
            assert on_params.set("flywheel_inertia", 0.2).successful
            wait_for(lambda: on_sim.get("camshaft_speed_rpm") == 400.0, 10, "the sim's 400 rpm")
            wait_for(lambda: on_sim.get("flywheel_inertia") == 0.2, 10, "the sim's J2")
            assert sim.runner.target_omega == pytest.approx(400.0 * math.pi / 30)
            assert float(sim.runner.sim.p[1]) == 0.2
            assert on_params.get("model.J2") == 0.2 == on_params.get("flywheel_inertia")
            r = on_sim.set("camshaft_speed_rpm", 300.0)
            assert not r.successful
            assert "ros2 param set /ked_params camshaft_speed_rpm 300.0" in r.reason
            assert sim.runner.target_omega == pytest.approx(400.0 * math.pi / 30)
            r = on_params.set("model.J2", 0.3)
            assert not r.successful and on_params.get("model.J2") == 0.2


ROS = ["--ros-args", "--log-level", "warn"]


def _run(exe: str, *ros: str, timeout: float = 60):
    import subprocess
    import sys

    return subprocess.run([sys.executable, "-m", f"ked_twin.nodes.{exe}", *ROS, *ros],
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize(("exe", "arg"), [
    ("param_node", "camshaft_speed_rpm:=-50"), ("param_node", "camshaft_speed_rpm:=700"),
    ("param_node", "flywheel_inertia:=0.0"), ("param_node", "camshaft_speed_rpm:=.nan"),
    ("param_node", "camshaft_speed_rpm:=fast"), ("sim_node", "sample_rate_hz:=-5"),
    ("sim_node", "camshaft_speed_rpm:=700"), ("comparator_node", "warn_nrmse:=-1")])
def test_a_bad_start_up_value_is_one_line_and_exit_2(exe, arg):
    p = _run(exe, "-p", arg)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and arg.split(":=")[0] in lines[0], p.stderr


def test_start_up_integers_are_doubles_and_model_is_the_machine(tmp_path):
    """`-p camshaft_speed_rpm:=300` (an integer) is 300.0, so is an integer in a params file;
    model.* from a params file is ignored with one warning, model.J2 is flywheel_inertia."""
    import subprocess
    import sys

    from ked_twin.model.machine import nominal

    f = tmp_path / "params.yaml"
    f.write_text("ked_params:\n  ros__parameters:\n    flywheel_inertia: 1\n"
                 "    model.J1: 9.9\n    model.J2: 0.5\n")
    proc = subprocess.Popen([sys.executable, "-m", "ked_twin.nodes.param_node", *ROS,
                             "-p", "camshaft_speed_rpm:=300", "--params-file", str(f)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with ros_context():
            ctl = Ctl("ked_params")
            with spinning(ctl):
                got = {n: ctl.get(n) for n in ("camshaft_speed_rpm", "flywheel_inertia",
                                               "model.J1", "model.J2")}
    finally:
        proc.terminate()
        _out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert got["camshaft_speed_rpm"] == 300.0 and isinstance(got["camshaft_speed_rpm"], float)
    assert got["flywheel_inertia"] == 1.0 == got["model.J2"]
    assert got["model.J1"] == nominal().J1
    warnings = [ln for ln in err.splitlines() if "ignored" in ln]
    assert len(warnings) == 1 and "model.J1" in warnings[0] and "model.J2" in warnings[0], err
