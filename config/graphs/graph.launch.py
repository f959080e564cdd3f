"""Generic ros2 launch file: start any graph YAML of this project on a real ROS install.

    ros2 launch config/graphs/graph.launch.py graph:=config/graphs/sim_cell.yaml
    ros2 launch config/graphs/graph.launch.py graph:=sim_cell.yaml params:="sim.seed:=3"

The nodes are built at launch time from the YAML by contact_common's own loader
(``contact_common.graph.load_graph``, the one ``contact_launch`` uses), so the YAML stays the
single description of a graph. A relative ``graph`` path is taken from the current folder,
else from this file's folder. ``params`` holds ``NODE.PARAM:=VALUE`` overrides separated by
spaces, like ``contact_launch -p``. Needs contact_common importable (the colcon install sourced).
"""

import os
import shlex

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from contact_common.graph import load_graph
from contact_common.launch_file import launch_nodes

HERE = os.path.dirname(os.path.abspath(__file__))


def _graph_file(text):
    if os.path.isabs(text) or os.path.exists(text):
        return text
    beside = os.path.join(HERE, text)
    return beside if os.path.exists(beside) else text


def _nodes(context, *args, **kwargs):
    graph_file = _graph_file(LaunchConfiguration("graph").perform(context))
    overrides = shlex.split(LaunchConfiguration("params").perform(context))
    # Executables are found by launch_ros through their package, as ros2 run does.
    return launch_nodes(load_graph(graph_file, overrides, resolve_executables=False))


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("graph", description="graph YAML file (format: config/graphs/README.md)"),
            DeclareLaunchArgument(
                "params", default_value="", description="NODE.PARAM:=VALUE overrides, space-separated"
            ),
            OpaqueFunction(function=_nodes),
        ]
    )
