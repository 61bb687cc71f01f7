"""Field recordings and field habits (issue 13, the node side): what `ros2 bag record -a`, real
DAQs and real command lines give the player, the sim and the comparator."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParamMsg
from rcl_interfaces.msg import ParameterEvent, ParameterType, ParameterValue
from rclpy.node import Node
from rclpy.serialization import serialize_message

from ked_twin.nodes.param_node import ParamNode
from ked_twin.nodes.sim_node import SimNode
from ked_twin.plant.plant import PlantConfig, simulate
from test.analysis.bad_bags import write_field

from .rosutil import ros_context, spinning, wait_for
from .test_replay import PLAYER, play

pytestmark = pytest.mark.ros


def recorded_with_a(path: Path) -> Path:
    """A machine recorded with `ros2 bag record -a`: beside the sensors, ked_params' change of
    camshaft_speed_rpm to 550 and the comparator's OKs of the day."""
    ev = ParameterEvent(node="/ked_params", changed_parameters=[ParamMsg(
        name="camshaft_speed_rpm", value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=550.0))])
    diag = DiagnosticArray(status=[DiagnosticStatus(
        level=DiagnosticStatus.OK, name="ked_comparator", message="replayed OK")])
    rec = simulate(PlantConfig(rpm=240.0, cycles=8, seed=31))
    return write_field(rec, path, extra=(
        ("/parameter_events", "rcl_interfaces/msg/ParameterEvent", None, serialize_message(ev)),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", None, serialize_message(diag))))


class BusProbe(Node):
    """What reaches /diagnostics and /parameter_events."""

    def __init__(self) -> None:
        super().__init__("bus_probe")
        self.diags: list[DiagnosticStatus] = []
        self.events: list[ParameterEvent] = []
        self.create_subscription(DiagnosticArray, "/diagnostics",
                                 lambda m: self.diags.extend(m.status), 100)
        self.create_subscription(ParameterEvent, "/parameter_events", self.events.append, 100)

    def replayed_oks(self) -> list[DiagnosticStatus]:
        return [s for s in self.diags if s.message == "replayed OK"]

    def claims_550(self) -> list[ParameterEvent]:
        return [e for e in self.events if e.node == "/ked_params" and any(
            p.value.double_value == 550.0 for p in e.changed_parameters)]


def stop(proc: subprocess.Popen) -> str:
    """End a node's process as Ctrl-C does (its endpoints leave the graph at once, where a
    killed one's linger until their lease runs out), killed if it has not ended in 10 s."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
    _out, err = proc.communicate(timeout=10)
    assert "Traceback" not in err, err
    return err


@pytest.mark.parametrize("system", [False, True])
def test_a_replay_does_not_speak_for_live_nodes(tmp_path, system):
    """Left out by default (said once); played when asked, the sim still takes its speed only
    from its own ked_params, which holds 160."""
    bag = recorded_with_a(tmp_path / "record_a")
    with ros_context():
        params, sim, probe = ParamNode(), SimNode(), BusProbe()
        taken: list[float] = []
        orig = sim.runner.set_speed
        sim.runner.set_speed = lambda v: (taken.append(v), orig(v))
        with spinning(params, sim, probe):
            wait_for(lambda: sim._fetched and taken, 10, "the sim to reach ked_params")
            args = ["--loop", "--wait-for-subscribers", "0"]
            proc = play(bag, *args, *(["--include-system-topics"] if system else []))
            try:
                time.sleep(5.0)  # two loops of the bag
                assert proc.poll() is None
            finally:
                err = stop(proc)
            if system:  # what the sim was offered: the recording's events and OKs
                assert probe.claims_550() and probe.replayed_oks()
            else:
                assert not probe.claims_550() and not probe.replayed_oks()
                assert err.count("left out /diagnostics, /parameter_events") == 1, err
            assert 550.0 not in taken
            assert sim.get_parameter("camshaft_speed_rpm").value == 160.0
            assert params.get_parameter("camshaft_speed_rpm").value == 160.0


def run_player(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([*PLAYER, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def small_bag(tmp_path_factory) -> Path:
    rec = simulate(PlantConfig(rpm=300.0, cycles=4, seed=32))
    return write_field(rec, tmp_path_factory.mktemp("bags") / "small")


class CountProbe(Node):
    def __init__(self, topic: str) -> None:
        from sensor_msgs.msg import Imu

        from ked_twin.nodes.messages import sensor_qos

        super().__init__("count_probe")
        self.n = 0
        self.create_subscription(Imu, topic, self._on, sensor_qos())

    def _on(self, _m) -> None:
        self.n += 1


@pytest.mark.parametrize("form", [["--remap", "/rocker/accel:=/machine1/rocker/accel"],
                                  ["--remap=/rocker/accel=/machine1/rocker/accel"]])
def test_remap_as_the_readme_writes_it(small_bag, form):
    """FROM:=TO after --remap reaches the player (rclpy would take it for its own and drop
    it), after the bag or before it; FROM=TO too."""
    with ros_context():
        probe = CountProbe("/machine1/rocker/accel")
        with spinning(probe):
            for args in ([str(small_bag), *form], [*form, str(small_bag)]):
                before = probe.n
                r = run_player(*args, "--wait-for-subscribers", "10")
                assert r.returncode == 0, r.stderr
                wait_for(lambda b=before: probe.n - b > 1000, 10, "the remapped samples")


BROKEN = "a: [\n"  # a params file YAML cannot read


@pytest.mark.parametrize("args, words", [
    (["--remap", "/rocker/accel"], "--remap wants FROM:=TO, got '/rocker/accel'"),
    (["--remap", "A:=bad//name"], "'bad//name' is not a topic name"),
    (["--remap"], "--remap wants FROM:=TO"),
    (["--ros-args", "--params-file", "/nonexistent/p.yaml"], "Couldn't parse params file"),
    (["--ros-args", "--params-file", "BROKEN"], "Couldn't parse params file"),
    (["--ros-args", "-p"], "trailing -p"),
])
def test_a_broken_command_line_is_one_line_and_exit_2(small_bag, tmp_path, args, words):
    broken = tmp_path / "broken.yaml"
    broken.write_text(BROKEN)
    args = [str(broken) if a == "BROKEN" else a for a in args]
    r = run_player(str(small_bag), *args)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0] and lines[0].startswith("bag_player: "), lines


def test_every_node_takes_a_trailing_p_as_one_line():
    import sys

    r = subprocess.run([sys.executable, "-m", "ked_twin.nodes.sim_node", "--ros-args", "-p"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "trailing -p" in r.stderr


@pytest.mark.parametrize("offset, words", [
    ("1e6", "beyond the bag"), ("nan", "--start-offset must be"), ("-1", "--start-offset must be"),
    ("inf", "--start-offset must be")])
def test_a_start_offset_outside_the_bag_is_refused(small_bag, offset, words):
    r = run_player(str(small_bag), "--start-offset", offset)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], lines


def test_a_start_offset_inside_the_bag_plays_the_rest(small_bag):
    with ros_context():
        probe = CountProbe("/rocker/accel")
        with spinning(probe):
            r = run_player(str(small_bag), "--start-offset", "0.4", "--wait-for-subscribers", "10")
            assert r.returncode == 0, r.stderr
            total = simulate(PlantConfig(rpm=300.0, cycles=4, seed=32)).t.size
            wait_for(lambda: probe.n > total // 3, 10, "the rest of the bag")
            time.sleep(0.5)
            assert probe.n < total


def started_log(module: str, params: Path, tmp_path: Path, words: str,
                timeout: float = 20.0) -> str:
    """stderr of `module --ros-args --params-file params` once it holds words (or timeout s)."""
    import contextlib
    import signal
    import sys

    log = tmp_path / f"{module}.log"
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", f"ked_twin.nodes.{module}", "--ros-args",
                                 "--params-file", str(params)], stdout=f, stderr=subprocess.STDOUT)
        try:
            with contextlib.suppress(AssertionError):
                wait_for(lambda: words in log.read_text(), timeout, words)
        finally:
            proc.send_signal(signal.SIGINT)
            proc.wait(timeout=20)
    return log.read_text()


@pytest.mark.parametrize("module, text, words", [
    ("comparator_node", "ked_comparator:\n  ros__parameters:\n    warn_nmrse: 0.2\n",
     "unknown parameter(s) warn_nmrse ignored; ked_comparator has: "),
    ("param_node", "ked_parms:\n  ros__parameters:\n    camshaft_speed_rpm: 300.0\n",
     "has no section for /ked_params (it has: ked_parms)"),
    ("comparator_node", "/**:\n  ros__parameters:\n    warn_nrmse: 0.2\n", None),
])
def test_a_params_file_that_is_not_used_is_said(tmp_path, module, text, words):
    params = tmp_path / "params.yaml"
    params.write_text(text)
    # a file that is used: the node has run 6 s, its start-up long done
    out = started_log(module, params, tmp_path, words or "\0", 20.0 if words else 6.0)
    if words is None:  # a file that is used: no warning about it
        assert "unknown parameter" not in out and "no section" not in out, out
        assert "Traceback" not in out, out
        return
    assert words in out, out
    if "unknown" in words:
        assert "warn_nrmse" in out.split(words, 1)[1].splitlines()[0]  # the known ones listed
    assert out.count(words) == 1 and "Traceback" not in out, out


def test_two_players_on_one_topic_are_an_input_error(small_bag):
    """One player looping: no such error; a second one onto the same topics: input ERROR naming
    both publishers, not OK."""
    from ked_twin.nodes.comparator_node import TWO_SOURCES, ComparatorNode

    from .test_online_bad_input import DiagProbe

    def two_sources(since: float):
        return [s for t, s in probe.seen if t > since and s.name == "ked_comparator/input"
                and s.level == DiagnosticStatus.ERROR and TWO_SOURCES in s.message]

    with ros_context():
        comp, probe = ComparatorNode(), DiagProbe()
        with spinning(comp, probe):
            first = play(small_bag, "--loop")
            second = None
            try:
                wait_for(lambda: comp.cycles_compared >= 3, 30, "the first player's cycles")
                t_one = time.monotonic()
                time.sleep(2.5)
                assert not two_sources(0.0)
                assert [s for t, s in probe.seen if t > t_one and s.name == "ked_comparator/input"]
                second = play(small_bag, "--loop")
                t_two = time.monotonic()
                wait_for(lambda: two_sources(t_two), 20, "the two-sources error")
                # a node's name can follow its endpoints in discovery: said, then named
                named = wait_for(lambda: [s for s in two_sources(t_two)
                                          if s.message.count("/ked_player") == 2], 10,
                                 "the error naming both players")
            finally:
                for p in (first, second):
                    if p is not None:
                        stop(p)
                # the players' endpoints gone before the nodes are destroyed: destroying a
                # node amid that discovery churn crashed rclpy once (a segfault in CI)
                wait_for(lambda: not any(comp.get_publishers_info_by_topic(t) for t in
                                         ("/rocker/accel", "/camshaft/tacho")), 10,
                         "the players' endpoints to go")
    msg = named[0].message
    assert f"2 {TWO_SOURCES} /rocker/accel" in msg or f"2 {TWO_SOURCES} /camshaft/tacho" in msg
    assert "_NODE_NAME_UNKNOWN_" not in "".join(s.message for s in two_sources(0.0))


def test_the_latched_report_says_when_and_which_request(small_bag):
    """Two close_loop requests over one replay: each report carries its request id (increasing,
    as the service's answer named it) and its stamp (ISO and ROS time); a subscriber joining
    later gets the newest one."""
    import datetime
    import json

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from ked_twin.nodes.comparator_node import ComparatorNode

    from .rosutil import call

    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with ros_context():
        comp, probe = ComparatorNode(), Node("report_probe")
        reports: list[dict] = []
        probe.create_subscription(String, "/comparator/close_loop",
                                  lambda m: reports.append(json.loads(m.data)), latched)
        client = probe.create_client(Trigger, "/ked_comparator/close_loop")
        with spinning(comp, probe):
            proc = play(small_bag)
            try:
                wait_for(lambda: comp.cycles_compared >= 2, 30, "the replayed cycles")
            finally:
                stop(proc)
            said = []
            for k in (1, 2):
                r = call(client, Trigger.Request())
                assert r.success, r.message
                said.append(r.message)
                wait_for(lambda k=k: len(reports) >= k, 120, f"report {k}")
            late = Node("late_probe")
            got: list[dict] = []
            late.create_subscription(String, "/comparator/close_loop",
                                     lambda m: got.append(json.loads(m.data)), latched)
            with spinning(late):
                wait_for(lambda: got, 10, "the latched report")
    ids = [rep["request_id"] for rep in reports]
    assert ids[1] > ids[0] >= 1 and all(f"request {i})" in m for i, m in zip(ids, said,
                                                                             strict=True))
    assert got[-1]["request_id"] == ids[1]
    t = [datetime.datetime.fromisoformat(rep["stamp"]["iso"]) for rep in reports]
    assert t[0].tzinfo is not None and t[0] < t[1]
    assert abs((datetime.datetime.now(datetime.UTC) - t[1]).total_seconds()) < 120
    ros = [rep["stamp"]["ros"]["sec"] + rep["stamp"]["ros"]["nanosec"] * 1e-9 for rep in reports]
    assert ros[0] < ros[1] and abs(ros[1] - time.time()) < 120  # the system clock here
    assert reports[0]["requested_by"] == "~/close_loop" and "effect" in reports[0]


@pytest.mark.parametrize("case", ["vendor_no_definition", "vendor_with_definition"])
def test_a_vendor_topic_is_skipped_and_the_rest_played(tmp_path, case):
    """A vendor's type, its definition recorded or not ('unknown'), not installed here: one
    line naming it and --topics; the sensors are replayed and compared."""
    from ked_twin.nodes.comparator_node import ComparatorNode
    from test.analysis.bad_bags import good, make

    bag = make(case, tmp_path)
    with ros_context():
        comp = ComparatorNode()
        with spinning(comp):
            proc = play(bag)
            try:
                wait_for(lambda: proc.poll() is not None, 60, "the player to finish")
                wait_for(lambda: comp.received_accel >= good().t.size, 10, "every sample")
                # the cycles are compared in the node's worker, after the samples arrived
                wait_for(lambda: comp.cycles_compared >= 2, 20, "two cycles compared")
            finally:
                err = stop(proc)
    assert proc.returncode == 0, err
    said = [ln for ln in err.splitlines() if "skipped" in ln]
    assert len(said) == 1 and "/acme/spindle_status" in said[0] and "--topics" in said[0], err
    assert comp.cycles_compared >= 2 and all(c.nrmse < 0.05 for c in comp.results)


def test_every_channel_of_a_topic_is_played_as_one_source(tmp_path):
    """A bare .mcap with two channels on /rocker/accel (`mcap merge`): every sample arrives,
    from one publisher (no two-sources error)."""
    from ked_twin.nodes.comparator_node import TWO_SOURCES, ComparatorNode
    from test.analysis.bad_bags import good, make

    from .test_online_bad_input import DiagProbe

    bag = make("bare_mcap_two_channels", tmp_path)
    assert bag.is_file()
    with ros_context():
        comp, probe = ComparatorNode(), DiagProbe()
        with spinning(comp, probe):
            proc = play(bag)
            try:
                wait_for(lambda: proc.poll() is not None, 60, "the player to finish")
                wait_for(lambda: comp.received_accel >= good().t.size, 10, "every sample")
                time.sleep(1.2)  # an input status after the replay's end
            finally:
                err = stop(proc)
    assert proc.returncode == 0, err
    assert comp.received_accel == good().t.size
    assert not [s for _, s in probe.seen if TWO_SOURCES in s.message]
    assert comp.cycles_compared >= 2
