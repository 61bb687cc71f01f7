"""A recording written in the test, replayed by bag_player (a real process) into the comparator."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import ReliabilityPolicy

from ked_twin.analysis.compare import TwinCache, compare_cycle, complete_cycles
from ked_twin.analysis.recording import read_recording
from ked_twin.nodes.comparator_node import ComparatorNode
from ked_twin.plant.bagio import write_bag
from ked_twin.plant.plant import PlantConfig, simulate

from .rosutil import reliable_sensors, ros_context, spinning, wait_for

pytestmark = pytest.mark.ros
PLAYER = [sys.executable, "-m", "ked_twin.nodes.bag_player"]


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    rec = simulate(PlantConfig(rpm=243.7, cycles=6, fs=5000.0, seed=11))
    path = tmp_path_factory.mktemp("bags") / "nominal_243"
    write_bag(rec, path, storage="mcap")
    return path


def play(bag: Path, *args: str) -> subprocess.Popen:
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    return subprocess.Popen([*PLAYER, str(bag), "--wait-for-subscribers", "10", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def offline(bag: Path, twins: TwinCache):
    rec = read_recording(bag)
    m = twins.m
    return [compare_cycle(rec.t, rec.a_t / m.R_a, t0, t1, twins(60.0 / (t1 - t0)))
            for t0, t1 in complete_cycles(rec.t, rec.tacho)]


def test_replay_gives_offline_errors(recording, capfd):
    with ros_context():
        comp = ComparatorNode(parameter_overrides=reliable_sensors())
        expected = offline(recording, TwinCache(comp.machine))
        with spinning(comp):
            proc = play(recording)
            try:
                wait_for(lambda: comp.cycles_compared >= len(expected), 60, "every cycle compared")
            finally:
                _out, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err
    got = list(comp.results)
    assert len(got) == len(expected) >= 4
    for g, e in zip(got, expected, strict=True):
        assert g.t_start == e.t_start
        assert g.nrmse == pytest.approx(e.nrmse, rel=1e-12)
        assert g.peak_error == pytest.approx(e.peak_error, rel=1e-12)
        np.testing.assert_allclose(g.residual, e.residual, rtol=1e-12, atol=1e-9)
    assert all(g.nrmse < 0.05 for g in got)  # the nominal twin explains a nominal machine
    said = re.findall(r"\[ked_comparator\]: cycle \d+: ", capfd.readouterr().err)
    assert 1 <= len(said) < len(got)  # a line a second at most, not one a cycle (10 s at 600 rpm)


def test_rate_4_drops_nothing(recording):
    """At 4x (20 kHz) every sample reaches a reliable comparator: the player's pacing skips
    none and the comparator's drain counts each. Best effort (the default) may drop some when
    the machine is saturated, as its QoS allows: that throughput is bench_nodes' to show."""
    n_accel = read_recording(recording).t.size
    with ros_context():
        comp = ComparatorNode(parameter_overrides=reliable_sensors())
        assert comp._accel_sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        with spinning(comp):
            proc = play(recording, "--rate", "4")
            try:
                wait_for(lambda: proc.poll() is not None, 60, "the player to finish")
                # under load the comparator drains its queue seconds after the player ends
                wait_for(lambda: comp.received_accel >= n_accel, 30,
                         f"every sample to arrive ({n_accel})")
            finally:
                if proc.poll() is None:
                    proc.kill()
        assert comp.received_accel == n_accel
        assert comp.bad_messages == 0


def test_player_refuses_missing_bag(tmp_path):
    proc = play(tmp_path / "nothing_here")
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "no such bag" in err and "Traceback" not in err


def test_close_loop_service_on_live_cycles(tmp_path):
    """~/close_loop (std_srvs/Trigger, what `ros2 service call` sends) over replayed cycles."""
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from ked_twin.model.effects import Effect
    from ked_twin.model.machine import load_machine

    from .rosutil import call

    rec = simulate(PlantConfig(rpm=302.7, cycles=10, fs=2500.0, seed=2),
                   Effect("process_load", {"torque": 1.8, "from_deg": 215.0, "to_deg": 262.0}))
    bag = tmp_path / "load"
    write_bag(rec, bag)
    out = tmp_path / "augmented.yaml"
    with ros_context():
        comp = ComparatorNode(parameter_overrides=[
            Parameter("augmented_config_path", value=str(out))])
        probe = Node("probe")
        client = probe.create_client(Trigger, "/ked_comparator/close_loop")
        with spinning(comp, probe):
            early = call(client, Trigger.Request())
            assert not early.success and "at least 2" in early.message
            proc = play(bag)
            try:
                wait_for(lambda: comp.cycles_compared >= 9, 60, "the replayed cycles")
            finally:
                proc.communicate(timeout=30)
            r = call(client, Trigger.Request())
            assert r.success, r.message
            wait_for(lambda: comp.last_report is not None, 120, "the close_loop report")
    rep = comp.last_report
    assert rep["effect"]["name"] == "process_load"
    assert rep["error_after"]["nrmse"] < 0.5 * rep["error_before"]["nrmse"]
    assert load_machine(out).extra["effects"][0]["name"] == "process_load"


@pytest.mark.parametrize("case", ["missing", "empty_dir", "random_bytes", "random_bytes_sqlite",
                                  "no_storage", "no_storage_sqlite", "truncated_10",
                                  "truncated_50", "truncated_90", "truncated_50_sqlite"])
def test_player_refuses_broken_bags(tmp_path, case):
    """At open: one line and exit 2; a file that breaks mid-way: one logged line, exit 2."""
    from test.analysis.bad_bags import make

    proc = play(make(case, tmp_path))
    _out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2, err
    said = [ln for ln in err.splitlines() if "bag_player:" in ln or "[ERROR]" in ln]
    assert len(said) == 1, err
    assert "Traceback" not in err


@pytest.mark.parametrize("msgtype", ["antigravity/msg/Fly", "os/path/join", "../../etc/msg/X",
                                     "sensor_msgs/msg/NoSuchThing"])
def test_recording_cannot_name_arbitrary_modules(msgtype):
    from ked_twin.nodes.bag_player import BagError, message_class

    with pytest.raises(BagError):
        message_class(msgtype)
    assert message_class("sensor_msgs/msg/Imu").__name__ == "Imu"


def test_comparator_restarted_mid_stream_resyncs(tmp_path):
    """Kill the comparator after a few cycles, start a new one: it picks up at a pulse and its
    cycles are the offline comparison's. The player loops, so no timing depends on the bag's
    length (a loop restart is itself a jump back the comparator resyncs on)."""
    rec = simulate(PlantConfig(rpm=283.0, cycles=12, fs=2500.0, seed=12))
    bag = tmp_path / "long"
    write_bag(rec, bag)
    with ros_context():
        first = ComparatorNode()
        expected = {round(c.t_start, 6): c for c in offline(bag, TwinCache(first.machine))}
        proc = play(bag, "--loop")
        try:
            with spinning(first):
                wait_for(lambda: first.cycles_compared >= 3, 60, "three cycles before the kill")
            second = ComparatorNode()
            with spinning(second):
                wait_for(lambda: second.cycles_compared >= 3, 60, "cycles after the restart")
        finally:
            proc.kill()
            proc.communicate(timeout=10)
    for g in list(second.results):
        e = expected[round(g.t_start, 6)]  # every cycle starts at a recorded pulse
        assert g.nrmse == pytest.approx(e.nrmse, rel=1e-9)


def test_a_topic_of_large_messages_keeps_fewer_of_them(tmp_path):
    """The player's publishers keep 10000 samples for late reliable readers, but of 1 MB
    images that would hold 10 GB: a topic's depth is sized from its messages (64 MiB in
    all), the sensors' stays 10000."""
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.stores.ros2_jazzy import builtin_interfaces__msg__Time as Time
    from rosbags.typesys.stores.ros2_jazzy import sensor_msgs__msg__Image as Image
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Header as Header

    from ked_twin.nodes.bag_player import PlayerNode

    from ..analysis.bad_bags import write_field

    ts = get_typestore(Stores.ROS2_JAZZY)
    img = Image(header=Header(stamp=Time(sec=0, nanosec=0), frame_id="cam"), height=1000,
                width=1000, encoding="mono8", is_bigendian=0, step=1000,
                data=np.zeros(1_000_000, dtype=np.uint8))
    raw = bytes(ts.serialize_cdr(img, "sensor_msgs/msg/Image"))
    rec = simulate(PlantConfig(rpm=243.7, cycles=6, fs=2000.0, seed=11))
    bag = write_field(rec, tmp_path / "bag",
                      extra=(("/camera/image", "sensor_msgs/msg/Image", None, raw),))
    with ros_context():
        node = PlayerNode(str(bag), rate=1000.0, exit_when_done=False)
        try:
            depth = {p.topic_name: p.qos_profile.depth for p in set(node.pubs.values())}
        finally:
            node.destroy_node()
    assert depth["/camera/image"] == (64 << 20) // len(raw), depth
    assert depth["/rocker/accel"] == 10000 and depth["/camshaft/tacho"] == 10000, depth
