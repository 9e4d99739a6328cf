"""Launch the H4 graph on a native ROS 2 Jazzy install: ros2 launch h4_bringup h4.launch.py.

Arguments: ``control_mode:=feedforward|paper`` (default feedforward), ``clock:=realtime|lockstep``
(default realtime; lockstep: the drive owns time, every node on ``use_sim_time``),
``record:=true`` to add the recorder (bag in ``bags/<UTC time>`` of the working directory),
``panel:=true`` to add the operator panel (a web page on http://127.0.0.1:8044;
``panel_port:=N`` for another port).
Discovery defaults to LOCALHOST unless ROS_AUTOMATIC_DISCOVERY_RANGE is set. Where ``launch``
is not installed, ``ros2 run h4_bringup launch`` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description() -> LaunchDescription:
    """The drive, the controller and (optionally) the recorder and the panel, in /h4."""
    config = os.path.join(get_package_share_directory('h4_control'), 'config')
    clock = LaunchConfiguration('clock')
    sim_time = PythonExpression(["'", clock, "' == 'lockstep'"])
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                'control_mode',
                default_value='feedforward',
                description='controller mode: feedforward or paper',
            ),
            DeclareLaunchArgument(
                'record', default_value='false', description='also start the recorder'
            ),
            DeclareLaunchArgument(
                'panel',
                default_value='false',
                description='also start the operator panel (web page)',
            ),
            DeclareLaunchArgument(
                'panel_port',
                default_value='8044',
                description='TCP port of the panel, on 127.0.0.1',
            ),
            DeclareLaunchArgument(
                'clock',
                default_value='realtime',
                description='realtime (wall clock) or lockstep (the drive owns'
                ' time and steps with the controller)',
            ),
            SetEnvironmentVariable(
                'ROS_AUTOMATIC_DISCOVERY_RANGE',
                EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST'),
            ),
            Node(
                package='h4_control',
                executable='drive',
                namespace='h4',
                name='drive',
                parameters=[
                    os.path.join(config, 'drive.yaml'),
                    {'clock': clock, 'use_sim_time': sim_time},
                ],
                output='screen',
            ),
            Node(
                package='h4_control',
                executable='controller',
                namespace='h4',
                name='controller',
                parameters=[
                    os.path.join(config, 'controller.yaml'),
                    {
                        'control_mode': LaunchConfiguration('control_mode'),
                        'clock': clock,
                        'use_sim_time': sim_time,
                    },
                ],
                output='screen',
            ),
            Node(
                package='h4_control',
                executable='recorder',
                namespace='h4',
                name='recorder',
                parameters=[{'use_sim_time': sim_time}],
                condition=IfCondition(LaunchConfiguration('record')),
                output='screen',
            ),
            Node(
                package='h4_control',
                executable='panel',
                namespace='h4',
                name='panel',
                parameters=[
                    {'port': ParameterValue(LaunchConfiguration('panel_port'), value_type=int)}
                ],
                condition=IfCondition(LaunchConfiguration('panel')),
                output='screen',
            ),
        ]
    )
