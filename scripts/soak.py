"""Soak: sim + player (looping a recording) + comparator at real time, for a long while.

    .venv/bin/python scripts/soak.py [--minutes 30] [--bag DIR]   (after: source scripts/env.sh)

Prints once a minute: each process's RSS, the comparator's NRMSE that minute (drift), the sim's
tachometer phase against the wall clock (drift), and counts of cycles compared. Not a CI test.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST", "source scripts/env.sh"

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import TimeReference  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from ked_twin.nodes.messages import from_time, read_labelled_array  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _interrupt(*_args) -> None:
    raise KeyboardInterrupt


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--bag", default=str(ROOT / "bags/nominal_160"))
    a = ap.parse_args()
    py = sys.executable
    # SIGTERM (a CI timeout, kill) ends the soak like Ctrl-C: the nodes it started are stopped
    signal.signal(signal.SIGTERM, _interrupt)
    procs = {
        "params": subprocess.Popen([py, "-m", "ked_twin.nodes.param_node"],
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        "sim": subprocess.Popen([py, "-m", "ked_twin.nodes.sim_node"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
        "comparator": subprocess.Popen([py, "-m", "ked_twin.nodes.comparator_node"],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
    }
    time.sleep(3.0)
    procs["player"] = subprocess.Popen([py, "-m", "ked_twin.nodes.bag_player", a.bag, "--loop",
                                        "--wait-for-subscribers", "20"],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # the signals are ours
    node = rclpy.create_node("soak_probe")
    errs: list[float] = []
    phase: list[float] = []
    lock = threading.Lock()

    def on_err(m):
        with lock:
            errs.append(float(read_labelled_array(m)["nrmse"][0]))

    def on_tacho(m):
        with lock:
            phase.append(time.time() - from_time(m.time_ref))

    inputs: list[tuple[str, dict[str, str]]] = []  # the comparator's input statuses

    def on_diag(m):
        levels = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
        with lock:
            inputs.extend((levels.get(ord(s.level), "?"), {kv.key: kv.value for kv in s.values})
                          for s in m.status if s.name == "ked_comparator/input")

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 100)
    node.create_subscription(Float64MultiArray, "/comparator/cycle_error", on_err, 100)
    node.create_subscription(TimeReference, "/twin/camshaft/tacho", on_tacho, 100)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    spin = threading.Thread(target=ex.spin, daemon=True)
    spin.start()
    t0 = time.time()
    first: dict[str, float] = {}
    total = 0
    print(f"soak for {a.minutes:g} min on ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}", flush=True)
    try:
        for minute in range(1, int(a.minutes) + 1):
            time.sleep(max(0.0, t0 + 60 * minute - time.time()))
            rss = {k: rss_mb(p.pid) for k, p in procs.items() if p.poll() is None}
            if minute == 1:
                first = dict(rss)
            with lock:
                e, ph, ins = list(errs), list(phase), list(inputs)
                errs.clear()
                phase.clear()
                inputs.clear()
            levels = sorted({lv for lv, _ in ins})
            last = ins[-1][1] if ins else {}
            refused = {k: v for k, v in last.items() if k not in (
                "accel_received", "tacho_received", "cycles_compared", "sample_rate_hz")
                and not k.startswith("last ") and v != "0"}
            total += len(e)
            growth = {k: 100 * (rss[k] / first[k] - 1) for k in rss if k in first}
            dead = [k for k, p in procs.items() if p.poll() is not None]
            print(f"min {minute:3d}: RSS MB " + ", ".join(f"{k} {v:.0f} ({growth[k]:+.1f} %)"
                                                         for k, v in rss.items())
                  + f" | cycles compared {len(e)} (total {total}), nrmse mean "
                  f"{np.mean(e) if e else float('nan'):.4f} | sim tacho lag "
                  f"{1e3 * np.mean(ph) if ph else float('nan'):.2f} ms | input "
                  f"{'/'.join(levels) or 'no status'}, accel received "
                  f"{last.get('accel_received', '?')}, refused or skipped: {refused or 'none'}"
                  + (f" | DEAD: {dead}" if dead else ""), flush=True)
    except KeyboardInterrupt:
        print("soak stopped early", flush=True)
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second signal must not cut this short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        for p in procs.values():
            p.terminate()
        for k, p in procs.items():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                print(f"{k} did not stop within 10 s of SIGTERM: killed", flush=True)
                p.kill()
                p.wait()
        ex.shutdown(timeout_sec=2.0)
        spin.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
