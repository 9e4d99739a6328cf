"""Bag analysis on a synthetic run: two quintic moves with a known tracking error injected."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('rosbags')
pytest.importorskip('matplotlib')

from rosbags.rosbag2 import StoragePlugin, Writer

from h4_control.analysis.analyze_command import main as analyze_main
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.moves import (
    CUT,
    DONE,
    PAPER_TYPICAL_MOVE,
    G,
    analyze_moves,
    local_poly_derivatives,
    measured_cycles,
    moving_intervals,
)
from h4_control.analysis.report import analyze, write_report
from h4_control.errors import BagError, MissingTopicError
from h4_control.interfaces import STATE_ROW_NAMES, Mode
from h4_control.recording.typestore import h4_typestore, new_message

STATE = 'h4_interfaces/msg/ControllerState'
ENC = 'h4_interfaces/msg/EncoderCounts'
VACUUM_ON = (700, 900)  # the encoder samples that echo the vacuum on
LOOP = 'h4_interfaces/msg/LoopStats'
TIME = 'builtin_interfaces/msg/Time'
PERIOD = 0.001  # s
T0_NS = 1_700_000_000_000_000_000
IDLE, MOVING, HOLDING = 1, 2, 3
POS_ERR = 0.012  # m, injected peak position error (at mid-move)
THETA_ERR = 0.04  # rad
JOINT_ERR = 0.02  # rad
ERR_DIR = np.array([2.0, -1.0, 2.0]) / 3.0  # unit vector
START = np.array(PAPER_TYPICAL_MOVE.start)
END = np.array(PAPER_TYPICAL_MOVE.end)
MID = np.array([0.05, -0.05, -0.45, 0.1])
# (start time s, duration s, from, to)
MOVES = ((0.200, 0.150, START, END), (0.600, 0.300, END, MID))
T_TOTAL = 1.1  # s


def quintic(tau):
    """s, ds/dtau, d2s/dtau2 of the 10-15-6 quintic, tau in [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return (
        10 * tau**3 - 15 * tau**4 + 6 * tau**5,
        30 * tau**2 - 60 * tau**3 + 30 * tau**4,
        60 * tau - 180 * tau**2 + 120 * tau**3,
    )


def trajectory(t):
    """Desired pose, injected error, mode and the exact measured-pose derivatives at t (s)."""
    x_d = np.tile(START, (t.size, 1))
    err = np.zeros((t.size, 4))
    v_m = np.zeros((t.size, 3))
    a_m = np.zeros((t.size, 3))
    mode = np.full(t.size, IDLE, dtype=np.uint8)
    for t_s, dur, a, b in MOVES:
        tau = (t - t_s) / dur
        inside = (tau >= 0) & (tau < 1 - 1e-9)
        after = tau >= 1 - 1e-9
        s, ds, dds = quintic(tau)
        seg = np.where((tau >= 0)[:, None], a + s[:, None] * (b - a), x_d)
        x_d = seg
        mode[inside] = MOVING
        mode[after] = HOLDING
        bump = np.where(inside, np.sin(np.pi * tau) ** 2, 0.0)  # 0 at both ends, 1 mid-move
        dbump = np.where(inside, np.pi * np.sin(2 * np.pi * tau) / dur, 0.0)
        ddbump = np.where(inside, 2 * np.pi**2 * np.cos(2 * np.pi * tau) / dur**2, 0.0)
        err[:, :3] += bump[:, None] * POS_ERR * ERR_DIR
        err[:, 3] += bump * THETA_ERR
        d = (b - a)[:3]
        v_m += np.where(inside[:, None], ds[:, None] * d / dur, 0.0)
        v_m += dbump[:, None] * POS_ERR * ERR_DIR
        a_m += np.where(inside[:, None], dds[:, None] * d / dur**2, 0.0)
        a_m += ddbump[:, None] * POS_ERR * ERR_DIR
    return x_d, err, mode, v_m, a_m


JOINT_MAP = np.array(
    [[1.0, 0.2, -2.0, 0.1], [-1.0, 0.3, -2.0, 0.1], [0.2, 1.0, -2.0, -0.1], [0.2, -1.0, -2.0, 0.3]]
)


def write_state_bag(path, *, state=True, encoders=True, loop_stats=True, quantum=2e-6, seed=1):
    """A bag like the recorder writes, at 1 kHz: /h4/state (+ encoders, loop stats)."""
    typestore = h4_typestore()
    rng = np.random.default_rng(seed)
    n = round(T_TOTAL / PERIOD)
    cycle = np.arange(n)
    t = cycle * PERIOD
    x_d, err, mode, _, _ = trajectory(t)
    x = x_d + err
    x = np.round(x / quantum) * quantum  # encoder-like quantisation
    q_d = x_d @ JOINT_MAP.T
    bump = np.abs(err[:, 3]) / THETA_ERR
    q = q_d + JOINT_ERR * bump[:, None] * np.array([1.0, -0.5, 0.25, 0.75])
    lateness = rng.uniform(0.0, 60e-6, n)  # s; the stamps jitter, the cycles do not
    stamps = T0_NS + (t * 1e9).astype(np.int64) + (lateness * 1e9).astype(np.int64)

    def stamp(ns):
        return new_message(
            typestore, TIME, sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000)
        )

    def cdr(msgtype, **fields):
        return typestore.serialize_cdr(new_message(typestore, msgtype, **fields), msgtype)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        c_state = writer.add_connection('/h4/state', STATE, typestore=typestore)
        c_enc = writer.add_connection('/h4/drive/encoders', ENC, typestore=typestore)
        c_ls = writer.add_connection('/h4/loop_stats', LOOP, typestore=typestore)
        for i in range(n):
            ns = int(stamps[i])
            if state:
                data = cdr(
                    STATE,
                    stamp=stamp(ns),
                    cycle=int(cycle[i]) + 1000,
                    trajectory_cycle=int(cycle[i]) + 1000,
                    mode=int(mode[i]),
                    q=q[i],
                    q_desired=q_d[i],
                    x=x[i],
                    x_desired=x_d[i],
                    lateness=float(lateness[i]),
                    compute_time=150e-6,
                )
                writer.write(c_state, ns + 200_000, data)
            if encoders and i != 500:  # one encoder sample lost
                data = cdr(
                    ENC,
                    stamp=stamp(ns),
                    seq=i,
                    command_seq=max(i - 1, 0),
                    status=1,
                    vacuum=VACUUM_ON[0] <= i < VACUUM_ON[1],
                )
                writer.write(c_enc, ns + 100_000, data)
            if loop_stats and i % 500 == 499:
                data = cdr(
                    LOOP,
                    stamp=stamp(ns),
                    cycles=i + 1,
                    period=PERIOD,
                    lateness_p50=30e-6,
                    lateness_p99=59e-6,
                    lateness_max=60e-6,
                    compute_p50=150e-6,
                    compute_p99=150e-6,
                    compute_max=150e-6,
                )
                writer.write(c_ls, ns, data)
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_state_bag(tmp_path_factory.mktemp('bags') / 'run')


@pytest.fixture(scope='module')
def moves(bag):
    return analyze_moves(read_bag(bag).state)


def truth_peaks(t_s, dur):
    """Exact peak |v| and |a| of the desired and the measured pose during one move."""
    t = np.linspace(t_s, t_s + dur, 20001)[:-1]
    _, _, _, v_m, a_m = trajectory(t)
    s_peak = 1.875 / dur  # max ds/dt
    a_peak = 10 / math.sqrt(3) / dur**2  # max d2s/dt2
    for a, b in ((m[2], m[3]) for m in MOVES if m[0] == t_s):
        dist = np.linalg.norm((b - a)[:3])
        return (
            dist * s_peak,
            np.linalg.norm(v_m, axis=1).max(),
            dist * a_peak,
            np.linalg.norm(a_m, axis=1).max(),
        )
    raise AssertionError


def test_read_bag_gives_arrays_from_one_origin(bag):
    data = read_bag(bag)
    n = round(T_TOTAL / PERIOD)
    assert data.state.q.shape == (n, 4)
    assert data.state.x_desired.shape == (n, 4)
    assert data.state.t[0] == 0.0
    assert data.t0_ns >= T0_NS
    assert np.all(np.diff(data.state.t) > 0)
    assert data.encoders.seq.size == n - 1
    on = data.encoders.seq[data.encoders.vacuum]
    np.testing.assert_array_equal(on, np.arange(*VACUUM_ON))
    assert data.loop_stats.t.size == n // 500
    assert data.commands is None  # absent topic
    assert data.topics['/h4/state'] == ('h4_interfaces/msg/ControllerState', n)


def test_moves_are_the_moving_intervals(moves):
    assert len(moves) == len(MOVES)
    for m, (t_s, dur, a, b) in zip(moves, MOVES, strict=True):
        assert m.t_start == pytest.approx(t_s, abs=PERIOD * 0.1)
        assert m.duration == pytest.approx(dur, abs=PERIOD * 0.1)
        np.testing.assert_allclose(m.start, a, atol=1e-9)
        np.testing.assert_allclose(m.end, b, atol=1e-9)
    assert [m.typical for m in moves] == [True, False]


def test_max_errors_are_the_injected_ones(moves):
    for m in moves:
        assert m.max_position_error == pytest.approx(POS_ERR, abs=5e-6)
        assert m.max_theta_error == pytest.approx(THETA_ERR, abs=5e-6)
        assert m.max_joint_error == pytest.approx(JOINT_ERR, rel=1e-3)


def test_peak_speed_and_acceleration_match_the_exact_ones(moves):
    for m, (t_s, dur, _, _) in zip(moves, MOVES, strict=True):
        v_d, v_m, a_d, a_m = truth_peaks(t_s, dur)
        assert m.peak_speed_desired == pytest.approx(v_d, rel=2e-3)
        assert m.peak_acceleration_desired == pytest.approx(a_d, rel=1e-2)
        assert m.peak_speed_measured == pytest.approx(v_m, rel=1e-2)
        assert m.peak_acceleration_measured == pytest.approx(a_m, rel=5e-2)
        assert m.peak_acceleration_measured_g == pytest.approx(m.peak_acceleration_measured / G)
    # The typical move lands where the paper's does: about 3 m/s and 5 g.
    assert 2.0 < moves[0].peak_speed_desired < 3.5
    assert 4.0 < moves[0].peak_acceleration_desired_g < 7.0


def test_moving_intervals_at_the_ends():
    assert moving_intervals(np.array([2, 2, 1, 2])) == [(0, 2), (3, 4)]
    assert moving_intervals(np.array([1, 3, 0])) == []
    assert moving_intervals(np.array([], dtype=np.uint8)) == []


def test_local_fit_is_exact_for_a_cubic_on_an_uneven_grid():
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.8e-3, 1.2e-3, 400))
    y = np.stack([2 * t**3 - t, -(t**2)], axis=1)
    y_fit, dy, ddy = local_poly_derivatives(t, y, window=0.02)
    np.testing.assert_allclose(y_fit, y, atol=1e-9)
    np.testing.assert_allclose(dy[:, 0], 6 * t**2 - 1, atol=1e-6)
    np.testing.assert_allclose(ddy[:, 1], -2.0, atol=1e-4)


def test_local_fit_refuses_too_few_or_unordered_samples():
    with pytest.raises(Exception, match='at least 4 samples'):
        local_poly_derivatives(np.arange(3.0), np.arange(3.0), window=0.01)
    with pytest.raises(Exception, match='increase strictly'):
        local_poly_derivatives(np.array([0.0, 1.0, 1.0, 2.0, 3.0]), np.zeros(5), window=3.0)


def test_report_writes_figures_and_summaries(bag, tmp_path):
    files = write_report(analyze(read_bag(bag)), tmp_path / 'out')
    assert set(files.figures) == {'motion', 'errors', 'speed', 'timing'}
    for png in files.figures.values():
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert png.stat().st_size > 10_000
    info = json.loads(files.summary_json.read_text())
    assert len(info['moves']) == 2
    assert info['moves'][0]['max_position_error'] == pytest.approx(POS_ERR, abs=5e-6)
    assert info['figures_move'] == 1  # the typical move
    enc = info['sequences']['encoders']
    assert (enc['received'], enc['missing'], enc['published'], enc['lost']) == (1099, 1, 1100, 1)
    assert info['loop']['cycles_missing'] == 0
    assert info['paper']['results']['max_position_error'] == 0.015
    md = files.summary_md.read_text()
    assert '| move |' in md
    assert '| paper |' in md


def test_cli_prints_the_moves_and_writes_into_the_bag(bag, capsys):
    assert analyze_main([str(bag), '--move', '2']) == 0
    out = capsys.readouterr().out
    lines = [line.split() for line in out.splitlines()]
    assert [row[0] for row in lines if row and row[0] in {'1', '2', 'paper'}] == ['1', '2', 'paper']
    assert f'{POS_ERR * 1e3:.2f}' in out
    assert (Path(bag) / 'analysis' / 'summary.json').is_file()
    assert json.loads((Path(bag) / 'analysis' / 'summary.json').read_text())['figures_move'] == 2


@pytest.mark.parametrize(
    ('make', 'message'),
    [
        (lambda p: p / 'nothing', 'not found'),
        (lambda p: (p / 'empty').mkdir() or p / 'empty', 'not a rosbag2 bag'),
        (lambda p: write_state_bag(p / 'no_state', state=False), 'no /h4/state'),
    ],
)
def test_cli_explains_a_bag_it_cannot_analyse(tmp_path, capsys, make, message):
    assert analyze_main([str(make(tmp_path))]) == 1
    err = capsys.readouterr().err
    assert message in err
    assert 'Traceback' not in err


def test_cli_refuses_a_move_that_does_not_exist(bag, capsys):
    assert analyze_main([str(bag), '--move', '7']) == 1
    assert 'move 7 does not exist' in capsys.readouterr().err


def test_cli_bad_usage_is_status_2(capsys):
    assert analyze_main([]) == 2
    assert 'usage' in capsys.readouterr().err


def test_errors_are_typed(tmp_path):
    with pytest.raises(BagError, match='not found'):
        read_bag(tmp_path / 'missing')
    data = read_bag(write_state_bag(tmp_path / 'enc_only', state=False, loop_stats=False))
    assert data.state is not None
    assert data.state.t.size == 0
    assert data.encoders.seq.size > 0
    with pytest.raises(MissingTopicError, match='/h4/state'):
        analyze(data)


def test_a_topic_of_the_wrong_type_is_refused(tmp_path):
    typestore = h4_typestore()
    with Writer(tmp_path / 'wrong', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/h4/state', ENC, typestore=typestore)
        writer.write(conn, 1, typestore.serialize_cdr(new_message(typestore, ENC, seq=1), ENC))
    with pytest.raises(BagError, match='expected h4_interfaces/msg/ControllerState'):
        read_bag(tmp_path / 'wrong')


def test_mcap_and_rosbags_readers_give_the_same_arrays(bag):
    """The bulk MCAP path against rosbags' AnyReader, message by message."""
    from h4_control.analysis import bag_series as bag_module
    from h4_control.recording.bagdir import open_bag

    fast = read_bag(bag)
    parts, topics, _start, _end = bag_module._read_rosbags(open_bag(bag))
    assert topics == dict(fast.topics)
    for topic, series in (
        ('/h4/state', fast.state),
        ('/h4/drive/encoders', fast.encoders),
        ('/h4/loop_stats', fast.loop_stats),
    ):
        (part,) = parts[topic]
        order = np.argsort(part.stamp_ns, kind='stable')
        for field, column in part.columns.items():
            np.testing.assert_array_equal(getattr(series, field), column[order], err_msg=field)
        np.testing.assert_array_equal(series.t, (part.stamp_ns[order] - fast.t0_ns) * 1e-9)


OVERRUNS = {1500: 3, 2200: 40, 2900: 1}
DROPS = {
    '/h4/state': [1800, 1801, 2500],
    '/h4/drive/encoders': [10, 3000],
    '/h4/drive/command': [2950],
}


def test_loss_tells_overruns_from_lost_messages(tmp_path):
    """Skipped deadlines are not losses; dropped messages are, topic by topic (exact)."""
    from h4_control.analysis.loss import message_loss
    from h4_control.analysis.synthetic import write_synthetic_run

    run = write_synthetic_run(tmp_path / 'run', duration=4.0, overruns=OVERRUNS, drop=DROPS)
    assert run.skipped == 44
    losses = {loss.topic: loss for loss in message_loss(read_bag(run.path))}
    enc = losses['/h4/drive/encoders']
    assert (enc.published, enc.lost, enc.skipped, enc.gaps, enc.method) == (4000, 2, 0, 2, 'seq')
    for topic in ('/h4/state', '/h4/drive/command'):
        loss = losses[topic]
        assert loss.method == 'publisher'
        assert loss.published == 4000 - 44  # every message between the first and the last
        assert loss.lost == len(DROPS[topic])
        assert loss.skipped == 44
        assert loss.gaps == 44 + len(DROPS[topic])
    clean = write_synthetic_run(tmp_path / 'clean', duration=3.0, overruns={1200: 5})
    assert all(loss.lost == 0 for loss in message_loss(read_bag(clean.path)))


def test_without_publisher_numbers_loop_stats_count_what_was_published(tmp_path):
    from h4_control.analysis.loss import message_loss
    from h4_control.analysis.synthetic import write_synthetic_run

    run = write_synthetic_run(
        tmp_path / 'run', duration=4.0, overruns=OVERRUNS, drop=DROPS, publisher_sequence=False
    )
    losses = {loss.topic: loss for loss in message_loss(read_bag(run.path))}
    state = losses['/h4/state']
    # LoopStats at 1, 2, 3 and 4 s: the window is deadlines [1000, 4000).
    assert state.method == 'loop_stats'
    assert state.window == (1000, 4000)
    assert (state.skipped, state.lost, state.gaps) == (44, 3, 47)
    assert state.published == 3000 - 44
    command = losses['/h4/drive/command']
    assert (command.lost, command.skipped) == (1, 44)


# --- moves that did not end as planned ------------------------------------------------------
@pytest.fixture(scope='module')
def early_ends(tmp_path_factory):
    """Synthetic runs whose second move (1.30-1.45 s) ends early, by name."""
    from h4_control.analysis.synthetic import Ending, write_synthetic_run

    root = tmp_path_factory.mktemp('early')
    kinds = {
        'fault': {'ending': Ending('fault', 1.38)},
        'stop': {'ending': Ending('stop', 1.36)},
        'bag end': {'duration': 1.40},
    }
    runs = {}
    for name, kw in kinds.items():
        run = write_synthetic_run(root / name.replace(' ', '_'), **{'duration': 2.0, **kw})
        runs[name] = analyze(read_bag(run.path))
    return runs


@pytest.mark.parametrize(
    ('name', 'outcome', 'reason', 'tau_end'),
    [
        ('fault', 'FAULT', 'drive fault OVERTRAVEL in the encoder status, 80 ms into the move', 1),
        ('stop', 'CUT', 'stopped on its path 60 ms into the move (a stop order)', 0.4),
        ('bag end', 'CUT', 'the recording ends during the move', 1),
    ],
)
def test_a_move_ended_early_says_how_and_reports_no_peaks(
    early_ends, name, outcome, reason, tau_end
):
    first, second = early_ends[name].moves
    assert (first.outcome, first.reason, first.typical) == ('done', '', True)
    assert first.peak_speed_desired == pytest.approx(2.69, abs=0.01)
    assert second.outcome == outcome
    assert reason in second.reason
    assert not second.typical
    peaks = (
        second.peak_speed_desired,
        second.peak_speed_measured,
        second.peak_acceleration_desired,
        second.peak_acceleration_measured,
        second.peak_acceleration_desired_g,
    )
    assert peaks == (None,) * 5
    # The errors until the end are still measured: the injected bump (4 mm at mid-move,
    # which a stop at tau = 0.4 never reaches).
    bump = math.sin(math.pi * min(tau_end, 0.5)) ** 2
    assert second.max_position_error == pytest.approx(0.004 * bump, abs=1e-5)


def test_a_fault_would_otherwise_show_peaks_the_move_never_had(early_ends):
    analysis = early_ends['fault']
    move = analysis.moves[1]
    state = analysis.data.state
    during = (state.t >= move.t_start) & (state.t < move.t_end)
    # The fit straddles the step of the desired pose to the measured one at the fault.
    assert analysis.kinematics.speed_desired[during].max() > 1.5 * 2.69
    assert analysis.kinematics.acceleration_desired[during].max() > 10 * 5.62 * G


def test_the_fault_reason_names_what_the_bag_shows(early_ends):
    reason = early_ends['fault'].moves[1].reason
    assert 'following error' in reason
    assert 'joint' in reason


def test_tables_and_summary_say_fault_and_cut(early_ends, tmp_path):
    from h4_control.analysis.report import moves_table

    analysis = early_ends['fault']
    table = moves_table(analysis.moves)
    rows = {line.split()[0]: line.split() for line in table.splitlines() if line.strip()}
    assert rows['1'][-1] == 'done'
    assert rows['2'][-1] == 'FAULT'
    assert rows['2'][6:8] == ['-', '-']  # speed and acceleration: no figures
    assert 'move 2: FAULT: drive fault OVERTRAVEL' in table
    md = moves_table(analysis.moves, markdown=True)
    assert '| FAULT |' in md
    assert '- move 2: FAULT:' in md
    files = write_report(analysis, tmp_path / 'out')
    info = json.loads(files.summary_json.read_text())
    second = info['moves'][1]
    assert second['outcome'] == 'FAULT'
    assert 'OVERTRAVEL' in second['reason']
    assert second['peak_speed_desired'] is None
    assert second['peak_acceleration_measured_g'] is None
    assert info['figures_move'] == 1  # the done typical move, not the faulted one


def test_the_figures_show_a_faulted_move_when_asked(early_ends):
    from h4_control.analysis.figures import focus_window, speed_figure

    analysis = early_ends['stop']
    window = focus_window(analysis.data.state, analysis.moves, 2)
    fig = speed_figure(analysis.data.state, analysis.kinematics, window)
    assert 'CUT: stopped on its path' in fig.texts[0].get_text()
    only_cut = analysis.moves[1:]
    assert focus_window(analysis.data.state, only_cut).move is only_cut[0]


def test_one_quintic_or_not():
    from h4_control.analysis.moves import follows_one_quintic

    tau = np.linspace(0.0, 1.0, 201)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    delta = np.array([0.025, 0.075, -0.2, 0.35])
    path = s[:, None] * delta
    k = np.arange(201.0)
    assert follows_one_quintic(k, path)
    assert follows_one_quintic(k * 1e-3, path + np.array([0.1, 0.0, -0.3, 0.0]))  # any origin
    bent = path.copy()
    bent[50:150, 0] += 1e-4  # off the straight line
    assert not follows_one_quintic(k, bent)
    slowed = (10 * (tau**1.1) ** 3 - 15 * (tau**1.1) ** 4 + 6 * (tau**1.1) ** 5)[:, None] * delta
    assert not follows_one_quintic(k, slowed)  # on the line, another time law
    assert follows_one_quintic(k, np.zeros((201, 4)))  # nothing moved: nothing to tell


def write_old_bag(path, topic, msgtype, definition, **fields):
    """Five messages of ``msgtype`` as an older ``definition`` had it, 1 ms apart, into an
    MCAP bag at ``path``; the one integer field named first in ``fields`` counts up from its
    value, the others are as given."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    typestore = get_typestore(Stores.ROS2_JAZZY)
    typestore.register(get_types_from_msg(definition, msgtype))
    counted = next(iter(fields))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(topic, msgtype, typestore=typestore)
        for i in range(5):
            ns = T0_NS + i * 1_000_000
            stamp = new_message(typestore, TIME, sec=ns // 10**9, nanosec=ns % 10**9)
            values = {**fields, counted: fields[counted] + i}
            msg = new_message(typestore, msgtype, stamp=stamp, **values)
            writer.write(connection, ns, typestore.serialize_cdr(msg, msgtype))


OLD_ENCODER_COUNTS = """
builtin_interfaces/Time stamp
uint64 seq
int64[4] counts
uint64 command_seq
builtin_interfaces/Time command_received
uint8 status
"""


def test_a_bag_from_before_the_vacuum_reads_it_as_off(tmp_path):
    """EncoderCounts as it was recorded before ``vacuum``: read, vacuum False throughout."""

    write_old_bag(tmp_path / 'old', '/h4/drive/encoders', ENC, OLD_ENCODER_COUNTS, seq=0, status=1)
    data = read_bag(tmp_path / 'old')
    np.testing.assert_array_equal(data.encoders.seq, np.arange(5))
    assert data.encoders.vacuum.dtype == bool
    assert not data.encoders.vacuum.any()


def test_a_cycle_without_a_new_sample_is_no_tracking_error(bag, moves):
    # The controller took no sample in one cycle mid-move: it reports the last q (and x)
    # again, against a setpoint that went on. That is the setpoint's travel, not an error.
    state = read_bag(bag).state
    i = int(np.argmax(state.mode == Mode.MOVING)) + 60  # mid-move, the nacelle fast
    q, x = state.q.copy(), state.x.copy()
    q[i], x[i] = q[i - 1], x[i - 1]
    repeated = state._replace(q=q, x=x)
    assert not measured_cycles(repeated)[i]
    others = np.arange(len(q)) != i
    np.testing.assert_array_equal(measured_cycles(repeated)[others], measured_cycles(state)[others])
    apparent = np.linalg.norm(x[i, :3] - state.x_desired[i, :3])
    assert apparent > moves[0].max_position_error  # what it would have counted
    again = analyze_moves(repeated)
    assert again[0].max_position_error == moves[0].max_position_error


def test_a_robot_that_stands_while_the_setpoint_goes_on_is_a_tracking_error(bag, moves):
    # More repeated states than the stale limit: the robot stood (its brakes, a jam), and
    # those errors count.
    state = read_bag(bag).state
    i = int(np.argmax(state.mode == Mode.MOVING)) + 40
    q, x = state.q.copy(), state.x.copy()
    q[i : i + 30], x[i : i + 30] = q[i - 1], x[i - 1]
    stood = state._replace(q=q, x=x)
    assert measured_cycles(stood)[i : i + 30].all()
    assert analyze_moves(stood)[0].max_position_error > moves[0].max_position_error


def _drive_stalled(state, at: int, cycles: int):
    """``state`` with the drive stalled for ``cycles`` after sample ``at``: the deadlines and
    the stamps go on, the robot and the trajectory wait (their rows repeat)."""
    n = state.t.size
    rows = np.concatenate((np.arange(at + 1), np.full(cycles, at), np.arange(at + 1, n)))
    series = {f: getattr(state, f)[rows] for f in ('mode', *STATE_ROW_NAMES, 'lateness')}
    k = np.arange(rows.size)
    return state._replace(
        t=state.t[0] + k * PERIOD,
        cycle=(state.cycle[0] + k).astype(np.uint64),
        trajectory_cycle=state.trajectory_cycle[rows],
        compute_time=state.compute_time[rows],
        **series,
    )


def test_a_move_that_waited_for_the_drive_is_one_quintic_on_the_trajectory_s_clock(bag, moves):
    state = read_bag(bag).state
    i = int(np.argmax(state.mode == Mode.MOVING)) + 70  # mid-move, at its top speed
    stalled = _drive_stalled(state, i, 5)
    first = analyze_moves(stalled)[0]
    assert (first.outcome, first.typical) == (DONE, True)
    assert first.duration == pytest.approx(moves[0].duration + 5 * PERIOD, abs=1e-4)  # wall
    v_d, _, a_d, _ = truth_peaks(*MOVES[0][:2])
    assert first.peak_speed_desired == pytest.approx(v_d, rel=2e-3)
    assert first.peak_acceleration_desired == pytest.approx(a_d, rel=2e-3)
    assert first.max_position_error == moves[0].max_position_error
    # Read on the deadlines' clock, the same move is not one quintic.
    blind = analyze_moves(stalled._replace(trajectory_cycle=None))[0]
    assert blind.outcome == CUT


def test_a_bag_from_before_the_trajectory_cycle_reads_the_cycle(tmp_path):
    definition = (
        Path(__file__).parents[2] / 'src/h4_interfaces/msg/ControllerState.msg'
    ).read_text()
    old = definition[: definition.index('uint64 trajectory_cycle')]
    write_old_bag(tmp_path / 'old', '/h4/state', STATE, old, cycle=40, mode=IDLE)
    data = read_bag(tmp_path / 'old')
    np.testing.assert_array_equal(data.state.trajectory_cycle, np.arange(40, 45))
