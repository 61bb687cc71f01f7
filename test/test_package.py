"""The package as a ROS user builds it: colcon into a temp dir, the layout ros2 run relies on."""

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ("sim_node", "param_node", "comparator_node", "bag_player", "recorder",
               "close_loop")


@pytest.fixture(scope="module")
def install(tmp_path_factory):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon-common-extensions is in requirements-dev.txt"
    base = tmp_path_factory.mktemp("colcon")
    p = subprocess.run([colcon, "--log-base", str(base / "log"), "build", "--paths", str(ROOT),
                        "--build-base", str(base / "build"), "--install-base",
                        str(base / "install")], cwd=base, capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    return base / "install" / "ked_twin"


def test_layout(install):
    assert (install / "share/ament_index/resource_index/packages/ked_twin").is_file()
    assert (install / "share/ked_twin/package.xml").is_file()
    assert (install / "share/ked_twin/config/machine.yaml").is_file()
    params = yaml.safe_load((install / "share/ked_twin/config/params.yaml").read_text())
    assert "ros__parameters" in params["ked_sim"]
    assert (install / "share/ked_twin/launch/ked_twin.launch.py").is_file()
    for exe in EXECUTABLES:
        assert os.access(install / "lib/ked_twin" / exe, os.X_OK), exe


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_executable_answers_help(install, exe):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    py = sorted((install / "lib").glob("python3*/site-packages"))
    env["PYTHONPATH"] = str(py[0]) if py else ""
    p = subprocess.run([str(install / "lib/ked_twin" / exe), "--help"], capture_output=True,
                       text=True, timeout=60, env=env, cwd=install)
    assert p.returncode == 0, p.stderr
    assert "usage:" in p.stdout


def test_package_xml_declares_runtime_deps():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    deps = {e.text for e in root.iter("exec_depend")}
    assert {"rclpy", "std_msgs", "sensor_msgs", "diagnostic_msgs", "rosgraph_msgs",
            "python3-numpy", "python3-scipy", "python3-rosbags-pip"} <= deps
    assert root.find("export/build_type").text == "ament_python"


@pytest.mark.parametrize("exe", EXECUTABLES)
def test_venv_bin_has_every_executable(exe):
    """INTERFACE.md: after the README's set-up, each executable runs as .venv/bin/<name>."""
    path = Path(sys.executable).parent / exe
    assert path.exists(), f"{path} missing: scripts/setup.sh links lib/ked_twin into bin"
    p = subprocess.run([str(path), "--help"], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "usage:" in p.stdout


def test_colcon_takes_it_for_a_ros_package():
    """colcon silently builds a package.xml it cannot parse (an invalid e-mail is enough) as
    plain Python, and `ros2 run` then cannot find it: parse it as colcon does, warnings fatal."""
    import warnings

    from catkin_pkg.package import parse_package

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pkg = parse_package(str(ROOT / "package.xml"))
    assert pkg.name == "ked_twin"
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    p = subprocess.run([colcon, "list", "--paths", str(ROOT)], capture_output=True, text=True,
                       timeout=60)
    assert "(ros.ament_python)" in p.stdout, p.stdout + p.stderr
