"""The controller node: the paper's RTX process, a 1 kHz loop around :class:`ControllerCore`.

``ros2 run h4_control controller`` starts ``/h4/controller`` (:class:`Controller`): a
real-time thread that every period takes the newest encoder sample, runs
:meth:`ControllerCore.step` and publishes ``/h4/drive/command`` and ``/h4/state``; the
mailbox process that serves the motion services; ``/joint_states`` and ``/h4/nacelle_pose``
at 100 Hz, ``/h4/loop_stats`` and ``/diagnostics`` at 1 Hz. Gains may change while running.
What runs where and why: ``doc/controller.md`` (The node), ``doc/nodes.md``.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from h4_control.control.core import ControllerCore, RobotTime
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.realtime.lockstep import RateMeter
from h4_control.realtime.rt_loop import CycleSplit
from h4_control.ros import loop_reports, names, wire
from h4_control.ros.mailbox_process import MailboxProcess
from h4_control.ros.nodes.loop_parameters import (
    CONTROLLER_PARAMETERS,
    RUNTIME_NAMES,
    controller_config,
    gain_specs,
    gains_of,
    validate_gains_of,
)
from h4_control.ros.nodes.node_loop import start_rt_loop
from h4_control.ros.nodes.parameters import declare
from h4_control.ros.nodes.polled import (
    REGISTER_QOS,
    PolledGroup,
    SampleWaiter,
    never_called,
    take_latest,
)
from h4_control.ros.nodes.runner import rt_publish, run_node
from h4_control.ros.raw_messages import joint_state_message, pose_message
from h4_interfaces.msg import ControllerState, DriveCommand, EncoderCounts, LoopStats

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.control.records import CoreSnapshot

SPLIT_PARTS = ('take', 'decode', 'step', 'encode', 'publish', 'feedback')
"""The parts of one cycle whose mean cost ``/diagnostics`` reports (``cycle split (us)``)."""
_TAKE, _DECODE, _STEP, _ENCODE, _PUBLISH, _FEEDBACK = range(len(SPLIT_PARTS))


class Controller(Node):
    """The 1 kHz controller: encoder samples in, drive commands out, mailbox services."""

    def __init__(self) -> None:
        super().__init__(names.CONTROLLER_NODE, namespace=names.NAMESPACE)
        log = self.get_logger()
        p = declare(self, CONTROLLER_PARAMETERS + gain_specs(), validate_gains_of, self._apply_cb)
        robot = load_robot(p['robot_file'] or default_robot_file())
        config = controller_config(p)
        self._applied = {k: p[k] for k in RUNTIME_NAMES}
        self._core = ControllerCore(robot, config)

        # The 1 kHz topics: polled and published by the real-time thread.
        # Writer history of 1 s: a reader that falls behind (a recorder, a test, a panel) loses
        # nothing until it is a second late; the loop never waits on it (keep-last).
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._command_pub = self.create_publisher(DriveCommand, names.DRIVE_COMMAND, qos)
        self._state_pub = self.create_publisher(ControllerState, names.STATE, qos)
        # Every 10th state, for the readers that draw (the markers): a 1 kHz reader costs the
        # loop a shared-memory delivery each cycle, this one a tenth of that.
        self._state_slow_pub = self.create_publisher(
            ControllerState,
            names.STATE_100HZ,
            QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
        )
        self._encoder_sub = self.create_subscription(
            EncoderCounts,
            names.DRIVE_ENCODERS,
            never_called,
            REGISTER_QOS,
            callback_group=PolledGroup(),
            raw=True,
        )
        # The slow topics: the executor threads. The services are the mailbox process's.
        slow = MutuallyExclusiveCallbackGroup()
        self._joint_pub = self.create_publisher(JointState, names.JOINT_STATES, 10)
        self._pose_pub = self.create_publisher(PoseStamped, names.NACELLE_POSE, 10)
        self._stats_pub = self.create_publisher(LoopStats, names.LOOP_STATS, 10)
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        self.create_timer(1.0, self._stats_cb, callback_group=slow)
        # Entries into FAULT: the loop triggers this guard condition, the executor logs them.
        self._rt_last_fault = self._core.snapshot().last_fault
        self._faults_logged = 0
        self._fault_event = self.create_guard_condition(self._log_faults, callback_group=slow)

        # Pre-allocated real-time state and messages.
        self._rt_status = 0
        self._rt_echo = 0
        self._rt_first_deadline = 0
        self._robot_time = RobotTime()
        self._rt_period_ns = round(config.period * 1e9)
        self._rt_clock_offset_ns = self.get_clock().now().nanoseconds - time.monotonic_ns()
        self._rt_counts = np.zeros(4, dtype=np.int64)  # each sample's counts, decoded in place
        self._joints = joint_state_message()
        self._amplifier_gain = robot.motors.amplifier_gain  # N m per command volt
        self._pose = pose_message()
        self._feedback_every = max(1, round(p['rate'] / 100.0))  # 100 Hz
        self._state_slow_phase = self._feedback_every // 2  # not on the feedback's cycles
        self._split = CycleSplit(SPLIT_PARTS)
        # Compile (first start) or load the step's kernels now, never in a cycle.
        log.info(f'control kernels ready in {self._core.warm_up():.3f} s')
        self.clock = p['clock']
        # The services run in a process of their own (the paper's split): they read the
        # loop's state from shared memory and send their orders over a socket, so a burst
        # of requests never takes this process's GIL from the loop.
        priority = p['process_priority'] if self.clock != 'lockstep' else 0
        sim_time = self.get_parameter('use_sim_time').value
        ros_args = ['--ros-args', '-p', 'use_sim_time:=true'] if sim_time else []
        self._mailbox = MailboxProcess(self._core, priority, ros_args, log.error)
        self._shared = self._mailbox.shared
        self._mailbox.set('payload_mass', p['payload_mass'])
        self._shared.write_snapshot(self._core.snapshot())
        log.info(f'services served by the mailbox process {self._mailbox.pid}')
        self._rate_meter = RateMeter()
        self._rt_last_seq = -1
        self._rt_last_command = b''
        self._rt_sample_stamp_ns = 0
        self._rt_sample_seq = 0  # seq of the newest encoder sample (DriveCommand.sample_seq)
        if self.clock == 'lockstep':
            waiter = SampleWaiter(self._encoder_sub, self.context)
            self._loop = start_rt_loop(self, self._lockstep_cycle, 0.05, p, trigger=waiter.wait)
            log.info(
                "clock lockstep: one control step per encoder sample, on the drive's simulated time"
            )
        else:
            self._loop = start_rt_loop(self, self._cycle, config.period, p)
        log.info(
            f'controller at {p["rate"]:g} Hz, mode {p["control_mode"]}; DISABLED until'
            f' {names.absolute(names.ENABLE)} true'
        )

    # --- parameters ------------------------------------------------------------------------
    def _apply_cb(self, values: dict[str, Any]) -> None:
        if not hasattr(self, '_mailbox'):
            return
        changed = {k for k in RUNTIME_NAMES if values[k] != self._applied[k]}
        self._applied = {k: values[k] for k in RUNTIME_NAMES}
        if 'payload_mass' in changed:
            self._mailbox.set('payload_mass', values['payload_mass'])
            self.get_logger().info(f'payload_mass {values["payload_mass"]:g} kg (the model)')
        if 'speed_scaling' in changed:
            self._core.set_speed_scaling(values['speed_scaling'])
            self.get_logger().info(f'speed_scaling {values["speed_scaling"]:g}')
        if changed - {'speed_scaling', 'payload_mass'}:
            self._core.set_gains(gains_of(values))

    # --- slow topics -----------------------------------------------------------------------
    def _log_faults(self) -> None:
        """Log each entry into FAULT once, at ERROR, with its reason (executor thread)."""
        fault = self._core.snapshot().last_fault
        if fault.number > self._faults_logged:
            self.get_logger().error(
                loop_reports.fault_line(fault, fault.number - self._faults_logged)
            )
            self._faults_logged = fault.number

    def _publish_feedback(self, snap: CoreSnapshot, stamp_ns: int) -> None:
        """Publish /joint_states and /h4/nacelle_pose (every 10th cycle, from the loop)."""
        rows = snap.block.tolist()  # Python floats: q, q_desired, qd, qd_desired, x, ...
        q = rows[0]
        if not math.isfinite(sum(q)):  # a NaN or an infinity in any joint
            return
        effort = [v * self._amplifier_gain for v in rows[6]]  # commanded torque (N m)
        rt_publish(self, self._joint_pub, self._joints.encode(stamp_ns, q, rows[2], effort))
        x = rows[4]
        if math.isfinite(sum(x)):
            half = x[3] / 2.0
            rt_publish(
                self,
                self._pose_pub,
                self._pose.encode(stamp_ns, x[:3], (math.sin(half), math.cos(half))),
            )

    def _stats_cb(self) -> None:
        """Publish /h4/loop_stats and /diagnostics, and share the stats (1 Hz, executor)."""
        stats = loop_reports.loop_stats_message(
            self._loop.stats(),
            self.get_clock().now().to_msg(),
            self.clock,
            # Sample time (the drive's clock: simulated in lockstep) per wall second.
            self._rate_meter.update(self._rt_sample_stamp_ns * 1e-9),
        )
        self._stats_pub.publish(stats)
        self._shared.write_stats(loop_reports.stats_values(stats))
        snap = self._core.snapshot()
        self._diag_pub.publish(loop_reports.controller_diagnostics(snap, stats, self._split.text()))

    # --- real-time thread ------------------------------------------------------------------
    def _cycle(self, _cycle: int, deadline_ns: int) -> None:
        # Controller time counts deadlines, not cycles run: staleness counts the deadlines
        # that passed without a new sample. The trajectory follows the robot's time, which the
        # samples carry (the core's robot_clock): the drive's robot advances one period per
        # cycle the drive runs, so a stall of the simulator pauses robot and trajectory alike,
        # while a stall of this loop alone finds the robot moved on.
        lateness = (time.monotonic_ns() - deadline_ns) * 1e-9
        split = self._split
        split.begin()
        if not self._rt_first_deadline:
            self._rt_first_deadline = deadline_ns
        cycle = (deadline_ns - self._rt_first_deadline) // self._rt_period_ns
        taken = take_latest(self._encoder_sub)  # the I/O board's counter inputs
        split.lap(_TAKE)
        counts = None
        sample_time = None
        stamp_ns = deadline_ns + self._rt_clock_offset_ns
        if taken is not None:
            sample = wire.decode_encoder_counts(taken[0])
            counts = self._rt_counts  # the step copies it: the array is reused
            counts[0], counts[1], counts[2], counts[3] = sample.counts
            self._rt_status = sample.status
            self._rt_echo = sample.command_seq
            self._rt_sample_stamp_ns = sample.stamp_ns
            self._rt_sample_seq = sample.seq
            sample_time = self._robot_time.of(
                sample.seq, cycle - (stamp_ns - sample.stamp_ns) / self._rt_period_ns
            )
        split.lap(_DECODE)
        self._control(counts, cycle, stamp_ns, lateness, sample_time)

    def _lockstep_cycle(self, _cycle: int, _wake_ns: int) -> None:
        # Lockstep: one step per new sample, the sample's seq as the cycle and its simulated
        # time as the stamp; the command's seq answers it. A sample published again (the
        # drive is still waiting: the answer was lost or came before it listened) is answered
        # again with the same command, without a step.
        split = self._split
        split.begin()
        taken = take_latest(self._encoder_sub)
        split.lap(_TAKE)
        if taken is None:
            return
        sample = wire.decode_encoder_counts(taken[0])
        if sample.seq <= self._rt_last_seq:
            if sample.seq == self._rt_last_seq and self._rt_last_command:
                rt_publish(self, self._command_pub, self._rt_last_command)
            return
        self._rt_last_seq = sample.seq
        counts = self._rt_counts
        counts[0], counts[1], counts[2], counts[3] = sample.counts
        self._rt_status = sample.status
        self._rt_echo = sample.command_seq
        self._rt_sample_stamp_ns = sample.stamp_ns
        self._rt_sample_seq = sample.seq
        split.lap(_DECODE)
        self._control(counts, sample.seq, sample.stamp_ns, 0.0)

    def _control(
        self,
        counts: np.ndarray | None,
        cycle: int,
        stamp_ns: int,
        lateness: float,
        sample_time: float | None = None,
    ) -> None:
        """Step the core on ``counts`` (None: no new sample), publish command and state.

        ``sample_time``: when the drive sampled them, in cycles of this loop (None: at
        ``cycle``, the lockstep clock).
        """
        split = self._split
        out = self._core.step(counts, self._rt_status, self._rt_echo, cycle, lateness, sample_time)
        snap = self._core.snapshot()
        if snap.last_fault is not self._rt_last_fault:  # a new entry into FAULT: log it ...
            self._rt_last_fault = snap.last_fault
            self._fault_event.trigger()  # ... from the executor, never from this thread
        self._shared.write_snapshot(snap)  # for the mailbox process's services
        split.lap(_STEP)

        # The core's cycle, seq and enable are a non-negative int and a bool.
        command = wire.encode_drive_command(
            stamp_ns,
            out.seq,
            out.voltage,
            out.enable,
            out.vacuum,
            out.repeat,
            out.ahead,
            self._rt_sample_seq,
        )
        split.lap(_ENCODE)
        self._rt_last_command = command
        if not rt_publish(self, self._command_pub, command):
            return
        split.lap(_PUBLISH)
        state = wire.encode_controller_state(
            stamp_ns,
            snap.cycle,
            snap.mode,
            snap.block,
            snap.lateness,
            snap.compute_time,
            snap.speed_scale,
            max(snap.trajectory_cycle, 0),
        )
        split.lap(_ENCODE)
        rt_publish(self, self._state_pub, state)
        split.lap(_PUBLISH)
        phase = cycle % self._feedback_every
        if phase == 0:
            self._publish_feedback(snap, stamp_ns)
        if phase == self._state_slow_phase:
            rt_publish(self, self._state_slow_pub, state)
        if phase in (0, self._state_slow_phase):
            split.lap(_FEEDBACK)
        split.end_cycle()

    def close(self) -> None:
        """Stop the control thread and the mailbox process (the runner calls it first)."""
        self._loop.stop()
        self._mailbox.close()
        self._core.close()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control controller``."""
    return run_node(Controller, args)


if __name__ == '__main__':
    raise SystemExit(main())
