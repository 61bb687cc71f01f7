"""In-process ROS helpers for the node tests: an executor thread, waits without races."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor

assert os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") == "LOCALHOST"


@contextmanager
def spinning(*nodes):
    """Spin the nodes in a background executor thread; destroy them afterwards.

    The thread stops spinning by itself before the executor is shut down: shutdown() from
    another thread destroys the executor's guard condition while a callback's handler may
    still trigger it (InvalidHandle in the spin thread, seen once in CI)."""
    ex = SingleThreadedExecutor()  # what rclpy.spin uses
    for n in nodes:
        ex.add_node(n)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            ex.spin_once(timeout_sec=0.05)

    th = threading.Thread(target=spin, daemon=True)
    th.start()
    try:
        yield ex
    finally:
        stop.set()
        th.join(timeout=10.0)
        if th.is_alive():  # destroying a node the executor still spins crashes rclpy
            raise RuntimeError("the executor's thread did not stop within 10 s")
        ex.shutdown(timeout_sec=10.0)
        for n in nodes:
            n.destroy_node()


def reliable_sensors() -> list:
    """Parameter overrides for a comparator that takes the replayed sensors reliably: a
    replay's first samples are not lost while its reader is still matching the player's
    writer (best effort, the default, lost the whole of a 16 ms bag once in a loaded CI)."""
    from rclpy.parameter import Parameter

    return [Parameter(f"qos_overrides./{t}.subscription.reliability", value="reliable")
            for t in ("rocker/accel", "camshaft/tacho")]


def wait_for(pred, timeout: float, what: str = "condition"):
    """Poll pred until it is truthy (returned) or fail after timeout s."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = pred()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def call(client, request, timeout: float = 10.0, tries: int = 1):
    """The service's response to request; an idempotent request may be sent up to `tries`
    times: under load the server can answer before it has discovered the client's reply
    reader, and that answer is lost (ros2/rmw_fastrtps#390: it waits 100 ms for the reader)."""
    assert client.wait_for_service(timeout_sec=timeout), "service not available"
    for k in range(tries):
        fut = client.call_async(request)
        try:
            wait_for(fut.done, timeout, "service response")
        except AssertionError:
            client.remove_pending_request(fut)
            if k == tries - 1:
                raise
            continue
        return fut.result()


@contextmanager
def ros_context():
    rclpy.init()
    try:
        yield
    finally:
        rclpy.try_shutdown()


def node_process(cmd: list[str], log: Path) -> subprocess.Popen:
    """A node started as `ros2 run` would, its stderr to the file `log` (a pipe nobody reads
    until the end fills at 64 KB, some minutes of a comparator's log, and blocks the node),
    with Python's faulthandler on: SIGABRT (from `stopped`) dumps every thread's stack."""
    with open(log, "w") as f:
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=f, text=True,
                             env={**os.environ, "PYTHONFAULTHANDLER": "1"})
    p.log = log
    return p


def stopped(procs: list[subprocess.Popen], timeout: float = 20.0) -> list[str]:
    """SIGTERM every process of node_process(), then their logs once all have exited. One
    still running `timeout` s later is aborted and the failure shows its threads' stacks: where
    it hung, not only that it did."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + timeout
    hung = []
    for k, p in enumerate(procs):
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGABRT)
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:  # stuck below Python: no stack to show
                p.kill()
                p.wait()
            hung.append(k)
    logs = [p.log.read_text(errors="replace") for p in procs]
    assert not hung, "\n\n".join(
        f"{' '.join(map(str, procs[k].args[1:3]))} did not exit {timeout:g} s after SIGTERM; "
        f"at SIGABRT:\n{logs[k][-6000:]}" for k in hung)
    return logs
