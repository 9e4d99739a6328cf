"""The executor side of the controller core: the order handlers, the snapshot's reader.

:class:`ExecutorSide` is the part of :class:`~h4_control.control.core.ControllerCore` that
the service callbacks call (the paper's mailbox "orders"): each handler hands its order to
the core's :class:`~h4_control.control.orders.OrderDesk`, which plans moves and programs and
posts every order to the step's slots; :meth:`ExecutorSide.snapshot` reads the step's latest
state from any thread. The two sides: ``doc/controller.md`` (The core's step).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    from collections.abc import Sequence

    import numpy as np
    from numpy.typing import NDArray

    from h4_control.control.control_law import Gains
    from h4_control.control.orders import OrderDesk
    from h4_control.control.planner_process import Planner
    from h4_control.control.program_planner import ProgramPlan
    from h4_control.control.records import CoreSnapshot, MoveResult, OrderSlots

    FloatArray = NDArray[np.float64]

__all__ = ["ExecutorSide"]


class ExecutorSide:
    """The order handlers and the snapshot of :class:`.ControllerCore`: the service callbacks.

    A part of the core (its base class): the attributes below are the core's.
    """

    planner: Planner
    _desk: OrderDesk
    _slots: OrderSlots
    _last: CoreSnapshot
    _scale_prm: FloatArray

    def close(self) -> None:
        """Release the planner (a planning process ends)."""
        self.planner.close()

    def snapshot(self) -> CoreSnapshot:
        """The latest state written by the real-time step (any thread)."""
        return self._last

    def post_order(self, kind: str, order: NamedTuple) -> None:
        """Hand an order made elsewhere (a mailbox process's desk) to the step's slot ``kind``.

        See :meth:`~.records.OrderSlots.post`.
        """
        self._slots.post(kind, order)

    @property
    def scale_params(self) -> FloatArray:
        """The time-scaling parameters of the step (:func:`~.time_scaling.scale_params`)."""
        return self._scale_prm

    def handle_move(
        self, target: Sequence[float], space: int, duration: float, max_speed: float = 0.0
    ) -> MoveResult:
        """Plan a move from the hold setpoint and hand it to the loop, or refuse it.

        See :meth:`h4_control.control.orders.OrderDesk.handle_move`.

        Args:
            target: x, y, z (m), theta (rad) for ``space`` 0 (Cartesian), q1..q4 (rad) for
                ``space`` 1 (joint).
            space: 0 = Cartesian straight line, 1 = quintic per joint.
            duration: duration (s); 0 = the fastest within the limits.
            max_speed: peak nacelle speed (m/s, Cartesian) or joint speed (rad/s, joint);
                0 = only the motors' limits.

        Returns:
            The :class:`~.records.MoveResult`.
        """
        return self._desk.handle_move(target, space, duration, max_speed)

    def handle_program(
        self, waypoints: Sequence[object], loop: int
    ) -> tuple[MoveResult, ProgramPlan | None]:
        """Plan a program; hand it to the loop as one move (:meth:`.OrderDesk.handle_program`).

        Args:
            waypoints: the program's waypoints.
            loop: runs of the program (0 = once).

        Returns:
            The answer and, when accepted, the plan.
        """
        return self._desk.handle_program(waypoints, loop)

    def handle_stop(self) -> tuple[bool, str]:
        """Stop the move on its path, in the loop (:meth:`.OrderDesk.handle_stop`).

        Returns:
            ``(success, message)``.
        """
        return self._desk.handle_stop()

    def handle_pause(self, paused: bool) -> tuple[bool, str]:
        """Pause or resume the move on its path (:meth:`.OrderDesk.handle_pause`).

        Args:
            paused: True to pause, False to resume.

        Returns:
            ``(success, message)``.
        """
        return self._desk.handle_pause(paused)

    def set_speed_scaling(self, value: float) -> None:
        """The speed override (0..1) of the running move and the next ones.

        Args:
            value: the time scale (dimensionless).

        Raises:
            ParameterError: not a finite number in [0, 1].
        """
        self._desk.set_speed_scaling(value)

    def handle_enable(self, on: bool) -> tuple[bool, str]:
        """Enable (hold the measured pose, clear faults) or disable (zero command).

        See :meth:`h4_control.control.orders.OrderDesk.handle_enable`.

        Args:
            on: True to enable, False to disable.

        Returns:
            ``(success, message)``.
        """
        return self._desk.handle_enable(on)

    def set_gains(self, gains: Gains) -> None:
        """Use new gains from the next cycle on (:meth:`.OrderDesk.set_gains`).

        Args:
            gains: the new gains.

        Raises:
            ParameterError: ``gains`` is not a :class:`~h4_control.control.control_law.Gains`.
        """
        self._desk.set_gains(gains)
