"""Names of the h4 ROS graph: namespace, node names, topics and services, in one place.

Topic and service names are relative to the ``/h4`` namespace unless they start with ``/``
(``/joint_states`` and ``/diagnostics`` follow the ROS-wide conventions).
"""

from __future__ import annotations

NAMESPACE = 'h4'

# Node names (full names are /h4/<name>).
DRIVE_NODE = 'drive'
CONTROLLER_NODE = 'controller'
OPERATOR_NODE = 'operator'
RECORDER_NODE = 'recorder'
HEARTBEAT_NODE = 'heartbeat'
MARKERS_NODE = 'markers'

# Topics.
DRIVE_COMMAND = 'drive/command'  # h4_interfaces/msg/DriveCommand, controller -> drive, 1 kHz
DRIVE_ENCODERS = 'drive/encoders'  # h4_interfaces/msg/EncoderCounts, drive -> controller, 1 kHz
STATE = 'state'  # h4_interfaces/msg/ControllerState, 1 kHz
STATE_100HZ = 'state_100hz'  # every 10th /h4/state message, the same bytes, 100 Hz
LOOP_STATS = 'loop_stats'  # h4_interfaces/msg/LoopStats, 1 Hz
JOINT_STATES = '/joint_states'  # sensor_msgs/msg/JointState, 100 Hz
NACELLE_POSE = 'nacelle_pose'  # geometry_msgs/msg/PoseStamped, 100 Hz
DIAGNOSTICS = '/diagnostics'  # diagnostic_msgs/msg/DiagnosticArray, 1 Hz
ROBOT_MARKERS = 'robot_markers'  # visualization_msgs/msg/MarkerArray, markers node, 30 Hz
CLOCK = '/clock'  # rosgraph_msgs/msg/Clock, drive -> all, 1 kHz (lockstep clock only)

# Services of the controller (the paper's mailbox).
MOVE = 'move'  # h4_interfaces/srv/Move
STOP = 'stop'  # std_srvs/srv/Trigger
PAUSE = 'pause'  # std_srvs/srv/Trigger
RESUME = 'resume'  # std_srvs/srv/Trigger
ENABLE = 'enable'  # std_srvs/srv/SetBool
GET_STATE = 'get_state'  # h4_interfaces/srv/GetState
RUN_PROGRAM = 'run_program'  # h4_interfaces/action/RunProgram (the mailbox's action)

# Joint names, as published on /joint_states.
JOINT_NAMES = ('q1', 'q2', 'q3', 'q4')


def absolute(name: str) -> str:
    """Return the fully qualified name of a topic or service of the h4 graph.

    >>> absolute(DRIVE_COMMAND)
    '/h4/drive/command'
    >>> absolute(DIAGNOSTICS)
    '/diagnostics'
    """
    return name if name.startswith('/') else f'/{NAMESPACE}/{name}'
