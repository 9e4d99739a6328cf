"""Launch the H4 graph on a native ROS 2 Jazzy install: ros2 launch h4_bringup h4.launch.py.

Arguments: ``control_mode:=feedforward|paper`` (default feedforward), ``clock:=realtime|lockstep``
(default realtime; lockstep: the drive owns time, every node on ``use_sim_time``),
``record:=true`` to add the recorder (``bag:=DIR``, default ``bags/<UTC time>`` of the working
directory), ``panel:=true`` to add the operator panel (a web page on http://127.0.0.1:8044;
``panel_port:=N`` for another port), ``markers:=false`` to leave out the markers node (the robot
drawn on ``/h4/robot_markers``, started by default). The nodes and their parameters come from
:func:`h4_bringup.launcher.launch_specs`, that is from ``graph_specs``, the graph that
``ros2 run h4_bringup launch`` starts where ``launch`` is not installed. Discovery defaults to
LOCALHOST unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

from h4_bringup.launcher import LAUNCH_ARGUMENTS, launch_specs, spec_parameters


def graph_nodes(context: LaunchContext) -> list[Node]:
    """The graph's nodes for the arguments' values, each with its parameter file and overrides."""
    config = Path(get_package_share_directory('h4_control')) / 'config'
    arguments = {
        name: LaunchConfiguration(name).perform(context) for name, _, _ in LAUNCH_ARGUMENTS
    }
    nodes = []
    for spec in launch_specs(arguments):
        files, overrides = spec_parameters(spec, config)
        # Strings stay strings (a bag named 2026 is not a number).
        values = {
            key: ParameterValue(value, value_type=str) if isinstance(value, str) else value
            for key, value in overrides.items()
        }
        nodes.append(
            Node(
                package='h4_control',
                executable=spec.name,
                namespace='h4',
                name=spec.name,
                parameters=[*(str(path) for path in files), values],
                output='screen',
            )
        )
    return nodes


def generate_launch_description() -> LaunchDescription:
    """The drive, the controller, the markers and (optionally) the recorder and the panel."""
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(name, default_value=default, description=description)
                for name, default, description in LAUNCH_ARGUMENTS
            ),
            SetEnvironmentVariable(
                'ROS_AUTOMATIC_DISCOVERY_RANGE',
                EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST'),
            ),
            OpaqueFunction(function=graph_nodes),
        ]
    )
