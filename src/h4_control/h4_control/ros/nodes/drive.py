"""The drive node: simulated DD motors, amplifiers and H4 dynamics behind an analog interface.

``ros2 run h4_control drive`` starts ``/h4/drive`` (:class:`Drive`): a real-time thread that
every period reads ``/h4/drive/command`` without waiting (a zero-order hold), advances
:class:`~h4_control.plant.drive_model.DriveModel` and publishes ``/h4/drive/encoders``; the
executor serves the parameters and ``/diagnostics``. More: ``doc/plant.md`` (The node).
"""

from __future__ import annotations

import collections
import time
from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.plant.drive_faults import status_changes
from h4_control.plant.drive_model import DriveModel
from h4_control.realtime.lockstep import RateMeter
from h4_control.realtime.rt_loop import CycleSplit
from h4_control.ros import names, wire
from h4_control.ros.drive_lockstep import REPUBLISH_PERIOD, LockstepState
from h4_control.ros.loop_reports import drive_diagnostics
from h4_control.ros.nodes.loop_parameters import DRIVE_PARAMETERS, drive_config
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
from h4_interfaces.msg import DriveCommand, EncoderCounts

if TYPE_CHECKING:
    from collections.abc import Sequence


SPLIT_PARTS = ('take', 'decode', 'physics', 'encode', 'publish')
"""The parts of one cycle whose mean cost ``/diagnostics`` reports (``cycle split (us)``;
physics includes applying the command)."""
_TAKE, _DECODE, _PHYSICS, _ENCODE, _PUBLISH = range(len(SPLIT_PARTS))


def max_step_ns(period_ns: int) -> int:
    """The step (ns) of the simulated robot in each cycle of ``period_ns`` (ns): one period.

    The realtime drive advances its robot by one period in each cycle it runs, like the
    lockstep drive: when the drive's own thread stalls (the simulator is late, not the robot)
    the robot pauses with it, and the controller, whose trajectory follows the robot's time
    (``seq`` counts the cycles run), pauses its trajectory too. A stall of the controller
    alone finds the robot moved on under the held command, as the real one would.
    """
    return period_ns


class Drive(Node):
    """The simulated drive: command in, physics in a real-time thread, encoder counts out."""

    def __init__(self) -> None:
        super().__init__(names.DRIVE_NODE, namespace=names.NAMESPACE)
        p = declare(self, DRIVE_PARAMETERS, apply=self._parameters_cb)
        robot = load_robot(p['robot_file'] or default_robot_file())
        factors, config = drive_config(p)
        self._model = DriveModel(robot, factors, config)
        self._events: collections.deque[tuple[int, int]] = collections.deque(maxlen=64)
        # ROS time (system clock) minus CLOCK_MONOTONIC, to stamp samples at their deadline.
        self._rt_clock_offset_ns = self.get_clock().now().nanoseconds - time.monotonic_ns()
        self._rt_status = 0
        self._rt_prev_deadline = 0
        self._rt_t0_ns = 0
        self._rt_paused_ns = 0  # drive time lost to stalls of this thread

        # Writer history of 1 s: a reader that falls behind (a recorder, a test, a panel) loses
        # nothing until it is a second late; the loop never waits on it (keep-last).
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self._pub = self.create_publisher(EncoderCounts, '~/encoders', qos)
        self._command_sub = self.create_subscription(
            DriveCommand,
            '~/command',
            never_called,
            REGISTER_QOS,
            callback_group=PolledGroup(),
            raw=True,
        )
        slow = MutuallyExclusiveCallbackGroup()
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        self.create_timer(1.0, self._diagnostics_cb, callback_group=slow)
        self.create_timer(0.05, self._events_cb, callback_group=slow)

        self._rt_received_ns = 0
        self._split = CycleSplit(SPLIT_PARTS)
        self._rt_period_ns = round(1e9 / p['rate'])
        self._alerts: collections.deque[str] = collections.deque(maxlen=64)
        self._unreadable = 0  # commands of another layout, ignored
        self.clock = p['clock']
        self._rate_meter = RateMeter()
        # Compile (first start) or load the plant's kernels now, never in a cycle.
        seconds, compiled = self._model.warm_up()
        self.get_logger().info(
            f'kernels ready in {seconds:.3f} s ({"compiled" if compiled else "cached"})'
        )
        if self.clock == 'lockstep':
            self._ls = LockstepState.start(
                self._rt_period_ns, p['lockstep_timeout'], p['real_time_factor']
            )
            self._clock_pub = self.create_publisher(Clock, names.CLOCK, 10)
            self._clock_msg = Clock()
            self._command_waiter = SampleWaiter(self._command_sub, self.context)
            self._lockstep_publish()  # sample 0, the initial state at simulated time 0
            self._loop = start_rt_loop(
                self, self._lockstep_cycle, 0.05, p, trigger=self._lockstep_ready
            )
            self.get_logger().info(self._ls.describe())
        else:
            self._loop = start_rt_loop(self, self._cycle, 1.0 / p['rate'], p)
        self.get_logger().info(
            f'simulating the H4 at {p["rate"]:g} Hz ({config.substep_rate:g} Hz substeps),'
            f' watchdog {config.watchdog_timeout * 1e3:g} ms, true plant {factors}'
        )

    # --- executor thread ---------------------------------------------------------------------
    def _parameters_cb(self, values: dict[str, Any]) -> None:
        """Apply the parameters that may change while running (the payload)."""
        self._model.set_payload_mass(float(values['payload_mass']))

    def _events_cb(self) -> None:
        """Log the loop's alerts, and each fault raised or cleared and torque switched."""
        log = self.get_logger()
        while self._alerts:
            log.error(self._alerts.popleft())
        while self._events:
            for error, line in status_changes(*self._events.popleft()):
                if error:  # one call site per severity: rclpy refuses a site that changes it
                    log.error(line)
                else:
                    log.info(line)

    def _diagnostics_cb(self) -> None:
        """Publish /diagnostics (1 Hz, executor thread)."""
        self._diag_pub.publish(
            drive_diagnostics(
                self._rt_status,  # written by the loop each cycle; an int read is atomic
                self._loop.stats(),
                self._split.text(),
                self.clock,
                self._rate_meter.update(self._model.t),
                f'{self.get_namespace().rstrip("/")}/{self.get_name()}',
                self.get_clock().now().to_msg(),
            )
        )

    # --- real-time thread: realtime clock ----------------------------------------------------
    def _cycle(self, cycle: int, deadline_ns: int) -> None:
        # The model advances by one period in each cycle (max_step_ns): when this thread
        # stalls (the simulator is late, not the robot) the simulated robot pauses, and the
        # controller's trajectory, which follows the robot's time (seq counts the cycles
        # run), waits with it. Drive time is CLOCK_MONOTONIC since one period before the
        # first deadline, minus the deadlines this loop skipped; the watchdog counts from
        # each command's arrival on it.
        #
        # Like a synchronous I/O board, the drive samples the encoders at the deadline and then
        # latches the newest command for the next period: a command computed from sample k
        # acts over [t_(k+1), t_(k+2)] and shows in sample k + 2, the graph's one-sample delay
        # (h4_control.simulation does the same offline).
        #
        # A cycle that starts a period or more after its deadline (this thread stalled, or the
        # process was stopped) samples when it runs: its stamp is the time of the sample, the
        # pause is counted before the commands that arrived during it are taken, and so their
        # arrival is never in the drive's future (which would delay the watchdog).
        now_ns = time.monotonic_ns()
        at_ns = now_ns if now_ns - deadline_ns >= self._rt_period_ns else deadline_ns
        gap_ns = at_ns - (self._rt_prev_deadline or at_ns - self._rt_period_ns)
        if not self._rt_t0_ns:
            self._rt_t0_ns = at_ns - gap_ns
        self._rt_prev_deadline = at_ns
        step_ns = self._rt_period_ns
        self._rt_paused_ns += gap_ns - step_ns
        split = self._split
        split.begin()
        status = self._model.tick(step_ns * 1e-9)  # under the held command; allocates nothing
        split.lap(_PHYSICS)
        published = self._publish_sample(at_ns + self._rt_clock_offset_ns, cycle, status)
        split.lap(_PUBLISH)
        taken = take_latest(self._command_sub)  # the I/O board's input register
        split.lap(_TAKE)
        if taken is not None and (c := self._decode(taken[0])) is not None:
            received_ns = taken[1]
            split.lap(_DECODE)
            origin = self._rt_clock_offset_ns + self._rt_t0_ns + self._rt_paused_ns
            self._model.command(
                c.voltage,
                c.enable,
                c.seq,
                max(received_ns - origin, 0) * 1e-9,
                vacuum=c.vacuum,
                repeat=c.repeat,
                ahead=c.ahead,
                # the cycles since the one it was meant for (taken the cycle after its sample's)
                late=cycle - c.sample_seq - 1,
            )
            self._rt_received_ns = received_ns
        split.end_cycle()
        if published:
            self._note_status(status)

    def _decode(self, data: bytes) -> wire.Command | None:
        """The command in ``data``, or None for one of another layout (ignored, and said)."""
        try:
            return wire.decode_drive_command(data)
        except ValueError as err:
            self._unreadable += 1
            if self._unreadable % 1000 == 1:
                self._alerts.append(
                    f'ignored {self._unreadable} command(s) of another layout ({err}): a bag of'
                    ' an older DriveCommand played into the graph?'
                )
            return None

    def _publish_sample(self, stamp_ns: int, seq: int, status: int) -> bool:
        """Encode and publish the encoder sample of the model's current state."""
        model = self._model
        data = wire.encode_encoder_counts(
            stamp_ns,
            seq,
            model.counts_out,
            model.command_seq,
            self._rt_received_ns,
            status,
            model.vacuum,
        )
        self._split.lap(_ENCODE)
        return rt_publish(self, self._pub, data)

    def _note_status(self, status: int) -> None:
        if status != self._rt_status:
            self._events.append((self._rt_status, status))
            self._rt_status = status

    # --- real-time thread: lockstep clock -----------------------------------------------------
    def _lockstep_ready(self, timeout: float) -> bool:
        """Wait until the command answering sample k is here and its wall time has come.

        Meanwhile sample k is published again every ``REPUBLISH_PERIOD`` (a controller that
        joins late hears it), and, while the torque is on, the watchdog trips after
        ``lockstep_timeout`` of wall-clock silence.
        """
        ls = self._ls
        end = time.monotonic() + timeout
        while ls.answer is None:
            taken = take_latest(self._command_sub)
            if taken is not None and (c := self._decode(taken[0])) is not None and c.seq >= ls.k:
                ls.answer = c  # the answer to sample k (an older command is stale)
                ls.answer_received_ns = taken[1]
                break
            now = time.monotonic()
            silent = now - ls.published_at
            if self._model.torque_on and silent > ls.timeout:
                self._model.trip_watchdog()
                self._alerts.append(
                    f'watchdog: no command answered sample {ls.k} within {ls.timeout:g} s of'
                    ' wall-clock time (lockstep): torque off'
                )
                self._lockstep_publish()
                continue
            if now - ls.republished_at > REPUBLISH_PERIOD:
                self._lockstep_publish(again=True)
            if now >= end:
                return False
            self._command_waiter.wait(min(end - now, REPUBLISH_PERIOD))
        if ls.pacer is not None:
            ls.pacer.wait((ls.k + 1) * ls.dt)
        return True

    def _lockstep_cycle(self, _cycle: int, _wake_ns: int) -> None:
        """Integrate step k -> k + 1 under the answer to k - 1; publish sample k + 1."""
        ls = self._ls
        split = self._split
        split.begin()
        held = ls.held
        if held is not None:
            self._model.command(held.voltage, held.enable, held.seq, vacuum=held.vacuum)
            self._rt_received_ns = ls.held_received_ns
        split.lap(_DECODE)
        status = self._model.tick(ls.dt)
        split.lap(_PHYSICS)
        ls.held, ls.held_received_ns = ls.answer, ls.answer_received_ns
        ls.answer = None
        ls.k += 1
        self._lockstep_publish()
        split.lap(_PUBLISH)
        split.end_cycle()
        self._note_status(status)

    def _lockstep_publish(self, again: bool = False) -> None:
        """Publish ``/clock`` and sample k (stamped with the simulated time k * dt)."""
        ls = self._ls
        stamp_ns = ls.k * ls.dt_ns
        self._clock_msg.clock.sec, self._clock_msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        self._clock_pub.publish(self._clock_msg)
        self._publish_sample(stamp_ns, ls.k, int(self._model.status))
        now = time.monotonic()
        ls.republished_at = now
        if not again:
            ls.published_at = now

    def close(self) -> None:
        """Stop the real-time thread (called by the runner before the node is destroyed)."""
        self._loop.stop()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control drive``."""
    return run_node(Drive, args)


if __name__ == '__main__':
    raise SystemExit(main())
