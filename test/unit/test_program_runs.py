"""A program's run cut into legs and cycles, checked against the offline simulation's plan."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from h4_control.analysis.bag_series import StateSeries
from h4_control.analysis.moves import nacelle_kinematics
from h4_control.analysis.program_figure import path_figure
from h4_control.analysis.program_runs import (
    cycles_table,
    find_program_runs,
    legs_table,
    run_dict,
)
from h4_control.control.cycle import standard_cycle
from h4_control.interfaces import Mode
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.program_simulation import ProgramRun, simulate_program

COUNT = 3


def _state(run: ProgramRun) -> StateSeries:
    r = run.result
    n = r.t.size
    return StateSeries(
        t=r.t.copy(),
        cycle=np.arange(n, dtype=np.uint64),
        mode=r.mode.astype(np.uint8),
        q=r.q,
        q_desired=r.q_desired,
        qd=r.qd,
        qd_desired=r.qd_desired,
        x=r.x,
        x_desired=r.x_desired.copy(),
        voltage=r.voltage,
        lateness=np.zeros(n),
        compute_time=r.compute_time,
    )


@pytest.fixture(scope="module", params=[0.0, 0.02], ids=["no-dwell", "dwell-20ms"])
def simulated(request):
    robot = load_robot(default_robot_file())
    program = standard_cycle(robot.kin.geometry, dwell=request.param, count=COUNT)
    run = simulate_program(program, robot=robot, payload_mass=0.1, settle=0.02)
    state = _state(run)
    return run, state, nacelle_kinematics(state)


@pytest.mark.parametrize("with_vacuum", [True, False], ids=["vacuum", "rests"])
def test_legs_and_cycles_match_the_plan(simulated, with_vacuum):
    run, state, kin = simulated
    vacuum = (run.result.t, run.vacuum) if with_vacuum else None
    (found,) = find_program_runs(state, kin, vacuum)
    plan, k0, dt = run.plan, run.start_cycle, 1e-3
    assert found.cycles_by == ("vacuum" if with_vacuum else "rests")
    assert not found.stopped
    # Each leg starts and ends at the plan's rows (the stops without a dwell included).
    assert len(found.legs) == len(plan.legs) == 2 * COUNT
    for leg, planned in zip(found.legs, plan.legs, strict=True):
        assert leg.t_start == pytest.approx((k0 + planned.first_row) * dt, abs=2e-3)
        assert leg.t_end == pytest.approx((k0 + planned.last_row) * dt, abs=2e-3)
        assert leg.duration == pytest.approx(planned.duration, abs=2e-3)
        assert leg.peak_speed_desired == pytest.approx(planned.peak_speed, rel=0.05)
        assert leg.max_position_error < 1e-3
        assert not leg.stopped
    # One cycle per run of the program, each as long as the plan's, two legs each.
    starts = [*plan.waypoint_rows[:, 0].tolist(), plan.table.n - 1]
    assert len(found.cycles) == COUNT
    for cycle, (a, b) in zip(found.cycles, itertools.pairwise(starts), strict=True):
        assert cycle.complete
        assert cycle.t_start == pytest.approx((k0 + a) * dt, abs=2e-3)
        assert cycle.cycle_time == pytest.approx((b - a) * dt, abs=2e-3)
        assert cycle.cycle_time == pytest.approx(plan.cycle_time, abs=3e-3)
        assert len(cycle.legs) == 2
    stats = found.cycle_time_stats()
    assert stats is not None
    assert stats["count"] == COUNT
    assert stats["mean"] == pytest.approx(plan.cycle_time, abs=2e-3)
    assert stats["min"] <= stats["mean"] <= stats["max"]
    assert found.max_position_error == pytest.approx(
        max(c.max_position_error for c in found.cycles), abs=1e-9
    )


def test_a_single_leg_is_a_move_not_a_program(simulated):
    run, state, kin = simulated
    first = run.plan.legs[0]
    mode = np.full_like(state.mode, int(Mode.HOLDING))
    k0 = run.start_cycle
    mode[k0 + first.first_row : k0 + first.last_row] = int(Mode.MOVING)
    assert find_program_runs(state._replace(mode=mode), kin) == []


def test_a_cancelled_run_ends_with_a_partial_cycle(simulated):
    run, state, kin = simulated
    k0 = run.start_cycle
    leg = run.plan.legs[-2]  # stopped mid-way through the last cycle's first leg
    s = k0 + (leg.first_row + leg.last_row) // 2
    xd = state.x_desired.copy()
    mode = state.mode.copy()
    xd[s:] = xd[s]  # the desired pose halts there (a brake of a few samples, at rest)
    mode[s : s + 20] = int(Mode.STOPPING)
    mode[s + 20 :] = int(Mode.HOLDING)
    stopped_state = state._replace(x_desired=xd, mode=mode)
    kin = nacelle_kinematics(stopped_state)
    (found,) = find_program_runs(stopped_state, kin, (run.result.t, run.vacuum))
    assert found.stopped
    assert found.legs[-1].stopped
    assert len(found.legs) == 2 * COUNT - 1
    assert [c.complete for c in found.cycles] == [True] * (COUNT - 1) + [False]
    stats = found.cycle_time_stats()
    assert stats is not None
    assert stats["count"] == COUNT - 1
    assert stats["mean"] == pytest.approx(run.plan.cycle_time, abs=2e-3)
    # Without the vacuum, the repeat of the rests gives the same cycles.
    (by_rests,) = find_program_runs(stopped_state, kin)
    assert [c.legs for c in by_rests.cycles] == [c.legs for c in found.cycles]


def test_tables_json_and_figure(simulated, tmp_path):
    run, state, kin = simulated
    (found,) = find_program_runs(state, kin, (run.result.t, run.vacuum))
    text = cycles_table(found)
    assert f"over {COUNT} complete cycle(s)" in text
    assert len(legs_table(found).splitlines()) == 1 + 2 * COUNT
    assert cycles_table(found, markdown=True).startswith("| cycle |")
    info = run_dict(found)
    assert len(info["legs"]) == 2 * COUNT  # type: ignore[arg-type]
    fig = path_figure(state, kin, found)
    assert len(fig.axes) == 3  # x-y, x-z and the speed colour bar
    path = tmp_path / "path.png"
    fig.savefig(path, format="png")
    assert path.stat().st_size > 10_000


def test_h4_analyze_prints_the_cycles_and_draws_the_path(simulated, tmp_path, capsys):
    from h4_control.analysis.analyze_command import main
    from h4_control.analysis.program_bag import write_program_bag

    run, _, _ = simulated
    bag = write_program_bag(tmp_path / "bag", run)
    assert main([str(bag), "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "program run 1:" in out
    assert f"over {COUNT} complete cycle(s): mean {run.plan.cycle_time * 1e3:.1f} ms" in out
    assert (tmp_path / "out" / "program_path.png").stat().st_size > 10_000
    summary = (tmp_path / "out" / "summary.json").read_text()
    assert '"programs"' in summary
