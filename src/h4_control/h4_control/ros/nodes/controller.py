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
import struct
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from h4_control.control.control_law import PARAMETERS as GAIN_PARAMETERS
from h4_control.control.control_law import Gains, validate_gains
from h4_control.control.core import ControllerConfig, ControllerCore
from h4_control.interfaces import Mode
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.realtime.lockstep import RateMeter
from h4_control.realtime.rt_loop import CycleSplit
from h4_control.ros import names, wire
from h4_control.ros.nodes.mailbox import MailboxProcess
from h4_control.ros.nodes.parameters import declare
from h4_control.ros.nodes.polled import REGISTER_QOS, PolledGroup, SampleWaiter, take_latest
from h4_control.ros.nodes.realtime import clock_parameters, rt_parameters, start_rt_loop
from h4_control.ros.nodes.runner import rt_publish, run_node
from h4_control.validation import ParameterSpec
from h4_interfaces.msg import ControllerState, DriveCommand, EncoderCounts, LoopStats

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from h4_control.control.records import CoreSnapshot

_CONFIG = ControllerConfig()

NODE_PARAMETERS = (
    ParameterSpec(
        'robot_file', '', 'robot design YAML (empty = the installed config/h4.yaml)', read_only=True
    ),
    ParameterSpec('rate', 1000.0, 'control loop rate (Hz)', 100.0, 2000.0, read_only=True),
    ParameterSpec(
        'margin',
        _CONFIG.margin,
        'fraction of the peak joint speed and torque the planner may use',
        0.1,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'following_error_limit',
        _CONFIG.following_error_limit,
        'largest |q_desired - q| on any joint before FAULT (rad)',
        1e-3,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'stale_limit',
        _CONFIG.stale_limit,
        'cycles without a new encoder sample before FAULT',
        1,
        10_000,
        read_only=True,
    ),
    ParameterSpec(
        'feedforward_lookahead',
        _CONFIG.feedforward_lookahead,
        'samples ahead the torque feedforward is read, for the graph delay',
        0.0,
        5.0,
        read_only=True,
    ),
    *rt_parameters('control', priority=50, cpu=-1, phase=5e-4, spin=100e-6),
    ParameterSpec(
        'payload_mass',
        0.0,
        'the payload the model of a program carries between a pick and a place (kg)',
        0.0,
        10.0,
    ),
    ParameterSpec(
        'speed_scaling',
        _CONFIG.speed_scaling,
        'speed override of the running move and the next ones (0..1, a time scale)',
        0.0,
        1.0,
    ),
    *clock_parameters(),
)


def gain_specs() -> tuple[ParameterSpec, ...]:
    """The control-law parameters, as the law describes them (they may change while running)."""
    return GAIN_PARAMETERS


GAIN_NAMES = tuple(g.name for g in GAIN_PARAMETERS)
_RUNTIME_NAMES = (
    *GAIN_NAMES,
    'speed_scaling',
    'payload_mass',
)  # the parameters that change while running
_STATS_FIELDS = (
    'cycles',
    'overruns',
    'period',
    'lateness_p50',
    'lateness_p99',
    'lateness_max',
    'compute_p50',
    'compute_p99',
    'compute_max',
    'clock',
    'real_time_factor',
)
MODE_TEXT = {m: m.name for m in Mode}
SPLIT_PARTS = ('take', 'decode', 'step', 'encode', 'publish', 'feedback')
_TAKE, _DECODE, _STEP, _ENCODE, _PUBLISH, _FEEDBACK = range(len(SPLIT_PARTS))
_NS = 1_000_000_000
_STAMP = struct.Struct('<iI')
_SENTINEL_STAMP = (0x1A2B3C4D, 0x3E5F6172)


def _fill4(target: Any, values: Any) -> None:
    """Copy 4 floats into a message's float64[4] field (NaN where unknown)."""
    for i in range(4):
        target[i] = float(values[i])


class _RawMessage:
    """A message serialized once, of which a cycle patches the stamp and some float64 fields.

    The template is rclpy's own serialization of ``msg`` with sentinel values in the stamp
    and in the float64 fields named by ``floats`` (each a run of consecutive doubles); their
    byte offsets are found in it, so the layout is the middleware's, not re-derived here.
    :meth:`encode` writes new values at those offsets and returns the bytes to publish
    (``Publisher.publish`` takes serialized bytes as they are).

    Args:
        msg: the message, its constant fields set (names, frame id, sequence lengths).
        stamp: the message's ``builtin_interfaces/Time`` field.
        floats: ``(setter, count)`` per float64 run: ``setter(values)`` puts ``count``
            floats into the message.

    Raises:
        RuntimeError: a sentinel is not found exactly once in the serialized bytes.
    """

    def __init__(
        self, msg: Any, stamp: Any, floats: Sequence[tuple[Callable[[list[float]], None], int]]
    ) -> None:
        stamp.sec, stamp.nanosec = _SENTINEL_STAMP
        runs = []
        base = 1.0e-300
        for setter, count in floats:
            values = [-base * (1.0 + 0.125 * i) for i in range(count)]
            base *= 7.0
            setter(values)
            runs.append((values, count))
        data = serialize_message(msg)
        self._stamp_at = _find_once(data, _STAMP.pack(*_SENTINEL_STAMP))
        self._runs = [
            (_find_once(data, struct.pack(f'<{n}d', *values)), struct.Struct(f'<{n}d'))
            for values, n in runs
        ]
        self._buffer = bytearray(data)

    def encode(self, stamp_ns: int, *values: Sequence[float]) -> bytes:
        """The message's bytes with this stamp (ns) and these float runs (in order)."""
        buf = self._buffer
        _STAMP.pack_into(buf, self._stamp_at, *divmod(stamp_ns, _NS))
        for (offset, run), v in zip(self._runs, values, strict=True):
            run.pack_into(buf, offset, *v)
        return bytes(buf)


def _find_once(data: bytes, pattern: bytes) -> int:
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:
        msg = f'template field not found exactly once in the serialized message ({pattern!r})'
        raise RuntimeError(msg)
    return at


class Controller(Node):
    """The 1 kHz controller: encoder samples in, drive commands out, mailbox services."""

    def __init__(self) -> None:
        super().__init__(names.CONTROLLER_NODE, namespace=names.NAMESPACE)
        p = declare(
            self, NODE_PARAMETERS + gain_specs(), validate=self._validate_cb, apply=self._apply_cb
        )
        robot = load_robot(p['robot_file'] or default_robot_file())
        period = 1.0 / p['rate']
        config = ControllerConfig(
            period=period,
            gains=Gains.from_dict({k: p[k] for k in GAIN_NAMES}),
            margin=p['margin'],
            following_error_limit=p['following_error_limit'],
            stale_limit=p['stale_limit'],
            feedforward_lookahead=p['feedforward_lookahead'],
            order_timeout=0.5,
            speed_scaling=p['speed_scaling'],
        )
        self._applied = {k: p[k] for k in _RUNTIME_NAMES}
        self._core = ControllerCore(robot, config)

        # The 1 kHz topics: polled and published by the real-time thread.
        # Writer history of 1 s: a reader that falls behind (a recorder, a test, a panel) loses
        # nothing until it is a second late; the loop never waits on it (keep-last).
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._command_pub = self.create_publisher(DriveCommand, names.DRIVE_COMMAND, qos)
        self._state_pub = self.create_publisher(ControllerState, names.STATE, qos)
        self._encoder_sub = self.create_subscription(
            EncoderCounts,
            names.DRIVE_ENCODERS,
            _never_called,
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
        self._rt_period_ns = round(period * 1e9)
        self._rt_clock_offset_ns = self.get_clock().now().nanoseconds - time.monotonic_ns()
        self._rt_counts = np.zeros(4, dtype=np.int64)  # each sample's counts, decoded in place
        self._joints = _joint_state_message()
        self._amplifier_gain = robot.motors.amplifier_gain  # N m per command volt
        self._pose = _pose_message()
        self._feedback_every = max(1, round(p['rate'] / 100.0))  # 100 Hz
        self._split = CycleSplit(SPLIT_PARTS)
        # Compile (first start) or load the step's kernels now, never in a cycle.
        seconds = self._core.warm_up()
        self.get_logger().info(f'control kernels ready in {seconds:.3f} s')
        self.clock = p['clock']
        # The services run in a process of their own (the paper's split): they read the
        # loop's state from shared memory and send their orders over a socket, so a burst
        # of requests never takes this process's GIL from the loop.
        realtime = self.clock != 'lockstep'
        sim_time = ['--ros-args', '-p', 'use_sim_time:=true'] if self._sim_time() else []
        self._mailbox = MailboxProcess(
            self._core,
            p['process_priority'] if realtime else 0,
            sim_time,
            self.get_logger().error,
        )
        self._shared = self._mailbox.shared
        self._mailbox.set('payload_mass', p['payload_mass'])
        self._shared.write_snapshot(self._core.snapshot())
        self.get_logger().info(f'services served by the mailbox process {self._mailbox.pid}')
        self._rate_meter = RateMeter()
        self._rt_last_seq = -1
        self._rt_last_command = b''
        self._rt_sample_stamp_ns = 0
        if self.clock == 'lockstep':
            waiter = SampleWaiter(self._encoder_sub, self.context)
            self._loop = start_rt_loop(self, self._lockstep_cycle, 0.05, p, trigger=waiter.wait)
            self.get_logger().info(
                'clock lockstep: one control step per encoder sample, on the drive\'s'
                ' simulated time'
            )
        else:
            self._loop = start_rt_loop(self, self._cycle, period, p)
        self.get_logger().info(
            f'controller at {p["rate"]:g} Hz, mode {p["control_mode"]}; DISABLED until'
            f' {names.absolute(names.ENABLE)} true'
        )

    # --- parameters ------------------------------------------------------------------------
    def _validate_cb(self, values: dict[str, Any]) -> str | None:
        return validate_gains({k: values[k] for k in GAIN_NAMES})

    def _apply_cb(self, values: dict[str, Any]) -> None:
        if not hasattr(self, '_mailbox'):
            return
        changed = {k for k in _RUNTIME_NAMES if values[k] != self._applied[k]}
        self._applied = {k: values[k] for k in _RUNTIME_NAMES}
        if 'payload_mass' in changed:
            self._mailbox.set('payload_mass', values['payload_mass'])
            self.get_logger().info(f'payload_mass {values["payload_mass"]:g} kg (the model)')
        if 'speed_scaling' in changed:
            self._core.set_speed_scaling(values['speed_scaling'])
            self.get_logger().info(f'speed_scaling {values["speed_scaling"]:g}')
        if changed - {'speed_scaling', 'payload_mass'}:
            self._core.set_gains(Gains.from_dict({k: values[k] for k in GAIN_NAMES}))

    # --- slow topics -----------------------------------------------------------------------
    def _log_faults(self) -> None:
        """Log each entry into FAULT once, at ERROR, with its reason (executor thread)."""
        fault = self._core.snapshot().last_fault
        new = fault.number - self._faults_logged
        if new <= 0:
            return
        self._faults_logged = fault.number
        more = f' ({new - 1} more since the last report)' if new > 1 else ''
        self.get_logger().error(
            f'FAULT at cycle {fault.cycle}: {fault.reason}{more}; zero command, '
            f'drive enable false; {names.absolute(names.ENABLE)} true clears it'
        )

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
        stats = LoopStats()
        self._fill_stats(stats)
        self._stats_pub.publish(stats)
        self._shared.write_stats({k: getattr(stats, k) for k in _STATS_FIELDS})
        snap = self._core.snapshot()
        level = (
            DiagnosticStatus.ERROR
            if snap.mode == Mode.FAULT
            else DiagnosticStatus.WARN
            if stats.overruns and snap.mode == Mode.MOVING
            else DiagnosticStatus.OK
        )
        values = {
            'mode': MODE_TEXT.get(snap.mode, str(snap.mode)),
            'cycles': str(stats.cycles),
            'overruns': str(stats.overruns),
            'lateness p99 (s)': f'{stats.lateness_p99:.6f}',
            'lateness max (s)': f'{stats.lateness_max:.6f}',
            'compute p99 (s)': f'{stats.compute_p99:.6f}',
            'drive status bits': str(snap.drive_status),
            'cycle split (us)': self._split.text(),
        }
        diag = DiagnosticStatus(
            level=level,
            name=names.absolute(names.CONTROLLER_NODE),
            message='; '.join(snap.faults) or MODE_TEXT.get(snap.mode, ''),
            hardware_id='h4 controller',
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        array = DiagnosticArray(status=[diag])
        array.header.stamp = stats.stamp
        self._diag_pub.publish(array)

    def _fill_stats(self, msg: LoopStats) -> None:
        s = self._loop.stats()
        msg.stamp = self.get_clock().now().to_msg()
        msg.cycles = s.cycles
        msg.overruns = s.overruns
        msg.period = s.period
        msg.lateness_p50, msg.lateness_p99, msg.lateness_max = (
            s.lateness_p50,
            s.lateness_p99,
            s.lateness_max,
        )
        msg.compute_p50, msg.compute_p99, msg.compute_max = (
            s.compute_p50,
            s.compute_p99,
            s.compute_max,
        )
        msg.clock = self.clock
        # Sample time (the drive's clock: simulated in lockstep) per wall second.
        msg.real_time_factor = self._rate_meter.update(self._rt_sample_stamp_ns * 1e-9)

    # --- real-time thread ------------------------------------------------------------------
    def _cycle(self, _cycle: int, deadline_ns: int) -> None:
        # Controller time counts deadlines, not cycles run: after an overrun the trajectory
        # is where real time says (the drive follows the same clock), and staleness counts
        # the deadlines that passed without a new sample.
        lateness = (time.monotonic_ns() - deadline_ns) * 1e-9
        split = self._split
        split.begin()
        if not self._rt_first_deadline:
            self._rt_first_deadline = deadline_ns
        cycle = (deadline_ns - self._rt_first_deadline) // self._rt_period_ns
        taken = take_latest(self._encoder_sub)  # the I/O board's counter inputs
        split.lap(_TAKE)
        counts = None
        if taken is not None:
            sample = wire.decode_encoder_counts(taken[0])
            counts = self._rt_counts  # the step copies it: the array is reused
            counts[0], counts[1], counts[2], counts[3] = sample.counts
            self._rt_status = sample.status
            self._rt_echo = sample.command_seq
            self._rt_sample_stamp_ns = sample.stamp_ns
        split.lap(_DECODE)
        self._control(counts, cycle, deadline_ns + self._rt_clock_offset_ns, lateness)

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
        split.lap(_DECODE)
        self._control(counts, sample.seq, sample.stamp_ns, 0.0)

    def _control(
        self, counts: np.ndarray | None, cycle: int, stamp_ns: int, lateness: float
    ) -> None:
        """Step the core on ``counts`` (None: no new sample), publish command and state."""
        split = self._split
        out = self._core.step(counts, self._rt_status, self._rt_echo, cycle, lateness)
        snap = self._core.snapshot()
        if snap.last_fault is not self._rt_last_fault:  # a new entry into FAULT: log it ...
            self._rt_last_fault = snap.last_fault
            self._fault_event.trigger()  # ... from the executor, never from this thread
        self._shared.write_snapshot(snap)  # for the mailbox process's services
        split.lap(_STEP)

        # The core's cycle, seq and enable are a non-negative int and a bool.
        command = wire.encode_drive_command(stamp_ns, out.seq, out.voltage, out.enable, out.vacuum)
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
        )
        split.lap(_ENCODE)
        rt_publish(self, self._state_pub, state)
        split.lap(_PUBLISH)
        if cycle % self._feedback_every == 0:
            self._publish_feedback(snap, stamp_ns)
            split.lap(_FEEDBACK)
        split.end_cycle()

    def close(self) -> None:
        """Stop the control thread and the mailbox process (the runner calls it first)."""
        self._loop.stop()
        self._mailbox.close()
        self._core.close()

    def _sim_time(self) -> bool:
        return bool(self.get_parameter('use_sim_time').value)


def _joint_state_message() -> _RawMessage:
    """``/joint_states``: names, position (rad), velocity (rad/s), effort (commanded N m)."""
    msg = JointState(name=list(names.JOINT_NAMES))

    def position(v: list[float]) -> None:
        msg.position = v

    def velocity(v: list[float]) -> None:
        msg.velocity = v

    def effort(v: list[float]) -> None:
        msg.effort = v

    return _RawMessage(msg, msg.header.stamp, ((position, 4), (velocity, 4), (effort, 4)))


def _pose_message() -> _RawMessage:
    """``/h4/nacelle_pose`` in ``h4_base``: position (m), orientation about z (quaternion)."""
    msg = PoseStamped()
    msg.header.frame_id = 'h4_base'
    pose = msg.pose

    def position(v: list[float]) -> None:
        pose.position.x, pose.position.y, pose.position.z = v

    def rotation(v: list[float]) -> None:
        pose.orientation.z, pose.orientation.w = v

    return _RawMessage(msg, msg.header.stamp, ((position, 3), (rotation, 2)))


def _never_called(_msg: object) -> None:
    """Callback of the polled encoder subscription (the real-time thread takes instead)."""


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control controller``."""
    return run_node(Controller, args)


if __name__ == '__main__':
    raise SystemExit(main())
