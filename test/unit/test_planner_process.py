"""Planning in the caller's thread and in a process of its own: the same answers."""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time

import numpy as np
import pytest

from h4_control.control.core import ControllerCore
from h4_control.control.planner_process import Planner, PlannerProcess, plan_here
from h4_control.errors import OutOfWorkspaceError, PlanningError
from h4_control.interfaces import Space
from h4_control.model.robot_params import load_robot
from h4_control.simulation import CONFIG, PAPER_START, PAPER_TARGET

MOVE = {"start_x": None, "margin": 0.8, "dt": 1e-3}


@pytest.fixture(scope="module")
def planners():
    robot = load_robot(CONFIG)
    context = ControllerCore(robot).planner.context
    child = PlannerProcess(context)
    yield Planner(context), child, robot
    child.close()


def _start_q(robot) -> np.ndarray:
    return robot.kin.inverse(np.array(PAPER_START))


def test_a_move_planned_in_the_child_equals_the_one_planned_here(planners):
    here, child, robot = planners
    q0 = _start_q(robot)
    a = here.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE)
    b = child.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE)
    assert child.pid is not None
    assert child.pid != os.getpid()
    assert b.duration == a.duration
    for name in ("q", "qd", "qdd", "tau_ff", "x"):
        np.testing.assert_array_equal(getattr(b.table.table, name), getattr(a.table.table, name))


def test_the_plan_carries_its_time_scaling_terms_from_the_child(planners):
    here, child, robot = planners
    q0 = _start_q(robot)
    a = here.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.0, max_speed=2.0, **MOVE)
    b = child.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.0, max_speed=2.0, **MOVE)
    assert a.peak_speed <= 2.0 * (1 + 1e-6)  # max_speed reaches the planner
    assert a.path is not None
    assert b.path is not None
    assert a.path.shape == (a.table.n, 8, 4)
    np.testing.assert_array_equal(a.path[:, 0], a.table.table.q)
    np.testing.assert_array_equal(b.path, a.path)


def test_a_refusal_in_the_child_comes_back_as_the_same_error(planners):
    here, child, robot = planners
    q0 = _start_q(robot)
    far = [5.0, 0.0, -0.35, 0.0]
    with pytest.raises(OutOfWorkspaceError) as mine:
        here.move(q0, far, Space.CARTESIAN, 0.0, **MOVE)
    with pytest.raises(OutOfWorkspaceError) as theirs:
        child.move(q0, far, Space.CARTESIAN, 0.0, **MOVE)
    assert str(theirs.value) == str(mine.value)
    with pytest.raises(PlanningError, match="space"):
        child.move(q0, PAPER_TARGET, 7, 0.0, **MOVE)


def test_the_child_ignores_sigint(planners):
    _here, child, robot = planners
    assert child.pid is not None
    os.kill(child.pid, signal.SIGINT)  # a Ctrl-C reaches the whole process group
    time.sleep(0.2)
    assert child.move(_start_q(robot), PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE).duration > 0


def test_a_dead_child_refuses_one_request_with_the_reason_then_is_replaced():
    robot = load_robot(CONFIG)
    child = PlannerProcess(ControllerCore(robot).planner.context)
    try:
        first = child.pid
        assert first is not None
        os.kill(first, signal.SIGKILL)
        time.sleep(0.2)
        q0 = _start_q(robot)
        with pytest.raises(PlanningError, match="planning process ended"):
            child.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE)
        assert child.move(q0, PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE).duration > 0
        assert child.pid not in (None, first)
    finally:
        child.close()


def test_closing_ends_the_child_and_refuses_later_requests():
    robot = load_robot(CONFIG)
    child = PlannerProcess(ControllerCore(robot).planner.context)
    pid = child.pid
    child.close()
    assert pid is not None
    assert not os.path.exists(f"/proc/{pid}")
    with pytest.raises(PlanningError, match="closed"):
        child.move(_start_q(robot), PAPER_TARGET, Space.CARTESIAN, 0.15, **MOVE)


def test_closing_the_core_ends_its_planning_process():
    core = ControllerCore(load_robot(CONFIG), planner=PlannerProcess)
    assert isinstance(core.planner, PlannerProcess)
    pid = core.planner.pid
    assert pid is not None
    assert os.path.exists(f"/proc/{pid}")
    core.close()
    assert core.planner.pid is None
    assert not os.path.exists(f"/proc/{pid}")


def test_an_unknown_plan_is_refused_with_the_known_ones(planners):
    here, child, _robot = planners
    with pytest.raises(PlanningError, match=r"unknown plan 'turn' \(known: move, program\)"):
        plan_here(here.context, "turn")
    with pytest.raises(PlanningError, match="unknown plan 'turn'"):
        child._plan("turn")  # the child answers with the same refusal


def test_the_child_runs_under_the_default_policy_even_from_a_real_time_thread():
    context = ControllerCore(load_robot(CONFIG)).planner.context
    made: list[PlannerProcess] = []

    def start() -> None:  # as the node does: from a thread that may run SCHED_FIFO 1
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        made.append(PlannerProcess(context))

    thread = threading.Thread(target=start)
    thread.start()
    thread.join()
    (child,) = made
    try:
        assert child.pid is not None
        assert os.sched_getscheduler(child.pid) == os.SCHED_OTHER
        assert child.describe().endswith("(default policy)")  # and it started there
    finally:
        child.close()
