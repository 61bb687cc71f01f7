"""What the player's history sizing (bag_player.message_sizes: each topic's first message) costs
at start in a large bag whose one topic's first message lies at its end, against reading the
whole bag once (one run; mcap and sqlite3).

    .venv/bin/python bench/bench_player_start.py [--mb 200]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ked_twin.nodes.bag_player import message_sizes


def _write(path: Path, plugin: StoragePlugin, mb: int) -> None:
    """mb 100 kB images on /camera/image, then one small message on /late at the end."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    String = ts.types["std_msgs/msg/String"]
    big = ts.serialize_cdr(String(data="x" * 100_000), String.__msgtype__)
    small = ts.serialize_cdr(String(data="late"), String.__msgtype__)
    with Writer(path, version=9, storage_plugin=plugin) as w:
        a = w.add_connection("/camera/image", String.__msgtype__, typestore=ts)
        b = w.add_connection("/late", String.__msgtype__, typestore=ts)
        n = mb * 10
        for i in range(n):
            w.write(a, i * 10_000_000, big)
        w.write(b, n * 10_000_000, small)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=int, default=200, help="size of the image topic (MB)")
    args = ap.parse_args()
    for plugin in (StoragePlugin.MCAP, StoragePlugin.SQLITE3):
        with tempfile.TemporaryDirectory() as tmp:
            bag = Path(tmp) / "bag"
            _write(bag, plugin, args.mb)
            with Reader(bag) as r:
                t0 = time.perf_counter()
                sizes = message_sizes(r, list(r.connections))
                t_sizes = time.perf_counter() - t0
                t0 = time.perf_counter()
                n = sum(1 for _ in r.messages())
                t_all = time.perf_counter() - t0
            print(f"{plugin.name.lower():8s} {args.mb} MB, {n} messages: first messages "
                  f"{t_sizes:.3f} s ({sizes}), the whole bag read once {t_all:.3f} s: "
                  f"{t_sizes / t_all:.2f}x of a full read", flush=True)


if __name__ == "__main__":
    main()
