"""SIGINT (Ctrl-C) and SIGTERM (what launch and systemd send) end every node cleanly: exit 0,
no traceback, even when the signal lands while a callback or the player's thread publishes."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]


def commands(tmp_path):
    bag = str(ROOT / "bags" / "nominal_160")
    mod = [sys.executable, "-m"]
    return {
        "param_node": [*mod, "ked_twin.nodes.param_node"],
        "sim_node": [*mod, "ked_twin.nodes.sim_node"],
        "comparator_node": [*mod, "ked_twin.nodes.comparator_node"],
        "bag_player": [*mod, "ked_twin.nodes.bag_player", bag, "--loop"],
        "recorder": [*mod, "ked_twin.nodes.recorder", str(tmp_path / "rec")],
    }


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_every_node_stops_cleanly_on_a_signal(tmp_path, sig):
    procs = {k: subprocess.Popen(v, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for k, v in commands(tmp_path).items()}
    try:
        time.sleep(6.0)  # all running, publishing to each other
        for name, p in procs.items():
            assert p.poll() is None, (name, p.communicate()[1])
            p.send_signal(sig)
        for name, p in procs.items():
            _out, err = p.communicate(timeout=15)
            assert p.returncode == 0, (name, err[-2000:])
            assert "Traceback" not in err and "terminate called" not in err, (name, err[-2000:])
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()
