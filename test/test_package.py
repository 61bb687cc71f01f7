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
    assert "ros__parameters" in params["/**/ked_sim"]  # any namespace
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


def _sourced_env(install: Path) -> dict[str, str]:
    """The environment after `source install/setup.bash`, as a ROS user has it."""
    setup = install.parent / "setup.bash"
    p = subprocess.run(["bash", "-c", f"source {setup} && env -0"], capture_output=True,
                       timeout=60, env={k: v for k, v in os.environ.items()
                                        if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")})
    assert p.returncode == 0, p.stderr
    return dict(kv.split("=", 1) for kv in p.stdout.decode().split("\0") if "=" in kv)


def test_ros2_run_finds_every_executable_through_the_ament_index(install):
    """What `ros2 run ked_twin EXE` does: the package's prefix from the ament index of the
    sourced install, then lib/ked_twin/EXE; one started from there answers on ROS."""
    env = _sourced_env(install)
    code = ("from ament_index_python.packages import get_package_prefix; "
            "print(get_package_prefix('ked_twin'))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=60)
    assert p.returncode == 0, p.stderr
    prefix = Path(p.stdout.strip())
    assert prefix == install
    for exe in EXECUTABLES:
        assert os.access(prefix / "lib/ked_twin" / exe, os.X_OK), exe
    proc = subprocess.Popen([str(prefix / "lib/ked_twin/param_node")], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        import rclpy
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        rclpy.init()
        try:
            node = rclpy.create_node("ament_probe")
            cli = node.create_client(GetParameters, "/ked_params/get_parameters")
            assert cli.wait_for_service(timeout_sec=30), "the installed param_node answers"
            fut = cli.call_async(GetParameters.Request(names=["camshaft_speed_rpm"]))
            rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
            assert parameter_value_to_python(fut.result().values[0]) == 160.0
        finally:
            rclpy.try_shutdown()
    finally:
        proc.terminate()
        _out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err


def test_bags_are_installed(install):
    for d in (ROOT / "bags").iterdir():
        if (d / "metadata.yaml").is_file():
            for f in d.iterdir():
                assert (install / "share/ked_twin/bags" / d.name / f.name).is_file(), f


def _stub_launch(monkeypatch, share: Path):
    """Minimal stand-ins of launch, launch_ros and the ament index (no launch on PyPI): they
    record what the launch file builds. Anything else the file imports fails the test."""
    import types

    def record(kind):
        class Action:
            def __init__(self, *args, **kwargs):
                self.kind, self.args, self.kwargs = kind, args, kwargs
        return Action

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    mods = {
        "launch": types.ModuleType("launch"),
        "launch.actions": types.ModuleType("launch.actions"),
        "launch.substitutions": types.ModuleType("launch.substitutions"),
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": types.ModuleType("launch_ros.actions"),
        "ament_index_python": types.ModuleType("ament_index_python"),
        "ament_index_python.packages": types.ModuleType("ament_index_python.packages"),
    }
    mods["launch"].LaunchDescription = lambda actions: list(actions)
    mods["launch.actions"].DeclareLaunchArgument = record("argument")
    mods["launch.actions"].OpaqueFunction = record("opaque")
    mods["launch.substitutions"].LaunchConfiguration = LaunchConfiguration
    mods["launch_ros.actions"].Node = record("node")
    mods["ament_index_python.packages"].get_package_share_directory = \
        lambda pkg: str(share) if pkg == "ked_twin" else pytest.fail(pkg)
    for k, v in mods.items():
        monkeypatch.setitem(sys.modules, k, v)


def test_launch_file_as_ros_users_write_them(install, monkeypatch):
    """Node actions only (the player too), the six arguments with defaults, no environment
    forced on the user, a bag found by name in the installed share or by path."""
    import importlib.util

    share = install / "share/ked_twin"
    _stub_launch(monkeypatch, share)
    spec = importlib.util.spec_from_file_location("ked_launch", share / "launch/ked_twin.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    ld = mod.generate_launch_description()
    args = {a.args[0]: a.kwargs["default_value"] for a in ld if a.kind == "argument"}
    assert set(args) == {"bag", "rate", "use_sim_time", "namespace", "params_file",
                         "machine_config"}
    assert {a.kind for a in ld} == {"argument", "opaque"}
    fn = next(a for a in ld if a.kind == "opaque").kwargs["function"]

    def launch(**given):
        return fn({**args, **given})

    plain = launch()
    assert [n.kind for n in plain] == ["node"] * 3  # no bag: no player
    assert {n.kwargs["executable"] for n in plain} == {"param_node", "sim_node",
                                                       "comparator_node"}
    nodes = launch(bag="machine_b_300", namespace="/line2/m7", use_sim_time="true", rate="2.0")
    player = next(n for n in nodes if n.kwargs["executable"] == "bag_player")
    assert player.kind == "node" and player.kwargs["name"] == "ked_player"
    bag = Path(player.kwargs["arguments"][0])
    assert bag == share / "bags/machine_b_300" and (bag / "metadata.yaml").is_file()
    assert player.kwargs["arguments"][1:] == ["--loop", "--rate", "2.0", "--clock"]
    assert all(n.kwargs["namespace"] == "/line2/m7" for n in nodes)
    for n in nodes[:3]:
        assert n.kwargs["parameters"][0] == str(share / "config/params.yaml")
        assert n.kwargs["parameters"][1]["use_sim_time"] is True
    by_path = launch(bag=str(ROOT / "bags/nominal_160"), params_file="/x.yaml")
    assert by_path[-1].kwargs["arguments"][0] == str(ROOT / "bags/nominal_160")
    assert by_path[0].kwargs["parameters"][0] == "/x.yaml"
    with pytest.raises(RuntimeError, match="nominal_160"):
        launch(bag="no_such_bag")


def test_package_xml_declares_the_launch_file_deps():
    root = ET.parse(ROOT / "package.xml").getroot()
    deps = {e.text for e in root.iter("exec_depend")}
    assert {"launch", "launch_ros", "ament_index_python"} <= deps
