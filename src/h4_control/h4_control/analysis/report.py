"""The analysis of a recorded run, written to a directory: figures, summary.json, summary.md.

:func:`analyze` computes it from a :class:`~.bag.BagData`, :func:`write_report` writes it;
the files are listed in ``doc/analysis.md`` (The report).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.analysis import figures
from h4_control.analysis.bag_series import COMMAND_TOPIC, ENCODERS_TOPIC, STATE_TOPIC, require_state
from h4_control.analysis.loss import METHODS, message_loss
from h4_control.analysis.moves import (
    DESIRED_WINDOW,
    MEASURED_WINDOW,
    PAPER_RESULTS,
    PAPER_TYPICAL_MOVE,
    G,
    analyze_moves,
    nacelle_kinematics,
)
from h4_control.analysis.program_figure import path_figure
from h4_control.analysis.program_runs import (
    cycles_table,
    find_program_runs,
    legs_table,
    run_dict,
)

if TYPE_CHECKING:
    from h4_control.analysis.bag_series import BagData
    from h4_control.analysis.moves import Kinematics, MoveMetrics
    from h4_control.analysis.program_runs import ProgramRunMetrics

__all__ = [
    "Analysis",
    "ReportFiles",
    "analyze",
    "loss_text",
    "moves_table",
    "program_figure_name",
    "summary",
    "write_report",
]

FIGURE_FILES = {
    'motion': 'fig14_motion.png',
    'errors': 'fig15_tracking_errors.png',
    'speed': 'fig16_speed_acceleration.png',
    'timing': 'loop_timing.png',
}


class Analysis(NamedTuple):
    """Everything computed from one bag."""

    data: BagData
    moves: list[MoveMetrics]
    kinematics: Kinematics
    window: figures.Window
    programs: tuple[ProgramRunMetrics, ...] = ()  # the program runs, cut into cycles, legs


class ReportFiles(NamedTuple):
    """The files :func:`write_report` wrote."""

    directory: Path
    figures: dict[str, Path]  # key of FIGURE_FILES -> PNG
    summary_json: Path
    summary_md: Path


def analyze(data: BagData, move: int | None = None) -> Analysis:
    """Segment and measure the moves of ``data`` and choose the move the figures show.

    Args:
        data: a bag read by :func:`~.bag.read_bag`.
        move: 1-based index of the move to plot (default: see :func:`~.figures.focus_window`).

    Raises:
        MissingTopicError: the bag has no ``/h4/state``.
        IndexError: ``move`` is not a move of the run.
    """
    state = require_state(data)
    kin = nacelle_kinematics(state)
    moves = analyze_moves(state, kin, data.encoders)
    programs = tuple(find_program_runs(state, kin, _vacuum(data)))
    return Analysis(data, moves, kin, figures.focus_window(state, moves, move), programs)


def _vacuum(data: BagData) -> tuple[np.ndarray, np.ndarray] | None:
    """The gripper's vacuum per sample ``(t, on)``: the drive's echo, else the command's."""
    for series in (data.encoders, data.commands):
        on = getattr(series, 'vacuum', None)
        if series is not None and on is not None and np.size(on) == series.t.size:
            return series.t, np.asarray(on, dtype=bool)
    return None


def program_figure_name(index: int) -> str:
    """File name of the path figure of program run ``index`` (1-based)."""
    return 'program_path.png' if index == 1 else f'program_path_{index}.png'


def _seq_gaps(seq: np.ndarray) -> int:
    """Number of sequence numbers missing between the first and the last received."""
    if seq.size < 2:
        return 0
    s = np.unique(seq.astype(np.int64))
    return int(s[-1] - s[0] + 1 - s.size)


def _percentiles(values: np.ndarray) -> dict[str, float]:
    if values.size == 0:
        return {}
    p50, p99 = np.percentile(values, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(values.max())}


def _move_dict(m: MoveMetrics) -> dict[str, Any]:
    d = m._asdict()
    d['duration'] = m.duration
    d['peak_acceleration_desired_g'] = m.peak_acceleration_desired_g
    d['peak_acceleration_measured_g'] = m.peak_acceleration_measured_g
    return d


def summary(analysis: Analysis) -> dict[str, Any]:
    """Return the JSON-ready summary of ``analysis`` (SI units: m, rad, s, m/s, m/s^2)."""
    data = analysis.data
    state = require_state(data)
    loop: dict[str, Any] = {
        'cycles_recorded': int(state.t.size),
        'cycles_missing': _seq_gaps(state.cycle),
        'lateness': _percentiles(state.lateness),
        'compute_time': _percentiles(state.compute_time),
    }
    if data.loop_stats is not None and data.loop_stats.t.size:
        ls = data.loop_stats
        loop['overruns'] = int(ls.overruns[-1])
        loop['period'] = float(ls.period[-1])
    sequences = {}
    names = {ENCODERS_TOPIC: 'encoders', COMMAND_TOPIC: 'commands', STATE_TOPIC: 'state'}
    for loss in message_loss(data):
        sequences[names[loss.topic]] = {
            'topic': loss.topic,
            'received': loss.received,
            'missing': loss.gaps,  # numbers missing: lost, or never published (overruns)
            'window': list(loss.window) if loss.window else None,
            'published': loss.published,
            'recorded': loss.recorded,
            'skipped': loss.skipped,
            'lost': loss.lost,
            'duplicates': loss.duplicates,
            'counted_by': METHODS[loss.method],
        }
    return {
        'bag': str(data.path),
        'duration': data.duration,
        'topics': {t: {'type': ty, 'messages': n} for t, (ty, n) in sorted(data.topics.items())},
        'moves': [_move_dict(m) for m in analysis.moves],
        'figures_move': analysis.window.move.index if analysis.window.move else None,
        'paper': {
            'typical_move': PAPER_TYPICAL_MOVE._asdict(),
            'results': PAPER_RESULTS._asdict(),
        },
        'differentiation': {
            'method': 'local cubic least squares (Savitzky-Golay) on the cycle clock',
            'desired_window': DESIRED_WINDOW,
            'measured_window': MEASURED_WINDOW,
        },
        'loop': loop,
        'sequences': sequences,
        'programs': [run_dict(r) for r in analysis.programs],
    }


_COLUMNS = (
    ('move', '{:>4}'),
    ('start (ms)', '{:>10}'),
    ('dur (ms)', '{:>8}'),
    ('pos err (mm)', '{:>12}'),
    ('theta err (deg)', '{:>15}'),
    ('joint err (deg)', '{:>15}'),
    ('speed d/m (m/s)', '{:>15}'),
    ('accel d/m (g)', '{:>13}'),
    ('typical', '{:>7}'),
    ('end', '{:>5}'),
)
NOT_MEASURED = '-'
"""What a peak cell holds for a move that did not end as planned (FAULT, CUT)."""


def _row(cells: list[str]) -> list[str]:
    return [fmt.format(c) for (_, fmt), c in zip(_COLUMNS, cells, strict=True)]


def _pair(desired: float | None, measured: float | None, unit: float = 1.0) -> str:
    """``"d/m"`` of two peaks in ``unit``; :data:`NOT_MEASURED` when the move has none."""
    if desired is None or measured is None:
        return NOT_MEASURED
    return f'{desired / unit:.2f}/{measured / unit:.2f}'


def moves_table(moves: list[MoveMetrics], *, markdown: bool = False) -> str:
    """Return the moves as a text table (or a Markdown one) with the paper's row last.

    Speeds and accelerations are given as desired/measured. The ``end`` column says how
    each move ended (done, FAULT, CUT); a move that is not done has no peaks
    (:data:`NOT_MEASURED`), and a line under the table gives its reason.
    """
    rows = [
        [
            str(m.index),
            f'{m.t_start * 1e3:.0f}',
            f'{m.duration * 1e3:.0f}',
            f'{m.max_position_error * 1e3:.2f}',
            f'{math.degrees(m.max_theta_error):.2f}',
            f'{math.degrees(m.max_joint_error):.2f}',
            _pair(m.peak_speed_desired, m.peak_speed_measured),
            _pair(m.peak_acceleration_desired, m.peak_acceleration_measured, G),
            'yes' if m.typical else '',
            m.outcome,
        ]
        for m in moves
    ]
    ref = PAPER_RESULTS
    rows.append(
        [
            'paper',
            '',
            f'{PAPER_TYPICAL_MOVE.duration * 1e3:.0f}',
            f'{ref.max_position_error * 1e3:.0f}',
            f'{math.degrees(ref.max_theta_error):.0f}',
            '',
            f'~{ref.peak_speed:.0f}',
            f'{ref.peak_acceleration / G:.0f}',
            'yes',
            'done',
        ]
    )
    header = [name for name, _ in _COLUMNS]
    notes = [f'move {m.index}: {m.outcome}: {m.reason}' for m in moves if not m.done]
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
        if notes:
            lines += [''] + [f'- {note}' for note in notes]
        return '\n'.join(lines)
    lines = ['  '.join(_row(header))] + ['  '.join(_row(r)) for r in rows]
    return '\n'.join(lines + notes)


def _markdown(analysis: Analysis, info: dict[str, Any]) -> str:
    loop = info['loop']
    lines = [
        f'# Analysis of {analysis.data.path.name}',
        '',
        f'Bag: `{analysis.data.path}`, {info["duration"]:.2f} s, {len(analysis.moves)} move(s).',
        '',
        '## Moves',
        '',
        moves_table(analysis.moves, markdown=True) if analysis.moves else 'No move recorded.',
        '',
        'Errors are maxima during the move (MOVING samples); speed and acceleration are',
        'peaks of the nacelle point D, desired/measured, differentiated by local cubic fits',
        f'({DESIRED_WINDOW * 1e3:.0f} ms desired, {MEASURED_WINDOW * 1e3:.0f} ms measured).',
        'A move that ended in a FAULT or was CUT (recording end, disable, stop order) has no',
        'peaks: its desired pose steps at its end, and a fit across the step is no figure.',
        'The paper row is its typical move (section 6, Figures 15 and 16).',
        '',
        '## Control loop',
        '',
        f'- cycles recorded: {loop["cycles_recorded"]}, missing: {loop["cycles_missing"]}',
    ]
    for key in ('lateness', 'compute_time'):
        p = loop[key]
        if p:
            lines.append(
                f'- {key.replace("_", " ")}: p50 {p["p50"] * 1e6:.0f} µs, '
                f'p99 {p["p99"] * 1e6:.0f} µs, max {p["max"] * 1e6:.0f} µs'
            )
    if 'overruns' in loop:
        lines.append(f'- overruns (LoopStats): {loop["overruns"]}')
    for name, s in info['sequences'].items():
        lines.append(f'- {name}: {loss_text(s)}')
    for run in analysis.programs:
        lines += [
            '',
            f'## Program run {run.index} ({run.t_start:.3f} s to {run.t_end:.3f} s)',
            '',
            cycles_table(run, markdown=True),
            '',
            legs_table(run, markdown=True),
        ]
    lines += ['', '## Figures', '']
    lines += [f'![{key}]({name})' for key, name in FIGURE_FILES.items()]
    lines += [f'![program {r.index}]({program_figure_name(r.index)})' for r in analysis.programs]
    return '\n'.join(lines) + '\n'


def loss_text(seq: dict[str, Any]) -> str:
    """One line on a topic's recording loss, from a ``summary()['sequences']`` entry."""
    text = f'{seq["received"]} recorded'
    if seq['published'] is None:
        return text + f', {seq["missing"]} missing in its numbers (lost or never published)'
    text += f'; of the {seq["published"]} published in the window checked, {seq["lost"]} lost'
    if seq['skipped']:
        text += f' ({seq["skipped"]} numbers skipped by loop overruns, never published)'
    return text + f' [{seq["counted_by"]}]'


def write_report(analysis: Analysis, out_dir: Path | str) -> ReportFiles:
    """Write the figures and the summaries of ``analysis`` into ``out_dir`` (created).

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    state = require_state(analysis.data)
    window = analysis.window
    made = {
        'motion': figures.motion_figure(state, window),
        'errors': figures.errors_figure(state, window),
        'speed': figures.speed_figure(state, analysis.kinematics, window),
        'timing': figures.timing_figure(state, analysis.data.loop_stats),
    }
    paths = {k: figures.save_figure(fig, out / FIGURE_FILES[k]) for k, fig in made.items()}
    for run in analysis.programs:
        fig = path_figure(state, analysis.kinematics, run)
        name = program_figure_name(run.index)
        paths[name.removesuffix('.png')] = figures.save_figure(fig, out / name)
    info = summary(analysis)
    summary_json = out / 'summary.json'
    summary_json.write_text(json.dumps(info, indent=2) + '\n')
    summary_md = out / 'summary.md'
    summary_md.write_text(_markdown(analysis, info))
    return ReportFiles(out, paths, summary_json, summary_md)
