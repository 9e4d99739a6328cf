"""Where a running program is, from the loop's snapshots, and how its runs are timed."""

from __future__ import annotations

import pytest

from h4_control.control.planner_start import StartingPlanner
from h4_control.control.program_progress import ProgramProgress
from h4_control.errors import PlanningError


def _two_runs() -> ProgramProgress:
    # 2 runs of 2 waypoints on a table of 41 rows (path positions 0..40), 1 ms a cycle.
    return ProgramProgress([[10.0, 20.0], [30.0, 40.0]], 41, 1e-3)


def test_the_run_and_the_waypoint_follow_the_path_position():
    progress = _two_runs()
    assert progress.update(100, 0.0) == (0, 0, 0.0)
    assert progress.update(115, 15.0) == (0, 1, pytest.approx(15.0 / 40.0))
    assert progress.update(135, 35.0) == (1, 1, pytest.approx(35.0 / 40.0))
    assert progress.update(140, 40.0) == (1, 1, 1.0)


def test_a_run_starts_where_the_path_crosses_its_first_row():
    progress = _two_runs()
    for cycle, position in ((100, 0.0), (115, 15.0), (135, 35.0), (140, 40.0)):
        progress.update(cycle, position)
    # Run 1 starts at row 30, crossed 3/4 of the way from cycle 115 to 135: cycle 130.
    assert progress.cycle_times(140) == pytest.approx([0.030, 0.010])


def test_the_cycle_time_is_the_later_runs_once_a_program_ran_twice():
    progress = _two_runs()
    for cycle, position in ((100, 0.0), (115, 15.0), (135, 35.0), (140, 40.0)):
        progress.update(cycle, position)
    complete, mean, shortest, longest = progress.summary(140, done=True)
    assert complete == 2
    assert (mean, shortest, longest) == (pytest.approx(0.010),) * 3
    complete, mean, shortest, longest = progress.summary(140, done=False)  # stopped in run 1
    assert complete == 1
    assert (mean, shortest, longest) == (pytest.approx(0.030),) * 3


def test_a_program_stopped_in_its_first_run_has_no_cycle_time():
    assert ProgramProgress([[5.0]], 11, 1e-3).summary(5, done=False) == (0, 0.0, 0.0, 0.0)


def test_a_planner_that_failed_to_start_refuses_with_the_reason(monkeypatch):
    from h4_control.control import planner_start

    def refuse(_context):
        raise OSError('no room for a process')

    monkeypatch.setattr(planner_start, 'PlannerProcess', refuse)
    planner = StartingPlanner(None)
    with pytest.raises(PlanningError, match='OSError: no room for a process'):
        planner.describe()
    planner.close()
