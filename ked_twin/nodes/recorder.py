"""recorder: writes the twin's topics (or any others) into an mcap rosbag2, for Foxglove or
PlotJuggler. Raw CDR bytes in, raw bytes out: nothing is deserialized."""

from __future__ import annotations

import sys
from pathlib import Path

from rclpy.node import Node

from ..plant.bagio import stamp_distro
from ._cli import parser_for, run_node
from .bag_player import message_class
from .messages import sensor_qos

DEFAULT_TOPICS = {  # relative: the twin's in the recorder's namespace
    "twin/rocker/accel": "sensor_msgs/msg/Imu",
    "twin/joint_states": "sensor_msgs/msg/JointState",
    "twin/camshaft/tacho": "sensor_msgs/msg/TimeReference",
    "twin/cycle": "std_msgs/msg/Float64MultiArray",
    "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
}


class RecorderNode(Node):
    def __init__(self, out: str, topics: dict[str, str], storage: str = "mcap"):
        super().__init__("ked_recorder")
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        path = Path(out)
        if path.exists():
            raise SystemExit(f"recorder: {path} exists already; name a new directory")
        ts = get_typestore(Stores.ROS2_JAZZY)
        plugin = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}[storage]
        self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self._closed = False
        self.count = 0
        self.counts: dict[str, int] = {}  # per topic, as written
        for topic, typ in topics.items():
            conn = self.writer.add_connection(self.resolve_topic_name(topic), typ, typestore=ts)
            # best effort matches reliable and best-effort publishers alike (the twin's
            # accelerometer is best effort, as a real sensor's is)
            self.create_subscription(message_class(typ), topic,
                                     lambda raw, c=conn: self._write(c, raw),
                                     sensor_qos(1000), raw=True)
        self.get_logger().info(f"recording {len(topics)} topics into {path}")

    def _write(self, conn, raw: bytes) -> None:
        self.writer.write(conn, self.get_clock().now().nanoseconds, raw)
        self.count += 1
        self.counts[conn.topic] = self.counts.get(conn.topic, 0) + 1

    def finish(self) -> None:
        """Close the bag (once): run_node calls this before the middleware's clean-up, which
        it bounds in time (_cli.bounded_cleanup)."""
        if not self._closed:
            self._closed = True
            self.writer.close()
            stamp_distro(self.writer.path)

    def destroy_node(self) -> None:
        self.finish()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    parser = parser_for("recorder", "Record the twin's topics into a new mcap rosbag2.")
    parser.add_argument("out", help="new bag directory")
    parser.add_argument("--topics", nargs="+", help="TOPIC=TYPE pairs (default: the twin's)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")

    def make(ns):
        topics = dict(t.split("=", 1) for t in ns.topics) if ns.topics else DEFAULT_TOPICS
        return RecorderNode(ns.out, topics, ns.storage)

    sys.exit(run_node(make, parser, args))


if __name__ == "__main__":
    main()
