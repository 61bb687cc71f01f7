"""/tf_static: the frames the twin's messages name (rocker_accel, camshaft), published by the sim
when tf2_msgs is installed (it has no PyPI wheel); without it the sim starts as before."""

import sys

import pytest
from builtin_interfaces.msg import Time

from ked_twin.nodes import messages as msgs
from ked_twin.nodes.sim_node import SimNode

from .rosutil import ros_context

pytestmark = pytest.mark.ros


def test_the_frames_are_those_the_messages_name():
    tfs = msgs.static_frames(0.17, Time(sec=5))
    named = {msgs.imu(0.0, 0.0).header.frame_id, msgs.time_reference(0.0).header.frame_id}
    assert {t.child_frame_id for t in tfs} == named == {"rocker_accel", "camshaft"}
    assert all(t.header.frame_id == msgs.TF_PARENT and t.header.stamp.sec == 5 for t in tfs)
    accel = next(t for t in tfs if t.child_frame_id == "rocker_accel")
    assert accel.transform.translation.x == 0.17 and accel.transform.rotation.w == 1.0


def test_without_tf2_msgs_the_sim_starts_and_publishes_no_tf_static(monkeypatch):
    monkeypatch.setitem(sys.modules, "tf2_msgs", None)  # import tf2_msgs: ImportError
    monkeypatch.setitem(sys.modules, "tf2_msgs.msg", None)
    with ros_context():
        sim = SimNode()
        try:
            assert sim.pub_tf is None
            assert "/tf_static" not in {p.topic_name for p in sim.publishers}
            assert "/twin/rocker/accel" in {p.topic_name for p in sim.publishers}
        finally:
            sim.destroy_node()


def test_with_tf2_msgs_a_late_subscriber_gets_the_frames():
    pytest.importorskip("tf2_msgs.msg", reason="tf2_msgs has no PyPI wheel")
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from tf2_msgs.msg import TFMessage

    from .rosutil import spinning, wait_for

    with ros_context():
        sim = SimNode()
        late, got = Node("tf_probe"), []
        qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         reliability=ReliabilityPolicy.RELIABLE)
        late.create_subscription(TFMessage, "/tf_static", got.append, qos)
        with spinning(sim, late):
            wait_for(lambda: got, 10, "/tf_static")
    assert {t.child_frame_id for t in got[0].transforms} == {"rocker_accel", "camshaft"}
