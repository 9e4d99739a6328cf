"""Launch the H4 graph on a native ROS 2 Jazzy install: ros2 launch h4_bringup h4.launch.py.

Arguments: ``control_mode:=feedforward|paper`` (default feedforward), ``record:=true`` to add
the recorder (bag in ``bags/<UTC time>`` of the working directory). Discovery defaults to
LOCALHOST unless ROS_AUTOMATIC_DISCOVERY_RANGE is set. Where ``launch`` is not installed,
``ros2 run h4_bringup launch`` does the same.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, SetEnvironmentVariable
from launch.conditions import IfCondition
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """The drive, the controller and (optionally) the recorder, in namespace /h4."""
    config = os.path.join(get_package_share_directory('h4_control'), 'config')
    return LaunchDescription([
        DeclareLaunchArgument('control_mode', default_value='feedforward',
                              description='controller mode: feedforward or paper'),
        DeclareLaunchArgument('record', default_value='false',
                              description='also start the recorder'),
        SetEnvironmentVariable(
            'ROS_AUTOMATIC_DISCOVERY_RANGE',
            EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE', default_value='LOCALHOST'),
        ),
        Node(package='h4_control', executable='drive', namespace='h4', name='drive',
             parameters=[os.path.join(config, 'drive.yaml')], output='screen'),
        Node(package='h4_control', executable='controller', namespace='h4', name='controller',
             parameters=[os.path.join(config, 'controller.yaml'),
                         {'control_mode': LaunchConfiguration('control_mode')}],
             output='screen'),
        Node(package='h4_control', executable='recorder', namespace='h4', name='recorder',
             condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
