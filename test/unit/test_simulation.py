"""Tests of the offline closed-loop simulation: determinism and the paper's typical move."""

from __future__ import annotations

import math

import numpy as np
import pytest

from h4_control.interfaces import Mode
from h4_control.model.robot_params import load_robot
from h4_control.simulation import (
    CONFIG,
    PAPER_TARGET,
    SimulationResult,
    enable,
    main,
    metrics,
    move,
    simulate,
    typical_move,
)


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG)


@pytest.fixture(scope="module")
def runs(robot) -> dict[str, SimulationResult]:
    return {mode: typical_move(mode, robot=robot) for mode in ("feedforward", "paper")}


def test_deterministic_bit_for_bit(robot, runs):
    again = typical_move("feedforward", robot=robot)
    first = runs["feedforward"]
    for name in SimulationResult._fields:
        if name in ("compute_time", "metrics", "replies", "faults"):
            continue
        np.testing.assert_array_equal(getattr(again, name), getattr(first, name), err_msg=name)
    assert again.replies == first.replies
    assert again.metrics == first.metrics


@pytest.mark.parametrize("mode", ["feedforward", "paper"])
def test_script_runs_through_the_modes_without_faults(runs, mode):
    run = runs[mode]
    assert run.faults == ()
    assert all(r.accepted for r in run.replies), run.replies
    # Mode sequence: DISABLED, IDLE, MOVING (to the start), HOLDING, MOVING, HOLDING.
    changes = [int(run.mode[0])] + [
        int(m) for k, m in enumerate(run.mode[1:], 1) if m != run.mode[k - 1]
    ]
    assert changes == [
        Mode.DISABLED,
        Mode.IDLE,
        Mode.MOVING,
        Mode.HOLDING,
        Mode.MOVING,
        Mode.HOLDING,
    ]
    assert [r.duration for r in run.replies if r.kind == "move"] == [0.2, 0.15]


def test_feedforward_mode_meets_the_goals(runs):
    m = runs["feedforward"].metrics
    assert m.max_position_error <= 1e-3  # goal 1 mm (paper: 15 mm)
    assert m.max_theta_error <= math.radians(0.2)  # goal 0.2 deg (paper: 3 deg)
    assert m.max_true_position_error <= 1e-3
    assert m.max_true_theta_error <= math.radians(0.2)
    # Not trivially zero: the plant is not the nominal model.
    assert m.max_position_error > 1e-5


def test_paper_mode_is_near_the_paper(runs):
    m = runs["paper"].metrics
    # Stated bound: twice the paper's 15 mm, and the paper's 3 deg (about 21 mm, 1.9 deg).
    assert m.max_position_error <= 30e-3
    assert m.max_theta_error <= math.radians(3.0)
    # Much worse than with feedforward: the cascade alone lags the fast move.
    assert m.max_position_error > 5.0 * runs["feedforward"].metrics.max_position_error


@pytest.mark.parametrize(
    ("mode", "tolerance", "theta_tolerance"),
    [("feedforward", 1e-4, math.radians(0.02)), ("paper", 5e-3, math.radians(0.5))],
)
def test_the_move_ends_at_rest_at_the_target(runs, mode, tolerance, theta_tolerance):
    run = runs[mode]
    np.testing.assert_allclose(run.x_desired[-1], PAPER_TARGET, atol=1e-9)
    assert run.mode[-1] == Mode.HOLDING
    m = run.metrics
    assert m.final_position_error <= tolerance
    assert m.final_theta_error <= theta_tolerance
    assert m.final_speed <= 0.05 * m.peak_speed
    # The true motion reaches the planned speed.
    assert m.peak_speed == pytest.approx(2.69, rel=0.05)


def test_metrics_window(runs):
    run = runs["feedforward"]
    whole = metrics(run)
    assert whole.max_position_error >= run.metrics.max_position_error
    empty = metrics(run, 10.0, 11.0)
    assert math.isnan(empty.max_position_error)


def test_orders_at_their_cycle_and_refusals_are_recorded(robot):
    run = simulate(
        [
            enable(0.003),
            move(0.001, PAPER_TARGET, duration=0.2),
            move(0.005, PAPER_TARGET, duration=0.01),
        ],
        0.02,
        robot=robot,
    )
    first, second, third = run.replies
    assert (first.kind, first.cycle, first.accepted) == ("move", 1, False)
    assert first.message.startswith("disabled")
    assert (second.kind, second.cycle, second.accepted) == ("enable", 3, True)
    assert not third.accepted
    assert "minimum feasible duration" in third.message
    assert run.mode[2] == Mode.DISABLED
    assert run.mode[3] == Mode.IDLE
    assert np.all(run.mode[3:] == Mode.IDLE)


def test_main_prints_the_table(capsys):
    assert main([]) == 0
    out = capsys.readouterr().out
    assert "paper (2001)" in out
    assert "feedforward" in out
    assert "goal" in out
