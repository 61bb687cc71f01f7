"""ked_player: replays a rosbag2 directory (mcap or sqlite3) onto its topics, on recorded timing.

The recorded CDR bytes are published as they are (no deserialize round trip). Options: --rate,
--loop, --start-offset, --topics, --remap FROM:=TO, --clock (publish /clock from the recording),
--wait-for-subscribers S, --include-system-topics (/diagnostics, /parameter_events and /rosout are
left out otherwise: they would speak for the live nodes). A topic whose type is not installed here
(a vendor's) is skipped with a note; every channel of a topic is played, by one publisher.
A publishing thread keeps the timing; the executor only serves ROS. Publishers are reliable
(10000 samples kept, fewer of large messages: history_depth): at the end the player waits up
to 2 s for reliable readers to acknowledge (as `ros2 bag play --wait-for-all-acked` does),
best-effort readers take what arrives.
"""

from __future__ import annotations

import importlib
import math
import os
import re
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from ..analysis.recording import _tolerate_unknown_schemas
from . import messages as msgs
from ._cli import parser_for, run_node

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.rosbag2 import Reader


class BagError(RuntimeError):
    """A bag the player cannot replay; one line."""


_MSGTYPE = re.compile(r"^([a-z][a-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)$")


def _interface_packages() -> set[str]:
    """ROS interface packages installed here (ament index of AMENT_PREFIX_PATH and sys.prefix)."""
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    found: set[str] = set()
    for prefix in [*prefixes, sys.prefix]:
        d = Path(prefix) / "share" / "ament_index" / "resource_index" / "rosidl_interfaces"
        if d.is_dir():
            found.update(f.name for f in d.iterdir())
    return found


# what the live nodes publish about themselves: a recording's copy replayed would speak for them
# (old OKs under a live status name, parameter changes in the owner's name)
ACK_WAIT_S = 2.0  # s, at most, for reliable readers to acknowledge the last samples
SYSTEM_TOPICS = frozenset({"/diagnostics", "/parameter_events", "/rosout"})
GLOBAL_TOPICS = frozenset({"/clock", "/diagnostics", "/parameter_events", "/rosout", "/tf",
                           "/tf_static"})


def relative(topic: str) -> str:
    """A recorded topic as the player publishes it: in its own namespace (`/rocker/accel` goes to
    /line2/m7/rocker/accel under `-r __ns:=/line2/m7`), except the topics ROS keeps global."""
    return topic if topic in GLOBAL_TOPICS else topic.lstrip("/")


def message_class(msgtype: str) -> type:
    """'sensor_msgs/msg/Imu' -> the rclpy message class.

    A bag names its own types: only a well-formed name of an installed ROS interface package is
    imported, so a recording cannot make the player import (run) arbitrary modules.
    """
    m = _MSGTYPE.match(msgtype)
    if m is None or m.group(1) not in _interface_packages():
        raise BagError(f"message type {msgtype!r} is not an installed ROS message type")
    try:
        return getattr(importlib.import_module(f"{m.group(1)}.msg"), m.group(2))
    except (ImportError, AttributeError):
        raise BagError(f"message type {msgtype!r} is not available here") from None


MAX_DEPTH = 10000       # samples a publisher keeps for a reliable reader's late acks ...
KEEP_BYTES = 64 << 20   # ... holding no more than this, whatever its messages' size


def history_depth(size: int) -> int:
    """Samples kept by the publisher of a topic whose messages are `size` bytes: 0.5 s of a 20
    kHz stream (MAX_DEPTH), fewer where they are large (10000 1 MB images would hold 10 GB),
    at least 10."""
    return int(min(MAX_DEPTH, max(10, KEEP_BYTES // max(size, 1))))


def message_sizes(reader: Reader, conns: list[Connection]) -> dict[str, int]:
    """The size (bytes) of each topic's first message, its largest over its channels; a
    channel whose first message cannot be read is left out (the play meets the damage where
    it lies, and says so)."""
    out: dict[str, int] = {}
    for c in conns:
        if not c.msgcount:  # an empty channel would have the whole bag read for nothing
            continue
        try:
            for _, _, raw in reader.messages(connections=[c]):
                out[c.topic] = max(out.get(c.topic, 0), len(raw))
                break
        except Exception:  # rosbags raises several kinds on damaged storage
            continue
    return out


def open_bag(path: Path, topics: list[str] | None,
             system: bool = True) -> tuple[Reader, list[Connection]]:
    """(reader, connections to play) of a rosbag2 directory; BagError if unusable.

    system False: without SYSTEM_TOPICS, unless topics names them."""
    from rosbags.rosbag2 import Reader

    # the raw bytes are played, never deserialized: a type's definition (missing, 'unknown',
    # or its hash not the installed one's) does not matter here, only that the type is installed
    _tolerate_unknown_schemas()
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise BagError(f"{path}: cannot read bag ({first})") from None
    conns = [c for c in reader.connections if (c.topic in topics if topics else
                                                 system or c.topic not in SYSTEM_TOPICS)]
    if not conns:
        reader.close()
        raise BagError(f"{path}: none of the topics {topics} is in the bag")
    return reader, conns


class PlayerNode(Node):
    def __init__(self, bag: str, rate: float = 1.0, loop: bool = False,
                 start_offset: float = 0.0, topics: list[str] | None = None,
                 remap: dict[str, str] | None = None, clock: bool = False,
                 exit_when_done: bool = True, wait_for_subscribers: float = 0.0,
                 include_system_topics: bool = False):
        super().__init__("ked_player")
        if not rate > 0:
            raise BagError(f"--rate must be > 0, got {rate}")
        if not 0.0 <= start_offset < math.inf:  # nan too
            raise BagError(f"--start-offset must be a number of s >= 0, got {start_offset}")
        self.path = Path(bag)
        self.rate, self.loop, self.offset = rate, loop, start_offset
        self.topics = topics
        self.remap = remap or {}
        self.system = include_system_topics
        reader, conns = open_bag(self.path, topics, self.system)
        length = (reader.end_time - reader.start_time) * 1e-9
        if start_offset > length:
            reader.close()
            raise BagError(f"--start-offset {start_offset:g} s is beyond the bag "
                           f"({length:.3f} s long): nothing would be played")
        left_out = sorted({c.topic for c in reader.connections} - {c.topic for c in conns}
                          & SYSTEM_TOPICS)
        sizes = message_sizes(reader, conns)
        reader.close()
        if left_out:
            self.get_logger().info(
                f"left out {', '.join(left_out)}: recorded from other nodes, they would speak "
                f"for the live ones (--include-system-topics plays them)")
        # one publisher a topic, whatever number of channels (connections) the bag has on it:
        # every channel is played (`mcap merge` gives two), as one source
        by_topic: dict[tuple[str, str], object] = {}
        self.pubs = {}
        skipped: dict[str, str] = {}
        for c in conns:
            out = relative(self.remap.get(c.topic, c.topic))
            try:
                if (out, c.msgtype) not in by_topic:
                    by_topic[out, c.msgtype] = self.create_publisher(  # reliable
                        message_class(c.msgtype), out,
                        QoSProfile(depth=history_depth(sizes.get(c.topic, 0))))
            except BagError:
                skipped[c.topic] = c.msgtype
                continue
            self.pubs[c.id] = by_topic[out, c.msgtype]
        said = ", ".join(f"{t} ({m})" for t, m in sorted(skipped.items()))
        if not self.pubs:
            raise BagError(f"{self.path}: nothing to play: no message type installed here: {said}")
        if skipped:
            played = sorted({c.topic for c in conns if c.id in self.pubs})
            self.get_logger().warning(
                f"skipped {said}: message type not installed here; playing {', '.join(played)} "
                f"(--topics {' '.join(played)} plays just these, without this note)")
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if clock else None
        self.published = 0
        self.done = threading.Event()
        self.exit_when_done = exit_when_done
        self.exit_code = 0
        self._stop = threading.Event()
        self.wait_subs = wait_for_subscribers
        self._thread = threading.Thread(target=self._play, daemon=True)
        self._thread.start()
        if exit_when_done:
            self.create_timer(0.05, self._check_done)

    def _check_done(self) -> None:
        if self.done.is_set():
            raise SystemExit(self.exit_code)

    def _await_subscribers(self) -> None:
        """Wait (at most wait_subs s) until every topic has a subscriber: nothing sent to no one."""
        deadline = time.monotonic() + self.wait_subs
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in self.pubs.values()):
                time.sleep(0.2)  # let the subscribers' side of the match settle too
                return
            time.sleep(0.02)
        self.get_logger().warning("not every topic has a subscriber; playing anyway")

    def _await_acks(self, timeout_s: float = ACK_WAIT_S) -> None:
        """Before exiting, let reliable readers take what they have not acknowledged yet (a
        reader still matching at the start asks for the first samples again); best-effort
        readers acknowledge nothing and are not waited for."""
        deadline = time.monotonic() + timeout_s
        for p in set(self.pubs.values()):
            left = deadline - time.monotonic()
            if self._stop.is_set() or left <= 0:
                return
            p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))

    def _play(self) -> None:
        try:
            if self.wait_subs > 0:
                self._await_subscribers()
            while not self._stop.is_set():
                self._play_once()
                if not self.loop:
                    break
            self._await_acks()
        except BagError as e:
            self.get_logger().error(str(e))
            self.exit_code = 2
        except Exception as e:  # a broken storage file mid-way: say so, stop cleanly
            if not self.context.ok():
                return  # shut down (SIGINT, SIGTERM) while publishing: nothing went wrong
            self.get_logger().error(f"{self.path}: replay stopped ({str(e).splitlines()[0]})")
            self.exit_code = 2
        finally:
            self.done.set()

    def _play_once(self) -> None:
        reader, conns = open_bag(self.path, self.topics, self.system)
        try:
            first = None
            wall0 = time.monotonic()
            last_clock = -1.0
            conns = [c for c in conns if c.id in self.pubs]
            for conn, ts, raw in reader.messages(connections=conns):
                if self._stop.is_set():
                    return
                t = ts * 1e-9
                if first is None:
                    first = t + self.offset
                if t < first:
                    continue
                due = wall0 + (t - first) / self.rate
                delay = due - time.monotonic()
                if delay > 0.0005:
                    time.sleep(delay)
                if self.clock_pub is not None and t - last_clock >= 0.001:
                    self.clock_pub.publish(Clock(clock=msgs.to_time(t)))
                    last_clock = t
                self.pubs[conn.id].publish(bytes(raw))
                self.published += 1
        finally:
            reader.close()

    def destroy_node(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        super().destroy_node()


class UsageError(ValueError):
    """A command line the player cannot take; one line, exit status 2."""


def split_remaps(argv: list[str]) -> tuple[list[str], list[str]]:
    """(argv without the --remap options, their FROM:=TO values), before rclpy sees argv:
    rclpy takes any `A:=B` token for a ROS remapping and drops it. After --remap come the
    tokens holding '=' (FROM:=TO; FROM=TO also), or one token without it (an error later)."""
    rest: list[str] = []
    remaps: list[str] = []
    i = 0
    while i < len(argv):
        a = argv[i]
        if a == "--ros-args":  # ROS's own arguments, to the next -- or the end
            j = argv.index("--", i) if "--" in argv[i:] else len(argv)
            rest += argv[i:j]
            i = j
            continue
        if a.startswith("--remap="):
            remaps.append(a.split("=", 1)[1])
        elif a == "--remap":
            n = 0
            while i + 1 < len(argv) and not argv[i + 1].startswith("-") and (
                    "=" in argv[i + 1] or n == 0):
                i += 1
                n += 1
                remaps.append(argv[i])
            if n == 0:
                raise UsageError("--remap wants FROM:=TO, got nothing")
        else:
            rest.append(a)
        i += 1
    return rest, remaps


def parse_remap(items: list[str]) -> dict[str, str]:
    """{FROM: TO} of FROM:=TO (or FROM=TO) items; UsageError for one that is not two valid
    topic names."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_full_topic_name import validate_full_topic_name

    out = {}
    for it in items:
        sep = ":=" if ":=" in it else "=" if "=" in it else None
        if sep is None:
            raise UsageError(f"--remap wants FROM:=TO, got {it!r}")
        a, b = it.split(sep, 1)
        for name in (a, b):
            try:
                # as it resolves: relative names in a namespace, ~ in the node's
                validate_full_topic_name("/" + name.removeprefix("~").lstrip("/")
                                         if not name.startswith("/") else name)
            except InvalidTopicNameException as e:
                why = str(e).splitlines()[0].rstrip(":")
                raise UsageError(f"--remap {it!r}: {name!r} is not a topic name ({why})") \
                    from None
        out[a] = b
    return out


def main(args: list[str] | None = None) -> None:
    parser = parser_for("bag_player", "ked_player: replay a rosbag2 recording onto its topics.")
    parser.add_argument("bag", help="rosbag2 directory (mcap or sqlite3)")
    parser.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    parser.add_argument("--loop", action="store_true", help="play again from the start")
    parser.add_argument("--start-offset", type=float, default=0.0, help="s into the bag")
    parser.add_argument("--topics", nargs="+", help="only these topics")
    parser.add_argument("--remap", nargs="+", default=[], metavar="FROM:=TO",
                        help="topic renames (FROM=TO also)")
    parser.add_argument("--clock", action="store_true", help="publish /clock")
    parser.add_argument("--include-system-topics", action="store_true",
                        help="also play /diagnostics, /parameter_events, /rosout (left out: "
                             "they would speak for the live nodes)")
    parser.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                        help="wait up to S s for a subscriber on every topic before playing")

    argv = list(sys.argv if args is None else args)
    try:
        argv, remaps = split_remaps(argv)
        remap = parse_remap(remaps)
    except UsageError as e:
        print(f"bag_player: {e}", file=sys.stderr)
        sys.exit(2)

    def make(ns):
        try:
            return PlayerNode(ns.bag, ns.rate, ns.loop, ns.start_offset, ns.topics,
                              remap, ns.clock,
                              wait_for_subscribers=ns.wait_for_subscribers,
                              include_system_topics=ns.include_system_topics)
        except BagError as e:
            print(f"bag_player: {e}", file=sys.stderr)
            raise SystemExit(2) from None

    sys.exit(run_node(make, parser, argv))


if __name__ == "__main__":
    main()
