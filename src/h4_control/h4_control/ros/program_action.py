"""The ``/h4/run_program`` action's execution, in the mailbox process.

:func:`run_program` plans a goal's program through the order desk, follows its run in the
loop's snapshots (the feedback, every :data:`PROGRESS_PERIOD` s), stops it on a cancel and
returns its result. See ``doc/nodes.md`` (The controller's mailbox process).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from h4_control.control.program_progress import ProgramProgress
from h4_control.interfaces import Mode
from h4_interfaces.action import RunProgram

if TYPE_CHECKING:
    from h4_control.control.orders import OrderDesk
    from h4_control.control.shared_state import SharedState

__all__ = ["PROGRESS_PERIOD", "run_program"]

PROGRESS_PERIOD = 0.02
"""Seconds between two looks at a running program's progress (its feedback rate)."""


def run_program(handle: Any, desk: OrderDesk, shared: SharedState, logger: Any) -> Any:
    """Plan the program, run it in the loop, report its progress; cancel = the stop.

    Args:
        handle: the action's goal handle (its request is a ``RunProgram`` goal).
        desk: the mailbox's order desk.
        shared: the loop's state in shared memory.
        logger: the node's logger.

    Returns:
        The ``RunProgram`` result; the handle has succeeded, been cancelled or aborted.
    """
    goal = handle.request
    result = RunProgram.Result()
    answer, plan = desk.handle_program(list(goal.waypoints), int(goal.loop))
    if not answer.accepted or plan is None:
        logger.warning(f'program refused: {answer.message}')
        result.message = answer.message
        handle.abort()
        return result
    logger.info(f'program {answer.message}')
    progress = ProgramProgress(plan.waypoint_rows, plan.table.n, desk.config.period)
    feedback = RunProgram.Feedback()
    cancelled = False
    snap = shared.snapshot()
    while True:
        snap = shared.snapshot()
        mine = snap.trajectory_id == answer.move_id
        moving = snap.mode in (Mode.MOVING, Mode.STOPPING)
        if mine and moving:
            run, waypoint, share = progress.update(snap.cycle, snap.path_position)
            feedback.waypoint, feedback.cycle, feedback.progress = waypoint, run, share
            feedback.tracking_error_max = float(snap.tracking_error_max)
            handle.publish_feedback(feedback)
        if handle.is_cancel_requested and not cancelled:
            cancelled = True
            desk.handle_stop()
        if not (moving and mine) and snap.order_ack >= answer.move_id:
            break
        time.sleep(PROGRESS_PERIOD)
    done = snap.mode == Mode.HOLDING and not cancelled
    complete, result.cycle_time_mean, result.cycle_time_min, result.cycle_time_max = (
        progress.summary(snap.cycle, done)
    )
    result.cycles = complete
    result.waypoint = int(feedback.waypoint)
    result.tracking_error_max = float(snap.tracking_error_max)
    if done:
        result.success = True
        result.message = (
            f'done: {complete} runs, cycle {result.cycle_time_mean:.3f} s (mean), '
            f'tracking {result.tracking_error_max * 1e3:.2f} mm'
        )
        handle.succeed()
    elif cancelled:
        result.message = (
            f'cancelled: stopped on the path in run {feedback.cycle}, heading for '
            f'waypoint {feedback.waypoint}'
        )
        handle.canceled()
    else:
        faults = '; '.join(snap.faults) or f'mode {snap.mode.name}'
        result.message = (
            f'stopped in run {feedback.cycle}, heading for waypoint {feedback.waypoint}: {faults}'
        )
        handle.abort()
    logger.info(f'program: {result.message}')
    return result
