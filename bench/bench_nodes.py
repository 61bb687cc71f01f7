"""Benchmark: sim_node's real-time factor and publish jitter; the comparator's sustained input rate.

Everything on loopback DDS (scripts/env.sh), measured in this one run:
- sim_node (its own process) at 2 kHz: a subscriber here measures arrival time minus stamp
  (jitter) and the sample rate; the node's diagnostics give its compute real-time factor;
  /proc gives its CPU seconds per wall second (the share of one core it takes);
- comparator_node (here, single-threaded executor) fed by a publisher process sending
  pre-serialized Imu messages at multiples of 5 kHz: the largest multiple with nothing dropped.
Run: .venv/bin/python bench/bench_nodes.py
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST", "source scripts/env.sh"

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from sensor_msgs.msg import Imu  # noqa: E402

from ked_twin.nodes.comparator_node import ComparatorNode  # noqa: E402
from ked_twin.nodes.messages import from_time, sensor_qos  # noqa: E402

PUBLISHER = r"""
import sys, time, rclpy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from ked_twin.nodes.messages import imu
rate, seconds = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
n = rclpy.create_node("bench_pub")
pub = n.create_publisher(Imu, "/rocker/accel", 1000)
t_end = time.time() + 20
while pub.get_subscription_count() == 0 and time.time() < t_end:
    time.sleep(0.05)
time.sleep(0.5)
count = int(rate * seconds)
msgs = [serialize_message(imu(1000.0 + k / rate, 1.0)) for k in range(count)]
t0 = time.perf_counter()
for k, raw in enumerate(msgs):
    due = t0 + k / rate
    while time.perf_counter() < due:
        pass
    pub.publish(raw)
print(count, time.perf_counter() - t0, flush=True)
time.sleep(1.0)
"""


def spin(node):
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    th = threading.Thread(target=ex.spin, daemon=True)
    th.start()
    return ex


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def bench_sim(seconds: float = 8.0) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "ked_twin.nodes.sim_node"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = rclpy.create_node("bench_sim_probe")
    late: list[float] = []
    rtf: list[float] = []
    node.create_subscription(Imu, "/twin/rocker/accel",
                             lambda m: late.append(time.time() - from_time(m.header.stamp)),
                             sensor_qos())

    def on_diag(m):
        for st in m.status:
            if st.name == "ked_sim":
                rtf.extend(float(kv.value) for kv in st.values
                           if kv.key == "compute_real_time_factor")

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = spin(node)
    try:
        t0 = time.time()
        while not late and time.time() - t0 < 30:
            time.sleep(0.05)
        time.sleep(2.0)  # past the start-up (branch search, first chunks)
        late.clear()
        c0, w0 = cpu_seconds(proc.pid), time.monotonic()
        time.sleep(seconds)
        cpu = (cpu_seconds(proc.pid) - c0) / (time.monotonic() - w0)
        n = len(late)
        lat = np.array(late[:n]) * 1e3
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        ex.shutdown()
        node.destroy_node()
    j = lat - lat.min()
    print(f"sim_node at 2 kHz: {n / seconds:.0f} samples/s received; stamp-to-arrival latency "
          f"median {np.median(lat):.2f} ms; jitter (latency - its minimum) median "
          f"{np.median(j):.2f} ms, p99 {np.percentile(j, 99):.2f} ms, max {j.max():.2f} ms; "
          f"compute real-time factor {np.median(rtf) if rtf else float('nan'):.0f}x; "
          f"CPU {100 * cpu:.0f} % of one core")


def bench_comparator(seconds: float = 2.0) -> None:
    results = []
    for mult in (1, 2, 4, 6, 8, 12):
        rate = 5000.0 * mult
        comp = ComparatorNode()
        ex = spin(comp)
        p = subprocess.run([sys.executable, "-c", PUBLISHER, str(rate), str(seconds)],
                           capture_output=True, text=True, timeout=120)
        sent, wall = p.stdout.split()
        sent, wall = int(sent), float(wall)
        time.sleep(0.5)
        got = comp.received_accel
        ex.shutdown()
        comp.destroy_node()
        achieved = sent / wall
        results.append((mult, achieved, sent, got))
        print(f"  comparator fed at {mult:2d} x 5 kHz (publisher achieved {achieved / 5000:.1f} "
              f"x): received {got} of {sent}, dropped {sent - got}")
        if got < sent:
            break
    clean = [r for r in results if r[3] >= r[2]]
    best = max((r[1] for r in clean), default=0.0)
    print(f"comparator sustained input rate with nothing dropped: {best / 5000:.1f} x 5 kHz")


def main() -> None:
    rclpy.init()
    try:
        bench_sim()
        if "--sim-only" not in sys.argv:
            bench_comparator()
    finally:
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
