"""SIGINT (Ctrl-C), twice in a row (a terminal's Ctrl-C under `ros2 launch`: the terminal's to
the process group and launch's forwarded one), and SIGTERM (launch's escalation, systemd) end
every node cleanly: exit 0, no traceback, nothing left running in its process group, even when
the signal lands while a callback, destroy_node() or the player's thread publishes."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.ros
ROOT = Path(__file__).resolve().parents[2]
INT, TERM = signal.SIGINT, signal.SIGTERM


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


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


# (signal, delay before it in s, to the whole process group?)
SEQUENCES = {
    "SIGINT": [(INT, 0.0, True)],
    "SIGTERM": [(TERM, 0.0, False)],
    "SIGINT twice at once (terminal + launch)": [(INT, 0.0, True), (INT, 0.0, False)],
    "SIGINT, again during shutdown": [(INT, 0.0, True), (INT, 0.15, False)],
    "SIGINT, then launch's SIGTERM": [(INT, 0.0, True), (TERM, 0.3, False)],
}


@pytest.mark.parametrize("sequence", list(SEQUENCES))
def test_every_node_stops_cleanly(tmp_path, sequence):
    procs = {k: subprocess.Popen(v, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                 start_new_session=True)
             for k, v in commands(tmp_path).items()}
    try:
        time.sleep(6.0)  # all running, publishing to each other
        for name, p in procs.items():
            assert p.poll() is None, (name, p.communicate()[1])
        for sig, delay, group in SEQUENCES[sequence]:
            time.sleep(delay)
            for p in procs.values():
                if p.poll() is None:
                    (os.killpg if group else os.kill)(p.pid, sig)
        for name, p in procs.items():
            _out, err = p.communicate(timeout=15)
            assert p.returncode == 0, (name, p.returncode, err[-2000:])
            assert "Traceback" not in err and "terminate called" not in err, (name, err[-2000:])
            assert not group_alive(p.pid), f"{name} left a process running"
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.communicate()
