"""Where moves are planned: in the caller's thread, or in a process of its own.

:class:`Planner` plans in the caller's thread (the offline simulation); :class:`PlannerProcess`
plans in a child interpreter (``python -m h4_control.control.planner_process``) with its own GIL, so
that planning never holds the GIL of the 1 kHz loop's process. Both answer alike: a
:class:`~h4_control.control.planner.Plan`, or the planner's own
:class:`~h4_control.errors.PlanningError`. Why, and how the child starts and ends:
``doc/planning.md`` (The planning process).
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

from h4_control.child_processes import children_at_default_policy
from h4_control.control.planner import Limits, Plan, plan_move
from h4_control.control.program_planner import plan_program, program_path_terms
from h4_control.control.records import ProgramPlanWithPath
from h4_control.control.time_scaling import path_terms
from h4_control.errors import PlanningError
from h4_control.interfaces import Space

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from h4_control.control.trajectory import InverseDynamics, Kinematics

__all__ = [
    "PLANS",
    "Planner",
    "PlannerProcess",
    "PlanningContext",
    "ProgramPlanWithPath",
    "plan_here",
]


@dataclass(frozen=True)
class PlanningContext:
    """What planning a move needs from the robot.

    Attributes:
        kin: the kinematic model.
        inverse_dynamics: the nominal model's joint torques ``tau(q, qd, qdd, x)`` (N·m).
        limits: the resolved motor and workspace limits.
    """

    kin: Kinematics
    inverse_dynamics: InverseDynamics
    limits: Limits


class Planner:
    """Plans in the caller's thread.

    Args:
        context: the robot models and limits.
    """

    def __init__(self, context: PlanningContext) -> None:
        self.context = context

    def move(
        self,
        start_q: ArrayLike,
        target: ArrayLike,
        space: int | Space,
        duration: float,
        *,
        start_x: ArrayLike | None,
        margin: float,
        dt: float,
        max_speed: float = 0.0,
    ) -> Plan:
        """:func:`~h4_control.control.planner.plan_move` from ``start_q`` (rad) to ``target``.

        The plan carries its path samples with the torque terms of time scaling
        (:attr:`~h4_control.control.planner.Plan.path`).

        Raises:
            PlanningError: the move is refused, with the reason.
        """
        plan: Plan = self._plan(
            "move",
            start_q,
            target,
            space,
            duration,
            start_x=start_x,
            margin=margin,
            dt=dt,
            max_speed=max_speed,
        )
        return plan

    def program_plan(
        self,
        waypoints: Any,
        start_q: ArrayLike,
        *,
        start_x: ArrayLike | None,
        margin: float,
        dt: float,
        payload_mass: float,
        loop: int,
    ) -> ProgramPlanWithPath:
        """:func:`~h4_control.control.program_planner.plan_program` from ``start_q`` (rad).

        Raises:
            PlanningError: the program is refused, with the waypoint and the reason.
        """
        plan: ProgramPlanWithPath = self._plan(
            "program",
            waypoints,
            start_q,
            start_x=start_x,
            margin=margin,
            dt=dt,
            payload_mass=payload_mass,
            loop=loop,
        )
        return plan

    def _plan(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Make the plan ``name`` ("move", "program") with these arguments."""
        return plan_here(self.context, name, *args, **kwargs)

    def describe(self) -> str:
        """Where the planning runs, for the node's log."""
        return "planning in the caller's thread"

    def close(self) -> None:
        """Nothing to release."""


class PlannerProcess(Planner):
    """Plans in a child process: the planning never holds the caller's GIL.

    One request at a time (a lock serialises the callers). When the child has died, the
    request that finds it so is refused with the reason and a new child is started for the
    next one.

    Args:
        context: the robot models and limits (sent to the child once).
    """

    def __init__(self, context: PlanningContext) -> None:
        super().__init__(context)
        self._lock = threading.Lock()
        self._conn: Connection | None = None
        self._process: subprocess.Popen[bytes] | None = None
        self._closed = False
        self._setup = ""
        with self._lock:
            self._start()

    def _start(self) -> None:
        """Start the child and wait until it is ready (the lock held)."""
        ours, theirs = socket.socketpair()
        with children_at_default_policy():  # never SCHED_FIFO: doc/planning.md
            process = subprocess.Popen(
                [sys.executable, "-m", __name__, str(theirs.fileno())],
                pass_fds=(theirs.fileno(),),
                stdin=subprocess.DEVNULL,
                env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)},
            )
        theirs.close()  # the child holds the only other end: it sees EOF when we go
        self._conn, self._process = Connection(ours.detach()), process
        self._setup = self._request("setup", self.context)

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return None if self._process is None else self._process.pid

    def _plan(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Make the plan in the child."""
        return self._call(name, *args, **kwargs)

    def describe(self) -> str:
        """Where the planning runs, for the node's log."""
        return f"planning in process {self.pid} ({self._setup})"

    def _call(self, name: str, *args: Any, **kwargs: Any) -> Any:
        with self._lock:
            if self._closed:
                msg = "the planning process is closed"
                raise PlanningError(msg)
            if self._conn is None:  # the previous child died: a new one for this request
                self._start()
            return self._request(name, *args, **kwargs)

    def _request(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Send one request and wait for its answer (the lock held)."""
        assert self._conn is not None
        try:
            self._conn.send((name, args, kwargs))
            ok, value = self._conn.recv()
        except (EOFError, OSError) as err:
            code = None if self._process is None else self._process.poll()
            self._discard()
            msg = (
                f"the planning process ended (exit code {code}, {type(err).__name__}):"
                " the next request starts a new one"
            )
            raise PlanningError(msg) from err
        if ok:
            return value
        raise value

    def _discard(self) -> None:
        if self._conn is not None:
            self._conn.close()
        if self._process is not None:
            try:
                self._process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(timeout=2.0)
        self._conn = self._process = None

    def close(self) -> None:
        """End the child (it exits when its pipe closes) and wait for it."""
        with self._lock:
            self._closed = True
            self._discard()


PLANS = ("move", "program")
"""The plans a planner makes."""


def plan_here(context: PlanningContext, name: str, *args: Any, **kwargs: Any) -> Any:
    """Make the plan ``name`` ("move") in this thread.

    That is :func:`~h4_control.control.planner.plan_move` with the context's models and
    limits, then ``args`` and ``kwargs``, and the plan's path samples for time scaling
    (:func:`~h4_control.control.time_scaling.path_terms`, computed here, off the loop's
    process when this runs in the planning process).

    Raises:
        PlanningError: the plan is refused, with the reason (or ``name`` is unknown).
    """
    models = (context.kin, context.inverse_dynamics, context.limits)
    if name == "move":
        plan = plan_move(*models, *args, **kwargs)
        return plan._replace(path=path_terms(plan.table, context.inverse_dynamics))
    if name == "program":
        program = plan_program(*models, *args, **kwargs)
        return ProgramPlanWithPath(program, program_path_terms(program, context.inverse_dynamics))
    msg = f"unknown plan {name!r} (known: {', '.join(PLANS)})"
    raise PlanningError(msg)


def _serve(conn: Connection) -> None:
    """The child's loop: one request in, one answer out, until the pipe closes."""
    context: PlanningContext | None = None
    while True:
        try:
            name, args, kwargs = conn.recv()
        except (EOFError, OSError):  # the node closed the pipe, or its process died
            return
        try:
            if name == "setup":  # the context, once
                (context,) = args
                value: object = _default_policy()
            elif context is not None:
                value = plan_here(context, name, *args, **kwargs)
            else:
                conn.send((False, PlanningError("the planning process has no context yet")))
                continue
            conn.send((True, value))
        except Exception as err:  # refusals and internal errors alike go back to the caller
            conn.send((False, _sendable(err)))


def _default_policy() -> str:
    """Run under the default policy; say so, and whether the child started under another.

    :meth:`PlannerProcess._start` starts the child under the default policy; a child that
    another caller started under SCHED_FIFO leaves it here, after its start-up.
    """
    try:
        started = os.sched_getscheduler(0)
        if started == os.SCHED_OTHER:
            return "default policy"
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError) as err:
        return f"the policy of the node's thread: the default policy refused ({err})"
    return f"default policy since its setup; it started under policy {started}"


def _sendable(err: Exception) -> Exception:
    """``err`` if it survives pickling, otherwise a PlanningError with its text."""
    try:
        pickle.loads(pickle.dumps(err))
    except Exception:
        return PlanningError(f"{type(err).__name__}: {err}")
    return err


if __name__ == "__main__":  # the child: python -m h4_control.control.planner_process FD
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _serve(Connection(int(sys.argv[1])))
