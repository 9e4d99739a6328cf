"""Pure core of the H4 controller and of its simulated drive (no rclpy here).

Modules: :mod:`~h4_control.model.robot_params` (robot design and plant factors from
``config/h4.yaml``), :mod:`~h4_control.model.dynamics` (rigid-body model in joint space),
:mod:`~h4_control.plant.drive_model` (amplifiers, encoders, faults and the integrated plant).
The ROS nodes live in :mod:`h4_control.ros.nodes` and are thin wrappers around these modules.
"""

from __future__ import annotations
