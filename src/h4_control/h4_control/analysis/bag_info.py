"""``h4 bag info DIR``: a bag's metadata in the layout of ``ros2 bag info`` (ROS 2 Jazzy).

Like ``ros2 bag info`` it reads ``metadata.yaml`` (not the messages), and it checks that the
storage files are whole (see :func:`~.bagdir.open_bag`). Per topic it adds the mean rate
(messages over the bag's duration, Hz), and after the service lines the bag's
``custom_data`` (which library wrote it, what the recorder recorded).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from h4_control.recording.bagdir import BagDirectory

__all__ = ["format_info", "format_size", "format_time"]

_LABEL = 19  # width of the labels, as ros2 bag info aligns them


def format_size(size: int) -> str:
    """Bytes in binary units, as ``ros2 bag info`` prints a bag size.

    >>> format_size(512), format_size(1536), format_size(5 * 2**20)
    ('512 B', '1.5 KiB', '5.0 MiB')
    """
    value = float(size)
    for unit in ('B', 'KiB', 'MiB', 'GiB', 'TiB'):
        if value < 1024.0 or unit == 'TiB':
            return f'{size} B' if unit == 'B' else f'{value:.1f} {unit}'
        value /= 1024.0
    raise AssertionError  # pragma: no cover


def format_time(ns: int) -> str:
    """A time (ns since the epoch) the way ``ros2 bag info`` prints Start and End (local)."""
    sec, nsec = divmod(int(ns), 1_000_000_000)
    local = time.strftime('%b %e %Y %H:%M:%S', time.localtime(sec))
    return f'{local}.{nsec:09d} ({sec}.{nsec:09d})'


def _line(label: str, value: str) -> str:
    return f'{label + ":":<{_LABEL}}{value}'


def format_info(bag: BagDirectory) -> str:
    """The text of ``h4 bag info`` for an opened bag (units: s, Hz, bytes)."""
    info = bag.info
    duration = info.duration * 1e-9
    lines = [
        '',
        _line('Files', ', '.join(f.name for f in bag.files)),
        _line('Bag size', format_size(sum(f.stat().st_size for f in bag.files))),
        _line('Storage id', info.storage_identifier),
        _line('ROS Distro', info.ros_distro or 'unknown'),
        _line('Duration', f'{duration:.9f}s'),
        _line('Start', format_time(info.starting_time) if info.message_count else '-'),
        _line('End', format_time(info.end_time) if info.message_count else '-'),
        _line('Messages', str(info.message_count)),
    ]
    topics = []
    for t in info.topics:
        rate = f'{t.message_count / duration:.1f} Hz' if duration > 0 else '-'
        topics.append(
            f'Topic: {t.name} | Type: {t.type} | Count: {t.message_count} | '
            f'Rate: {rate} | Serialization Format: {t.serialization_format}'
        )
    lines.append(_line('Topic information', topics[0] if topics else ''))
    lines += [' ' * _LABEL + text for text in topics[1:]]
    lines += [_line('Service', '0'), _line('Service information', '')]
    custom = info.custom_data
    if custom:
        keys = sorted(custom)
        lines.append(_line('Custom data', f'{keys[0]}: {custom[keys[0]]}'))
        lines += [' ' * _LABEL + f'{k}: {custom[k]}' for k in keys[1:]]
    if info.message_count == 0:
        files = ', '.join(str(f) for f in bag.files)
        lines += [
            '',
            f'note: {files} holds no messages: the recording stopped before anything '
            'was published (record again while the graph runs)',
        ]
    return '\n'.join(lines)
