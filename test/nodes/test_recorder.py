"""The recorder writes the running twin's topics into an mcap bag that rosbags reads back."""

import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
from rclpy.node import Node
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import Imu

from ked_twin.nodes.messages import sensor_qos
from ked_twin.nodes.recorder import DEFAULT_TOPICS, RecorderNode
from ked_twin.nodes.sim_node import SimNode

from .rosutil import ros_context, spinning, wait_for

pytestmark = pytest.mark.ros


def test_records_the_twin(tmp_path):
    out = tmp_path / "twin_run"
    with ros_context():
        sim, rec = SimNode(), RecorderNode(str(out), DEFAULT_TOPICS)
        with spinning(sim, rec):
            # the recorder's own counts: a cycle the sim has published can still be in flight
            wait_for(lambda: rec.counts.get("/twin/cycle", 0) >= 2
                     and rec.counts.get("/twin/rocker/accel", 0) > 1000, 30,
                     "two simulated cycles and 1000 accelerometer samples recorded")
    with AnyReader([out], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        counts = {c.topic: c.msgcount for c in r.connections}
        accel = next(c for c in r.connections if c.topic == "/twin/rocker/accel")
        msg = next(r.deserialize(raw, accel.msgtype)
                   for _, _, raw in r.messages(connections=[accel]))
    assert counts["/twin/rocker/accel"] > 1000 and counts["/twin/cycle"] >= 2
    assert counts["/twin/camshaft/tacho"] >= 2
    assert msg.orientation_covariance[0] == -1.0  # the accelerometer convention of INTERFACE.md
    assert "ros_distro: jazzy" in (out / "metadata.yaml").read_text()


def test_refuses_an_existing_directory(tmp_path):
    with ros_context(), pytest.raises(SystemExit):
        RecorderNode(str(tmp_path), DEFAULT_TOPICS)


def first_stamp(bag) -> float:
    """The header stamp (s) of the bag's first accelerometer message."""
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        for c, _t, raw in r.messages():
            st = r.deserialize(raw, c.msgtype).header.stamp
            return st.sec + st.nanosec * 1e-9
    return float("inf")  # nothing recorded in its 2 s


READY = re.compile(r"\[(\d+\.\d+)\] \[ked_recorder\]: recording")


def test_records_from_its_first_second(tmp_path):
    """A recorder started while the sim runs has the sim's samples from its first second on,
    every time: from 0.6 s after its subscriptions exist (the twin's nodes announce their
    participant every 0.25 s; with Fast DDS's 3 s, one start in four saw nothing for 1-3 s)."""
    env = dict(os.environ)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    sim = subprocess.Popen([sys.executable, "-m", "ked_twin.nodes.sim_node"], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    lags = []
    try:
        with ros_context():  # the sim publishing
            probe = Node("probe")
            got = []
            probe.create_subscription(Imu, "/twin/rocker/accel", got.append, sensor_qos())
            with spinning(probe):
                wait_for(lambda: got, 60, "the sim's samples")
        for i in range(8):
            out = tmp_path / f"run{i}"
            rec = subprocess.Popen([sys.executable, "-m", "ked_twin.nodes.recorder", str(out),
                                    "--topics", "twin/rocker/accel=sensor_msgs/msg/Imu"],
                                   env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                   text=True)
            # 2 s from its subscriptions, not from its start: under load the start alone
            # (imports, DDS) took 2 s once, and the recorder was stopped before it recorded
            lines: list[str] = []
            reader = threading.Thread(target=lines.extend, args=(rec.stdout,), daemon=True)
            reader.start()
            wait_for(lambda lines=lines: any(READY.search(x) for x in lines), 30,
                     "the recorder's start")
            time.sleep(2.0)
            rec.send_signal(signal.SIGINT)
            rec.wait(timeout=20)
            reader.join(timeout=5)
            log = "".join(lines)
            assert rec.returncode == 0, log
            # the log line's stamp: the recorder's subscriptions exist from then on
            ready = float(READY.search(log)[1])
            lags.append(first_stamp(out) - ready)
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=20)
    print(f"first sample after the recorder's start: {[round(x, 3) for x in lags]} s")
    assert max(lags) < 0.6, lags
