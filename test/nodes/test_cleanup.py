"""A node's clean-up after the stop is bounded in time: a DDS teardown that deadlocks (a
param_node once sat in rclpy's destroy_node 20 s after SIGTERM) must not keep the process, with
the GIL free (the process says so and exits with the node's code) or held (faulthandler dumps
the stacks and exits 1)."""

import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.ros

HEAD = "import sys, time, ctypes\nfrom ked_twin.nodes._cli import bounded_cleanup\n"


def run(body: str) -> tuple[int, str, float]:
    t0 = time.monotonic()
    p = subprocess.run([sys.executable, "-c", HEAD + body], capture_output=True, text=True,
                       timeout=60)
    return p.returncode, p.stderr, time.monotonic() - t0


def test_a_hung_cleanup_exits_with_the_nodes_code_and_says_why():
    rc, err, dt = run("with bounded_cleanup('ked_x', 0, 0.5):\n    time.sleep(60)\n")
    assert rc == 0 and "ked_x: the middleware's clean-up did not end within 0.5 s" in err, err
    assert dt < 20, dt
    rc, err, _ = run("with bounded_cleanup('ked_x', 3, 0.5):\n    time.sleep(60)\n")
    assert rc == 3, err


def test_a_cleanup_hung_with_the_gil_held_still_ends_with_its_stacks():
    # ctypes.PyDLL keeps the GIL through the call, as a native teardown may
    rc, err, dt = run("with bounded_cleanup('ked_x', 0, 0.5):\n"
                      "    ctypes.PyDLL(None).sleep(60)\n")
    assert rc == 1 and "most recent call first" in err and "<string>" in err, err
    assert dt < 30, dt


def test_a_cleanup_that_ends_in_time_leaves_nothing_behind():
    rc, err, _ = run("with bounded_cleanup('ked_x', 3, 0.5):\n    pass\n"
                     "time.sleep(7)\nprint('after', file=sys.stderr)\n")
    assert rc == 0 and err.strip() == "after", err
