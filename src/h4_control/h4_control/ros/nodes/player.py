"""The ``player`` node (``h4 play``): publishes a bag's messages again, on the bag's timing.

``ros2 run h4_control player BAG [options]`` starts ``/h4/player`` (:class:`Player`), in the
manner of ``ros2 bag play``: each topic with its recorded type and QoS, each message's CDR
bytes untouched when its time comes (``--rate``, ``--loop``, ``--clock``, ...;
:func:`build_parser`), published by :class:`~h4_control.analysis.playback.Playback`; at the
end it prints the timing error. The options and the timing: ``doc/recording.md`` (The
player node).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from h4_control.analysis.playback import Playback, PlayOptions, check_options, playback_qos
from h4_control.errors import AnalysisError
from h4_control.realtime.os_setup import set_timer_slack_ns
from h4_control.ros import names
from h4_control.ros.nodes.runner import run_node
from h4_control.ros.qos_match import publisher_qos

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.publisher import Publisher

    from h4_control.recording.bagdir import BagDirectory

PLAYER_NODE = 'player'
PROG = 'h4 play'
DEFAULT_CLOCK_RATE = 40.0  # Hz, as ros2 bag play --clock
_ACK_TIMEOUT = 5.0  # s, wait for reliable subscribers at the end
_SWITCH_INTERVAL = 0.0005  # s, GIL switch interval: the publisher waits at most this long
_TIMER_SLACK = 1000  # ns: the player's sleeps end within 1 µs of their time (Linux: 50 µs)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``h4 play`` (and ``ros2 run h4_control player``)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Publish the messages of a bag again with their recorded timing, like '
        '`ros2 bag play`. Ctrl-C stops.',
    )
    parser.add_argument('bag', type=Path, help='bag directory (with metadata.yaml)')
    parser.add_argument(
        '-r',
        '--rate',
        type=float,
        default=1.0,
        metavar='R',
        help='speed factor (default 1.0: as recorded; 2.0: twice as fast)',
    )
    parser.add_argument(
        '-l',
        '--loop',
        action='store_true',
        help='play again from the start at the end, until stopped',
    )
    parser.add_argument(
        '--topics',
        nargs='+',
        default=[],
        metavar='TOPIC',
        help='play only these topics (default: every topic of the bag)',
    )
    parser.add_argument(
        '--start-offset',
        type=float,
        default=0.0,
        metavar='S',
        help='start this many seconds into the bag (s, default 0)',
    )
    parser.add_argument(
        '-d',
        '--delay',
        type=float,
        default=0.0,
        metavar='S',
        help='wait this long before playing, each loop (s, default 0)',
    )
    parser.add_argument(
        '--clock',
        type=float,
        nargs='?',
        const=DEFAULT_CLOCK_RATE,
        default=0.0,
        metavar='HZ',
        help='publish /clock from the bag time at HZ (Hz, default '
        f'{DEFAULT_CLOCK_RATE:g} when given without a value)',
    )
    parser.add_argument(
        '--wait-for-subscribers',
        action='store_true',
        help='start once every topic played (and /clock, with --clock) has a subscriber',
    )
    return parser


def _msg_class(msgtype: str) -> type:
    package, kind, name = msgtype.split('/')
    cls: type = getattr(importlib.import_module(f'{package}.{kind}'), name)
    return cls


class Player(Node):
    """Publishes the bag's messages from a thread of its own.

    Args:
        bag: the opened bag.
        options: how to play it (checked with :func:`~.playback.check_options`).
        topics: the topics to play.
    """

    def __init__(self, bag: BagDirectory, options: PlayOptions, topics: Sequence[str]) -> None:
        super().__init__(PLAYER_NODE, namespace=names.NAMESPACE)
        self._options = options
        self._topic_pubs: dict[str, Publisher] = {}
        offered = {t.name: t for t in bag.info.topics}
        for topic in topics:
            info = offered[topic]
            try:
                msg_class = _msg_class(info.type)
            except (ImportError, AttributeError, ValueError) as err:
                self.get_logger().warning(
                    f'not playing {topic}: no Python type support for {info.type} ({err})'
                )
                continue
            qos = publisher_qos(playback_qos(info.offered_qos_profiles))
            self._topic_pubs[topic] = self.create_publisher(msg_class, topic, qos)
        self._clock_pub = None
        if options.clock > 0.0:
            self._clock_pub = self.create_publisher(
                Clock, '/clock', QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
            )
        self._stop = threading.Event()
        publish = {topic: pub.publish for topic, pub in self._topic_pubs.items()}
        self._playback = Playback(bag, options, publish, self._stop)
        self.get_logger().info(
            f'playing {bag.path} ({len(self._topic_pubs)} topics, rate {options.rate:g}'
            + (f', from {options.start_offset:g} s' if options.start_offset else '')
            + (', looping' if options.loop else '')
            + (f', /clock at {options.clock:g} Hz' if self._clock_pub else '')
            + ')'
        )
        self._thread = threading.Thread(target=self._run, name='h4-player', daemon=True)
        self._clock_thread = None
        if self._clock_pub is not None:
            self._clock_thread = threading.Thread(
                target=self._clock_run, name='h4-player-clock', daemon=True
            )
        self._thread.start()
        if self._clock_thread is not None:
            self._clock_thread.start()

    # --- playback thread -------------------------------------------------------------
    def _wait_for_subscribers(self) -> bool:
        while not self._stop.is_set():
            pubs = [*self._topic_pubs.values(), *([self._clock_pub] if self._clock_pub else [])]
            if all(p.get_subscription_count() > 0 for p in pubs):
                return True
            self._stop.wait(0.05)
        return False

    def _run(self) -> None:
        set_timer_slack_ns(_TIMER_SLACK)
        try:
            if self._options.wait_for_subscribers and not self._wait_for_subscribers():
                return
            if not self._playback.play():
                return
            for pub in self._topic_pubs.values():
                pub.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT))
        except Exception as err:  # the context went down under us, a bad file: say so
            if self.context.ok():
                self._playback.error = f'{type(err).__name__}: {err}'
        finally:
            self.context.try_shutdown()  # ends the executor: the process exits

    def _clock_run(self) -> None:
        period = 1.0 / self._options.clock
        msg = Clock()
        try:
            while not self._stop.is_set():
                ns = self._playback.clock_ns()  # the clock stops at the last message
                msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
                assert self._clock_pub is not None
                self._clock_pub.publish(msg)
                self._stop.wait(period)
        except Exception:  # the context went down: stop quietly
            return

    # --- stopping --------------------------------------------------------------------
    def close(self) -> None:
        """Stop playing (called by the runner), then print what was played."""
        self._stop.set()
        self._thread.join(timeout=_ACK_TIMEOUT + 2.0)
        if self._clock_thread is not None:
            self._clock_thread.join(timeout=2.0)
        print(self._playback.report(PROG, len(self._topic_pubs)), flush=True)
        if self._playback.error:
            print(f'{PROG}: error: {self._playback.error}', file=sys.stderr, flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control player`` and ``h4 play``; returns the exit status.

    Args:
        args: the arguments after the program name (default ``sys.argv[1:]``), ROS
            arguments (``--ros-args ...``) included.
    """
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv[1:] if args is None else args)
    mine = remove_ros_args(['player', *argv])[1:]
    try:
        parsed = build_parser().parse_args(mine)
    except SystemExit as exc:  # -h (0) or bad usage (2)
        return int(exc.code or 0)

    from h4_control.recording.bagdir import open_bag, require_messages

    options = PlayOptions(
        rate=parsed.rate,
        loop=parsed.loop,
        topics=tuple(parsed.topics),
        start_offset=parsed.start_offset,
        delay=parsed.delay,
        clock=parsed.clock,
        wait_for_subscribers=parsed.wait_for_subscribers,
    )
    try:
        bag = open_bag(parsed.bag)
        require_messages(bag)
        if bag.info.storage_identifier != 'mcap':
            msg = f'{bag.path} uses {bag.info.storage_identifier} storage: h4 play plays MCAP'
            raise AnalysisError(msg)
        topics = check_options(options, bag)
    except AnalysisError as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 1

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    sys.setswitchinterval(_SWITCH_INTERVAL)  # the reader thread yields the GIL promptly
    ros_argv = ['player', *argv[argv.index('--ros-args') :]] if '--ros-args' in argv else ['player']
    return run_node(lambda: Player(bag, options, topics), ros_argv)


if __name__ == '__main__':
    raise SystemExit(main())
