"""The ``recorder`` node: records the h4 graph into rosbag2 bags (MCAP storage).

``ros2 run h4_control recorder`` starts ``/h4/recorder`` (:class:`Recorder`): it subscribes
to each topic that ``topics`` selects, takes the messages raw in a SCHED_FIFO thread of its
own (:meth:`~h4_control.recording.session.Session.take_loop`) into a
:class:`~h4_control.recording.writer.BagSink`; the services ``~/start``, ``~/stop`` and
``~/status`` open and close one bag at a time. Taking, crash safety, the transport check,
the parameters and the QoS: ``doc/recording.md`` (The recorder node).
"""

from __future__ import annotations

import importlib
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy.logging
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from std_srvs.srv import Trigger

from h4_control.errors import RecordingError, UnknownTypeError
from h4_control.realtime.os_setup import set_fifo_priority, set_thread_os_name
from h4_control.realtime.process_threads import raise_threads
from h4_control.recording.bagdir import bag_name_problem, default_output
from h4_control.recording.session import PARAMETERS, Session, TopicRecord, check_parameters
from h4_control.recording.typestore import ensure_registered, h4_typestore, message_definition
from h4_control.recording.writer import TopicSelection
from h4_control.ros import names
from h4_control.ros.nodes.polled import PolledGroup, never_called
from h4_control.ros.nodes.runner import run_node
from h4_control.ros.qos_match import offered_qos, subscription_qos
from h4_interfaces.srv import StartRecording

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.topic_endpoint_info import TopicEndpointInfo

DISCOVERY_PERIOD = 0.5  # s, how often the graph is searched for new topics

_KINDS = {  # the ROS type of a parameter, from its default's
    str: ParameterType.PARAMETER_STRING,
    float: ParameterType.PARAMETER_DOUBLE,
    int: ParameterType.PARAMETER_INTEGER,
    bool: ParameterType.PARAMETER_BOOL,
    list: ParameterType.PARAMETER_STRING_ARRAY,
}


class Recorder(Node):
    """Subscribes to the selected topics as they appear and writes them to bags."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE, namespace=names.NAMESPACE)
        p = self._declare_parameters()
        self._rt_priority = int(p['rt_priority'])
        self._bags_dir = Path(p['bags_dir'])
        if self._rt_priority == 0:
            os.nice(p['niceness'])  # this thread and those it starts later, not the DDS ones
        self._typestore = h4_typestore()
        # Once the context is shut down, rosout is gone: the bags log to the console only.
        self._log = rclpy.logging.get_logger(f'{self.get_logger().name}.bag')
        self._session = Session(
            TopicSelection(p['topics'], namespace=f'/{names.NAMESPACE}'),
            float(p['flush_period']),
            self.get_fully_qualified_name(),
            self._log,
        )
        self._ignored: set[str] = set()
        self._control_lock = threading.Lock()  # start/stop, one at a time
        self._polled = PolledGroup()
        self._graph_group = MutuallyExclusiveCallbackGroup()
        self._service_group = MutuallyExclusiveCallbackGroup()
        if not p['idle']:
            output = Path(p['output']) if p['output'] else default_output()
            self._start(output)
        else:
            self.get_logger().info(
                f'idle: {names.absolute(names.RECORDER_NODE)}/start NAME records to '
                f'{self._bags_dir}/NAME/'
            )
        for kind, name, callback in (
            (StartRecording, '~/start', self._start_cb),
            (Trigger, '~/stop', self._stop_cb),
            (Trigger, '~/status', self._status_cb),
        ):
            self.create_service(kind, name, callback, callback_group=self._service_group)
        self._discover_timer = self.create_timer(
            DISCOVERY_PERIOD, self._discover_cb, callback_group=self._graph_group
        )
        self._stop_taking = threading.Event()
        self._taker = threading.Thread(target=self._take_thread, name='h4-rec-take', daemon=True)
        self._taker.start()
        if p['max_duration'] > 0.0:
            self._stop_timer = self.create_timer(
                p['max_duration'], self._max_duration_cb, callback_group=self._graph_group
            )

    def _declare_parameters(self) -> dict[str, Any]:
        p = {}
        for name, default, text in PARAMETERS:
            descriptor = ParameterDescriptor(
                type=_KINDS[type(default)], read_only=True, description=text
            )
            p[name] = self.declare_parameter(name, default, descriptor).value
        check_parameters(p)
        return p

    def _start(self, path: Path) -> str:
        """Open a new bag at ``path`` (:meth:`Session.start`); log it.

        Raises:
            RecordingError: a bag is being recorded, or this one cannot be created.
        """
        text = self._session.start(path)
        self.get_logger().info(text)
        return text

    # --- services ----------------------------------------------------------------------
    def _start_cb(
        self, request: StartRecording.Request, response: StartRecording.Response
    ) -> StartRecording.Response:
        name = request.name.strip() or default_output().name
        problem = bag_name_problem(name)
        if problem is not None:
            response.success, response.message = False, problem
            return response
        path = self._bags_dir / name
        with self._control_lock:
            try:
                response.message = self._start(path)
                response.success, response.path = True, str(path)
            except RecordingError as err:
                response.success, response.message = False, str(err)
        return response

    def _stop_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._control_lock:
            if self._session.bag is None:
                response.success = False
                response.message = f'not recording (nothing to stop); {self._session.last_closed}'
                return response
            response.message = self._session.stop(' on request')
            response.success = True
        return response

    def _status_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success, response.message = self._session.status()
        return response

    # --- discovery -------------------------------------------------------------------
    def _discover_cb(self) -> None:
        session = self._session
        if session.closed:
            return
        self._raise_threads()
        for topic, types in self.get_topic_names_and_types():
            if topic in session.subscriptions or topic in self._ignored:
                continue
            if not session.selection.matches(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # known only through subscribers: wait for a publisher (its QoS)
            self._subscribe(topic, types, publishers)
        bag = session.bag
        if bag is not None and bag.sink.error is not None:  # a full disk closed it
            with self._control_lock:
                if session.bag is bag:
                    session.stop(': the disk is full')
        self._progress()

    def _raise_threads(self) -> None:
        """Every thread under SCHED_FIFO: the middleware's at rt_priority, the others at 1."""
        if self._rt_priority <= 0:
            return
        step = raise_threads(self._rt_priority, 1)
        if not step.granted:
            self.get_logger().warning(f'real-time priority refused: {step.text}', once=True)
        elif not self._session.priorities:  # the first call raises them; later threads inherit
            self._session.priorities = f'take thread SCHED_FIFO {self._rt_priority}; {step.text}'

    def _subscribe(
        self, topic: str, types: Sequence[str], publishers: Sequence[TopicEndpointInfo]
    ) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'{topic} has several types ({", ".join(types)}): recording {msgtype} only'
            )
        try:
            ensure_registered(self._typestore, msgtype)
            msgdef, type_hash = message_definition(self._typestore, msgtype)
            msg_class = self._msg_class(msgtype)
        except (UnknownTypeError, ImportError, AttributeError, ValueError) as err:
            self._ignored.add(topic)
            self.get_logger().error(f'not recording {topic}: {err}')
            return
        same_type = [p for p in publishers if p.topic_type == msgtype] or list(publishers)
        t = TopicRecord(
            msgtype,
            msgdef,
            type_hash,
            tuple(offered_qos(p) for p in same_type),
            len(publishers) == 1,
        )
        qos = subscription_qos(same_type)
        # Created outside the lock (it takes tens of ms): the takes go on meanwhile.
        sub = self.create_subscription(
            msg_class, topic, never_called, qos, raw=True, callback_group=self._polled
        )
        if not self._session.add(topic, t, sub):
            return
        self.get_logger().info(
            f'recording {topic} ({msgtype}, {qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})'
        )

    @staticmethod
    def _msg_class(msgtype: str) -> type:
        """The Python class of ``pkg/msg/Name`` (its type support), imported on first use."""
        package, kind, name = msgtype.split('/')
        cls: type = getattr(importlib.import_module(f'{package}.{kind}'), name)
        return cls

    # --- taking ----------------------------------------------------------------------
    def _take_thread(self) -> None:
        """The take thread: SCHED_FIFO at rt_priority, then :meth:`Session.take_loop`."""
        if self._rt_priority > 0:
            why = set_fifo_priority(self._rt_priority)
            if why is not None:
                self.get_logger().warning(f'take thread: {why}')
        set_thread_os_name('h4-rec-take')
        self._session.take_loop(self._stop_taking, self._take_failed)

    def _take_failed(self, err: Exception) -> None:
        if not self._session.closed and rclpy.ok():
            self._log.error(f'take failed: {err}')

    # --- progress and stopping -------------------------------------------------------
    def _progress(self) -> None:
        text = self._session.progress()
        if text is not None:
            self.get_logger().info(text)

    def _max_duration_cb(self) -> None:
        self.get_logger().info('max_duration reached: stopping')
        self._stop_timer.cancel()
        self.context.try_shutdown()

    def close(self) -> None:
        """Stop recording: write every queued message, close the bag, log the counts."""
        self._stop_taking.set()
        if self._taker.is_alive() and self._taker is not threading.current_thread():
            self._taker.join(5.0)
        with self._control_lock:
            if self._session.closed:
                return
            self._session.stop()
            self._session.closed = True


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control recorder``."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
