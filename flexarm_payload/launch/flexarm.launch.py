"""Launch the plant, the controller and the payload search of one arm (ROS 2 launch_ros).

    ros2 launch flexarm_payload flexarm.launch.py [namespace:=arm_a] [params_file:=...] [use_sim_time:=false]

The three nodes take the same parameters file (default: the demo's, installed in
share/flexarm_payload/config/); in a namespace their topics and services are the
namespace's, and ``/clock`` is remapped to the namespace's ``clock`` so that several arms
run side by side. The launch ends when the search ends.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: (package, executable) of each node, as installed in lib/<package>/
NODES = (("flexarm_sim", "plant"), ("flexarm_control", "controller"), ("flexarm_payload", "search"))
#: the default parameters file, relative to share/flexarm_payload/
PARAMS_FILE = "config/demo.yaml"


def generate_launch_description():
    params = LaunchConfiguration("params_file")
    namespace = LaunchConfiguration("namespace")
    use_sim_time = LaunchConfiguration("use_sim_time")
    default_params = os.path.join(get_package_share_directory("flexarm_payload"), PARAMS_FILE)
    nodes = [Node(package=package, executable=executable, name=executable, namespace=namespace,
                  parameters=[params, {"use_sim_time": use_sim_time}] if executable != "plant" else [params],
                  remappings=[("/clock", "clock")], output="screen",
                  on_exit=Shutdown() if executable == "search" else None)
             for package, executable in NODES]
    return LaunchDescription([
        DeclareLaunchArgument("params_file", default_value=default_params, description="Parameters file."),
        DeclareLaunchArgument("namespace", default_value="", description="Namespace of the arm's nodes."),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="Controller and search on the plant's /clock."),
        *nodes,
    ])
