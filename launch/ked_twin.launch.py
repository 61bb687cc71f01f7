"""The twin's suite on a real ROS 2 install: ros2 launch ked_twin ked_twin.launch.py [bag:=DIR]."""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, ExecuteProcess, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    params = os.path.join(get_package_share_directory("ked_twin"), "config", "params.yaml")
    bag = LaunchConfiguration("bag")
    return LaunchDescription([
        SetEnvironmentVariable("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"),
        DeclareLaunchArgument("bag", default_value="", description="rosbag2 to replay"),
        Node(package="ked_twin", executable="param_node", name="ked_params",
             parameters=[params]),
        Node(package="ked_twin", executable="sim_node", name="ked_sim", parameters=[params]),
        Node(package="ked_twin", executable="comparator_node", name="ked_comparator",
             parameters=[params]),
        ExecuteProcess(cmd=["ros2", "run", "ked_twin", "bag_player", bag, "--loop"],
                       condition=IfCondition(PythonExpression(["'", bag, "' != ''"]))),
    ])
