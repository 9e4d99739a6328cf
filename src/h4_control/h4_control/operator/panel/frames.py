"""What the panel knows of the controller, and the frames its page gets of it.

:class:`PanelFrames` gathers the /h4/state samples (read from their bytes through
:data:`STATE_VIEW`, no message object each), the /h4/get_state answers, the loop statistics,
the controller's parameters and the recorder's status; :meth:`PanelFrames.publish` makes a
frame of them at the frame rate, :meth:`PanelFrames.frame` gives it to each page with the
plot rows it has not seen. No rclpy here: the node (:mod:`h4_control.ros.nodes.panel`)
feeds it. More: ``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.operator.formatting import controller_state_record, loop_stats_record
from h4_control.operator.panel.drawing import robot_drawing, view_boxes
from h4_control.operator.panel.history import TrackingHistory
from h4_control.ros import names, wire

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from h4_interfaces.msg import ControllerState
    from h4_interfaces.srv import GetState
    from h4_kinematics import H4Geometry

__all__ = [
    "PAGE_FIELDS",
    "STATE_VIEW",
    "X_DESIRED",
    "PanelFrames",
    "SampleView",
    "X",
    "finite",
    "page_fields",
    "plain",
]

PARAMS_EVERY = 2.0  # s between parameter refreshes while the controller answers
VIEWED_FOR = 2.0  # s a page counts as open after the last frame it took
# The wire layout of ControllerState (h4_control.ros.wire, which has an encoder only; the test
# of the panel checks this view against it): stamp at byte 4, then from byte 28 the seven
# float64[4] arrays q, q_desired, qd, qd_desired, x, x_desired, voltage.
STATE_VIEW = np.dtype(
    {
        'names': ['sec', 'nanosec', 'cycle', 'mode', 'arrays', 'timing'],
        'formats': ['<i4', '<u4', '<u8', 'u1', ('<f8', (7, 4)), ('<f8', 3)],
        'offsets': [4, 8, 12, 20, 28, 252],
        'itemsize': wire.CONTROLLER_STATE_SIZE,
    }
)
X, X_DESIRED = 4, 5  # rows of 'arrays'
CONTROLLER = names.absolute(names.CONTROLLER_NODE)
_ARRAYS = ('q', 'q_desired', 'qd', 'qd_desired', 'x', 'x_desired', 'voltage')
PAGE_FIELDS = (
    'stamp',
    'cycle',
    'mode',
    'mode_code',
    'q',
    'x',
    'x_desired',
    'voltage',
    'tool_angle',
)  # what the page shows of a state record: the rest is not sent


class _Stamp(NamedTuple):
    sec: int
    nanosec: int


class SampleView:
    """One /h4/state sample read from its bytes, with the fields of a ControllerState.

    What :func:`~h4_control.operator.formatting.controller_state_record` reads: ``stamp``,
    ``cycle``, ``mode``, the seven arrays, ``lateness``, ``compute_time``.
    """

    def __init__(self, row: np.void) -> None:
        self.stamp = _Stamp(int(row['sec']), int(row['nanosec']))
        self.cycle = int(row['cycle'])
        self.mode = int(row['mode'])
        arrays = row['arrays']
        for k, name in enumerate(_ARRAYS):
            setattr(self, name, arrays[k].tolist())
        self.lateness, self.compute_time, self.speed_scale = (float(v) for v in row['timing'])


def finite(value: float) -> float | None:
    """``value``, or None when it is not finite (JSON has no NaN)."""
    return value if math.isfinite(value) else None


def page_fields(record: dict[str, Any]) -> dict[str, Any]:
    """The fields of a state record the page shows (:data:`PAGE_FIELDS`)."""
    return {k: record[k] for k in PAGE_FIELDS}


def plain(value: Any) -> Any:
    """A parameter value JSON can carry (non-finite floats as None)."""
    if isinstance(value, float):
        return finite(value)
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


class PanelFrames:
    """The panel's view of the graph, and its frames for the pages (shared by its threads).

    Each value is replaced whole and read without a lock; the frame counter (``tick``) and
    its condition wake the pages' event streams.

    Args:
        geometry: the robot's design, drawn on the page.
        rate: frames a second (Hz).
        source: where the state comes from, ``'polled'`` or ``'service'``.
        window: plotted history (s).
        timeout: time without news before the controller counts as gone (s).
        query_every: with the polled state, time between /h4/get_state queries while a page
            is open (s).
    """

    def __init__(
        self,
        geometry: H4Geometry,
        *,
        rate: float,
        source: str,
        window: float,
        timeout: float,
        query_every: float,
    ) -> None:
        self.rate = rate
        self.source = source
        self.timeout = timeout
        self.query_every = query_every
        self.history = TrackingHistory(window=window)
        # The robot drawn on the page: the design's skeleton, the last Cartesian target sent.
        self.geometry = geometry
        self.views = view_boxes(geometry)
        self.target: list[float] | None = None
        self._lock = threading.Lock()
        self._tick = 0
        self._tick_changed = threading.Condition(self._lock)
        self.base: dict[str, Any] = {}
        self.state: ControllerState | SampleView | None = None
        self.state_at = -math.inf  # monotonic s of the newest state
        self.faults: list[str] | None = None
        self.faults_at = -math.inf
        self.fresh_samples: bool | None = None  # the last get_state: qd known (a fresh sample)
        self.loop_stats: dict[str, Any] | None = None
        self.mode: int | None = None  # of the newest sample
        self.mode_changed = False
        self.viewed_at = -math.inf  # monotonic s of the last frame a page took
        self.params: list[dict[str, Any]] = []
        self.params_version = 0
        self.params_at = -math.inf
        self.recording: dict[str, Any] = {'available': False, 'message': 'not checked yet'}

    # --- what comes in -------------------------------------------------------------------
    def take(self, raws: Sequence[bytes], now: float) -> None:
        """Take serialized /h4/state samples (in order, each :data:`STATE_VIEW` long)."""
        if not raws:
            return
        v = np.frombuffer(b''.join(raws), dtype=STATE_VIEW)
        t = v['sec'] + v['nanosec'] * 1e-9
        self.history.add_many(t, v['arrays'][:, X], v['arrays'][:, X_DESIRED])
        modes = v['mode']
        if self.mode is None or (modes != self.mode).any():
            self.mode_changed = True
        self.mode = int(modes[-1])
        self.state = SampleView(v[-1])
        self.state_at = now

    def show(self, state: ControllerState, now: float) -> None:
        """Take one state message: the newest state, and a sample of the plot."""
        self.history.add(state.stamp.sec + state.stamp.nanosec * 1e-9, state.x, state.x_desired)
        self.state = state
        self.state_at = now

    def answered(self, response: GetState.Response, now: float) -> None:
        """Take a /h4/get_state response: faults, loop statistics, whether samples come."""
        self.faults = list(response.faults)
        self.faults_at = now
        self.loop_stats = loop_stats_record(response.loop_stats)
        s = response.state
        self.fresh_samples = all(math.isfinite(v) for v in s.qd)
        if self.source == 'service':
            self.show(s, now)
        elif now - self.state_at > self.timeout:
            # /h4/state is silent (a lockstep controller without samples does not cycle): show
            # the state the controller answers, never the last one of a controller now gone.
            self.state = s

    def set_params(self, params: list[dict[str, Any]]) -> None:
        """Take the controller's parameters as the page lists them (read just now)."""
        self.params_at = time.monotonic()
        if params != self.params:
            self.params = params
            self.params_version += 1

    # --- what to ask for -----------------------------------------------------------------
    def viewed(self, now: float) -> bool:
        """Whether a page took a frame lately (only a page that is open needs the details)."""
        return now - self.viewed_at < VIEWED_FOR

    def query_due(self, now: float, sent_at: float) -> bool:
        """Whether to ask /h4/get_state now (the last query was sent at ``sent_at``, s).

        Each query costs the controller a callback in its executor thread, which competes
        with its loop for the GIL: with the polled state the panel asks only when the mode
        changed (a fault comes with a mode), and now and then while a page is open.
        """
        if self.source == 'service':
            return now - sent_at >= 1.0 / self.rate
        if self.mode_changed:
            self.mode_changed = False
            return True
        return self.viewed(now) and now - sent_at >= self.query_every

    def controller_up(self) -> bool:
        """Whether the newest frame says the controller answers."""
        up: bool = self.base.get('controller', {}).get('up', False)
        return up

    def params_due(self, now: float) -> bool:
        """Whether to read the controller's parameters again (an open page, or none yet)."""
        return (self.viewed(now) or not self.params) and now - self.params_at >= PARAMS_EVERY

    # --- the frames ----------------------------------------------------------------------
    def status(
        self,
        now: float,
        record: dict[str, Any] | None,
        enable_ready: Callable[[], bool],
        state_ready: Callable[[], bool],
    ) -> dict[str, Any]:
        """Whether the controller answers, and whether it has encoder samples (``samples``).

        A controller that answers but has no fresh encoder sample (its ``qd`` is unknown: none
        received yet, or none for longer than its stale limit) cannot be enabled: the page
        says so rather than offer an enable that would be refused. ``enable_ready`` and
        ``state_ready`` tell whether /h4/enable and /h4/get_state are there.
        """
        age = now - max(self.state_at, self.faults_at)
        if age <= self.timeout:
            unknown_qd = record is not None and any(v is None for v in record['qd'])
            if unknown_qd or self.fresh_samples is False:
                return {
                    'up': True,
                    'samples': False,
                    'message': (
                        'the controller answers but has no fresh encoder sample (is the drive'
                        f' running, on this ROS_DOMAIN_ID?): {names.absolute(names.ENABLE)}'
                        ' is refused until it has'
                    ),
                }
            if not enable_ready():  # its mailbox process still starting
                return {
                    'up': True,
                    'samples': False,
                    'message': (
                        'the controller runs but its services are not up yet'
                        f' ({names.absolute(names.ENABLE)} is not available)'
                    ),
                }
            return {'up': True, 'samples': True, 'message': 'the controller answers'}
        seen = 'never' if math.isinf(age) else f'not for {age:.1f} s'
        ready = state_ready()
        return {
            'up': False,
            'message': (
                f'the controller does not answer: /h4/state {seen};'
                f' {names.absolute(names.GET_STATE)}'
                f' {"does not respond" if ready else "is not available"}'
                f' (is {CONTROLLER} running on this ROS_DOMAIN_ID?)'
            ),
        }

    def publish(
        self, now: float, enable_ready: Callable[[], bool], state_ready: Callable[[], bool]
    ) -> None:
        """Make the frame of now and wake the pages' streams (arguments: :meth:`status`)."""
        state = self.state
        record = controller_state_record(state) if state is not None else None
        status = self.status(now, record, enable_ready, state_ready)
        up = status['up']
        base = {
            'time': time.time(),
            'rate': self.rate,
            'source': self.source,
            'controller': status,
            'state': page_fields(record) if record is not None and up else None,
            'faults': self.faults if up else None,
            'loop_stats': self.loop_stats if up else None,
            'recording': self.recording,
            'robot': robot_drawing(self.geometry, record if up else None, self.target),
            'views': self.views,
        }
        with self._tick_changed:
            self._tick += 1
            base['tick'] = self._tick
            self.base = base
            self._tick_changed.notify_all()

    def wait_tick(self, last: int, timeout: float) -> int:
        """Block until a frame newer than ``last`` was made, or ``timeout`` (s) passed."""
        with self._tick_changed:
            self._tick_changed.wait_for(lambda: self._tick != last, timeout)
            return self._tick

    def frame(self, cursor: int, params_version: int) -> dict[str, Any]:
        """The newest frame, with the plot rows after ``cursor`` and changed parameters."""
        self.viewed_at = time.monotonic()
        frame = dict(self.base)
        new_cursor, rows = self.history.since(cursor)
        frame['cursor'] = new_cursor
        frame['rows'] = [[r.t, r.position_error, r.theta_error, finite(r.speed)] for r in rows]
        frame['window'] = self.history.window
        version = self.params_version
        frame['params_version'] = version
        if version != params_version:
            frame['params'] = self.params
        return frame

    def wake(self) -> None:
        """Wake the pages' streams without a frame (the server is closing)."""
        with self._tick_changed:
            self._tick += 1
            self._tick_changed.notify_all()
