"""The twin's suite: ros2 launch ked_twin ked_twin.launch.py [bag:=machine_b_300] [rate:=1.0]
[use_sim_time:=false] [namespace:=/line2/m7] [params_file:=FILE] [machine_config:=FILE]

ked_params, ked_sim and ked_comparator, and ked_player replaying `bag` (a path, or the name of
a bag installed in share/ked_twin/bags) in a loop when one is given. With use_sim_time the
player publishes the recording's /clock and the nodes run on it. `namespace` moves the whole
twin (topics and services are relative), so several machines' twins share one ROS domain.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = {
    "bag": ("", "rosbag2 to replay in a loop: a path, or a bag of share/ked_twin/bags "
                "('' = none)"),
    "rate": ("1.0", "replay speed factor"),
    "use_sim_time": ("false", "run on the recording's /clock (published by the player)"),
    "namespace": ("", "namespace of the whole twin, e.g. /line2/m7"),
    "params_file": ("", "ROS parameters file ('' = the installed config/params.yaml)"),
    "machine_config": ("", "machine YAML ('' = the nominal machine)"),
}


def find_bag(bag: str, share: str) -> str:
    """A bag given by path, else by name among the installed ones."""
    if os.path.exists(bag):
        return bag
    installed = os.path.join(share, "bags", bag)
    if os.path.exists(installed):
        return installed
    names = sorted(os.listdir(os.path.join(share, "bags"))) \
        if os.path.isdir(os.path.join(share, "bags")) else []
    raise RuntimeError(f"bag {bag!r}: no such path, nor an installed bag ({', '.join(names)})")


def nodes(context, *_args, **_kwargs):
    """The Node actions, with the arguments resolved."""
    share = get_package_share_directory("ked_twin")
    arg = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS}
    sim_time = arg["use_sim_time"].lower() in ("true", "1", "yes")
    params_file = arg["params_file"] or os.path.join(share, "config", "params.yaml")
    common = [params_file, {"use_sim_time": sim_time, "machine_config": arg["machine_config"]}]
    ns = arg["namespace"]
    actions = [Node(package="ked_twin", executable=exe, name=name, namespace=ns,
                    parameters=common, output="screen")
               for exe, name in (("param_node", "ked_params"), ("sim_node", "ked_sim"),
                                 ("comparator_node", "ked_comparator"))]
    if arg["bag"]:
        player_args = [find_bag(arg["bag"], share), "--loop", "--rate", arg["rate"]]
        if sim_time:
            player_args.append("--clock")
        actions.append(Node(package="ked_twin", executable="bag_player", name="ked_player",
                            namespace=ns, arguments=player_args, output="screen"))
    return actions


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(k, default_value=v, description=d)
         for k, (v, d) in ARGUMENTS.items()] + [OpaqueFunction(function=nodes)])
