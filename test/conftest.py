"""Every test process keeps DDS on loopback, on a domain of its own."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 100))


def pytest_report_header(config):
    """The seed the identification cases draw from (test/analysis/test_close_loop.py)."""
    return f"identification cases drawn from KED_TWIN_SEED={os.environ.get('KED_TWIN_SEED', '2')}"
