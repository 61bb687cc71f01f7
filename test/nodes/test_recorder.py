"""The recorder writes the running twin's topics into an mcap bag that rosbags reads back."""

import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from ked_twin.nodes.recorder import DEFAULT_TOPICS, RecorderNode
from ked_twin.nodes.sim_node import SimNode

from .rosutil import ros_context, spinning, wait_for

pytestmark = pytest.mark.ros


def test_records_the_twin(tmp_path):
    out = tmp_path / "twin_run"
    with ros_context():
        sim, rec = SimNode(), RecorderNode(str(out), DEFAULT_TOPICS)
        with spinning(sim, rec):
            wait_for(lambda: sim.cycles_published >= 2 and rec.count > 2000, 30,
                     "two simulated cycles recorded")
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
