"""--help of each node lists every parameter the node declares (its names read from a live
node, not written here) and every topic it publishes or subscribes to."""

import importlib
import subprocess
import sys

import pytest

from .rosutil import ros_context

pytestmark = pytest.mark.ros
NODES = {"sim_node": "SimNode", "param_node": "ParamNode", "comparator_node": "ComparatorNode"}


@pytest.mark.parametrize("module", NODES)
def test_help_lists_what_the_node_declares(module):
    p = subprocess.run([sys.executable, "-m", f"ked_twin.nodes.{module}", "--help"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    cls = getattr(importlib.import_module(f"ked_twin.nodes.{module}"), NODES[module])
    with ros_context():
        node = cls()
        try:
            params = sorted(n for n in node._parameters if not n.startswith("qos_overrides."))
            overrides = [n for n in node._parameters if n.startswith("qos_overrides.")]
            topics = {e.topic_name for e in (*node.publishers, *node.subscriptions)}
        finally:
            node.destroy_node()
    assert len(params) > 2
    # rclpy's QoS overrides (four a topic) are named once, with the topic's line
    assert not overrides or "qos_overrides." in p.stdout
    missing = [n for n in params if f"  {n} (" not in p.stdout]
    assert not missing, f"declared but not in --help: {missing}"
    listed = [t for t in topics - {"/rosout"}
              if f" {t} (" not in p.stdout and f" {t.lstrip('/')} (" not in p.stdout]
    assert not listed, f"topics not in --help: {listed}"
    assert "range [" in p.stdout or "range (" in p.stdout  # ked_params' are all (lo, hi]


@pytest.mark.parametrize("module", NODES)
def test_help_shows_an_open_bound_open(module):
    """flywheel_inertia is (0, 10] (check_runtime refuses 0), and its nominal default is the
    nominal machine's J2, not a number written again."""
    from ked_twin.model.machine import nominal
    from ked_twin.nodes._cli import describe

    table = importlib.import_module(f"ked_twin.nodes.{module}").PARAMETERS
    text = " ".join(describe(next(p for p in table if p.name == "flywheel_inertia")).split())
    assert "range (0, 10]" in text, text
    assert f"J2 ({nominal().J2:g} nominal)" in text, text
    closed = [p for p in table if p.descriptor.floating_point_range and p.check is None]
    assert all("range [" in describe(p) for p in closed)
