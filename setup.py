"""ament_python package: executables in lib/ked_twin, the ament index marker, config, launch
and the shipped bags."""

from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "ked_twin"
EXECUTABLES = {
    "sim_node": "ked_twin.nodes.sim_node:main",
    "param_node": "ked_twin.nodes.param_node:main",
    "comparator_node": "ked_twin.nodes.comparator_node:main",
    "bag_player": "ked_twin.nodes.bag_player:main",
    "recorder": "ked_twin.nodes.recorder:main",
    "close_loop": "ked_twin.close_loop:_entry",
}

def bag_files() -> list[tuple[str, list[str]]]:
    """The shipped recordings, each to share/ked_twin/bags/NAME (launch's bag:=NAME)."""
    return [(f"share/{PACKAGE}/bags/{Path(d).name}", sorted(glob(f"{d}/*")))
            for d in sorted(glob("bags/*")) if Path(d, "metadata.yaml").is_file()]


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        *bag_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ked_twin developers",
    maintainer_email="ked-twin@example.com",
    description="Digital twin of a cam and timing-belt rocking mechanism (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={"console_scripts": [f"{k} = {v}" for k, v in EXECUTABLES.items()]},
)
