"""Two machines' twins side by side on one ROS domain, each moved whole by `-r __ns:=...`
(INTERFACE.md: relative names): every node a real process, as `ros2 run` starts it. No
crosstalk: each comparator compares only its own machine's recording, a speed set on one
twin's ked_params reaches only that twin's sim, and the two comparators' /diagnostics
statuses carry their own names."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.srv import SetParameters
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray

from ked_twin.nodes.messages import read_labelled_array

from .rosutil import call, node_process, ros_context, spinning, stopped, wait_for
from .test_param_sim import ParamMsg, value

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
MACHINES = {"/line1/m1": ("nominal_160", 160.4), "/line2/m7": ("machine_b_300", 302.7)}
SIM_RPM = {"/line1/m1": 160.0, "/line2/m7": 240.0}  # line2's sim is set to 240 while running


def start(ns: str, bag: str, logs: Path) -> list[subprocess.Popen]:
    mod = [sys.executable, "-m"]
    ros = ["--ros-args", "-r", f"__ns:={ns}"]
    cmds = [[*mod, "ked_twin.nodes.param_node", *ros],
            [*mod, "ked_twin.nodes.sim_node", *ros, "-p", "sample_rate_hz:=200.0"],
            [*mod, "ked_twin.nodes.comparator_node", *ros],
            [*mod, "ked_twin.nodes.bag_player", str(ROOT / "bags" / bag), "--loop",
             "--wait-for-subscribers", "20", *ros]]
    return [node_process(c, logs / f"{ns.replace('/', '_')}_{k}.log")
            for k, c in enumerate(cmds)]


class Probe(Node):
    def __init__(self):
        super().__init__("ns_probe")
        self.errors: dict[str, list] = {ns: [] for ns in [*MACHINES, ""]}
        self.cycles: dict[str, list] = {ns: [] for ns in [*MACHINES, ""]}
        self.status: dict[str, set] = {}
        for ns in self.errors:
            self.create_subscription(Float64MultiArray, f"{ns}/comparator/cycle_error",
                                     lambda m, ns=ns: self.errors[ns].append(
                                         read_labelled_array(m)), 50)
            self.create_subscription(Float64MultiArray, f"{ns}/twin/cycle",
                                     lambda m, ns=ns: self.cycles[ns].append(
                                         read_labelled_array(m)), 50)
        self.create_subscription(DiagnosticArray, "/diagnostics", self._diag, 100)
        self.set_c = self.create_client(SetParameters, "/line2/m7/ked_params/set_parameters")

    def _diag(self, m: DiagnosticArray) -> None:
        for s in m.status:
            rpm = [kv.value for kv in s.values if kv.key == "camshaft_speed_rpm"]
            self.status.setdefault(s.name, set()).update(round(float(r)) for r in rpm)


def test_two_twins_in_two_namespaces_do_not_cross(tmp_path):
    procs = [p for ns, (bag, _rpm) in MACHINES.items() for p in start(ns, bag, tmp_path)]
    try:
        with ros_context():
            probe = Probe()
            with spinning(probe):
                r = call(probe.set_c, SetParameters.Request(parameters=[
                    ParamMsg(name="camshaft_speed_rpm", value=value(SIM_RPM["/line2/m7"]))]),
                    timeout=30, tries=3).results[0]  # idempotent: an answer lost under load
                assert r.successful, r.reason
                wait_for(lambda: all(len(probe.errors[ns]) >= 4 for ns in MACHINES), 120,
                         "4 compared cycles from each twin")
                wait_for(lambda: all(
                    probe.cycles[ns] and abs(np.mean(probe.cycles[ns][-1]["camshaft_speed_rpm"])
                                             - SIM_RPM[ns]) < 8 for ns in MACHINES), 60,
                    "each sim at its own speed")
            for p in procs:
                assert p.poll() is None, p.log.read_text()[-2000:]
    finally:
        errs = stopped(procs)
    assert all(p.returncode == 0 for p in procs), [e[-1500:] for e in errs]
    assert not probe.errors[""] and not probe.cycles[""], "something published in the root"
    for ns, (_bag, rpm) in MACHINES.items():
        speeds = np.array([e["rpm"][0] for e in probe.errors[ns]])
        assert np.all(np.abs(speeds - rpm) < 3.0), (ns, speeds)  # its own machine, only
        name = f"{ns.lstrip('/')}/ked_comparator"
        assert probe.status.get(name, set()) == {round(rpm)}, (name, probe.status)
        assert f"{ns.lstrip('/')}/ked_sim" in probe.status
    assert "ked_comparator" not in probe.status
