"""Opening a bag directory, with a clear word for every way a bag can be unfinished.

:func:`open_bag` is the one door of ``h4 analyze``, ``h4 bag info`` and ``h4 play``: it checks
``metadata.yaml`` and that every storage file is there and whole; each failure is a
:class:`~.errors.BagError` that names the file and says what to do (``h4 bag recover X`` for
an unfinished recording). :func:`require_messages` refuses an empty bag where messages are
needed. :func:`bag_name_problem` and :func:`default_output` name a new bag for the
``recorder``. The cases: ``doc/recording.md`` (Opening a bag).
"""

from __future__ import annotations

import struct
from datetime import UTC, datetime
from pathlib import Path
from typing import BinaryIO, NamedTuple

from mcap.opcode import Opcode as Op

from h4_control.errors import BagError, EmptyBagError, IncompleteBagError
from h4_control.recording.mcap_reader import FOOTER_SIZE, MAGIC
from h4_control.recording.metadata import METADATA_FILE, BagInfo, load_metadata

__all__ = [
    "BagDirectory",
    "bag_name_problem",
    "check_mcap_file",
    "default_output",
    "open_bag",
    "require_messages",
]


class BagDirectory(NamedTuple):
    """A bag directory whose metadata was read and whose files were checked."""

    path: Path
    info: BagInfo
    files: tuple[Path, ...]  # the storage files, in order

    @property
    def size(self) -> int:
        """Bytes of the storage files and the metadata (as ``ros2 bag info`` counts)."""
        return (
            sum(f.stat().st_size for f in self.files) + (self.path / METADATA_FILE).stat().st_size
        )


def _recover_hint(path: Path) -> str:
    return f'run `h4 bag recover {path}` to rebuild it from what is on disk'


def check_mcap_file(path: Path, bag: Path | None = None) -> None:
    """Check that ``path`` is a whole MCAP file (magic, header, footer), reading only its ends.

    Raises:
        IncompleteBagError: the file is empty or stops before its footer; the message says
            where it stops (inside which record) and what to do.
        BagError: the file is not an MCAP file.
    """
    bag = bag or path.parent
    size = path.stat().st_size
    if size == 0:
        msg = (
            f'{path} is empty (0 bytes): the recorder stopped before it wrote anything; '
            f'there is nothing to recover: remove {bag}'
        )
        raise IncompleteBagError(msg)
    with path.open('rb') as f:
        head = f.read(8)
        if head != MAGIC[: len(head)]:
            msg = f'{path} is not an MCAP file (it starts with {head!r})'
            raise BagError(msg)
        tail_size = FOOTER_SIZE + len(MAGIC)
        if size >= 8 + tail_size:
            f.seek(size - tail_size)
            tail = f.read(tail_size)
            if tail[-8:] == MAGIC and tail[0] == Op.FOOTER:
                return
        where = _where_it_stops(f, size)
    msg = (
        f'{path} is incomplete: it ends at byte {size} {where}, without the MCAP summary '
        f'and footer (the recording did not finish: recorder killed, disk full, or the file '
        f'was cut short); {_recover_hint(bag)}'
    )
    raise IncompleteBagError(msg)


def _where_it_stops(f: BinaryIO, size: int) -> str:
    """Describe where a file without a footer ends, by walking its top-level records."""
    read, seek = f.read, f.seek
    pos = 8
    names = {
        Op.CHUNK: 'chunk',
        Op.MESSAGE: 'message',
        Op.SCHEMA: 'schema',
        Op.CHANNEL: 'channel',
        Op.HEADER: 'header',
        Op.METADATA: 'metadata record',
        Op.MESSAGE_INDEX: 'message index',
    }
    records = 0
    while pos + 9 <= size:
        seek(pos)
        op, length = struct.unpack('<BQ', read(9))
        end = pos + 9 + length
        if end > size:
            name = names.get(op, f'record (opcode {op:#04x})')
            return (
                f'in the middle of a {name} that starts at byte {pos} and needs '
                f'{end - pos} bytes ({size - pos} are there)'
            )
        pos = end
        records += 1
    if pos < size:
        return f'inside a record header at byte {pos}'
    return f'after {records} complete records'


def open_bag(path: Path | str) -> BagDirectory:
    """Open the bag directory ``path``: read its metadata, check its storage files.

    Raises:
        BagError: not found, not a bag, a listed file missing, a file that is not MCAP.
        IncompleteBagError: ``metadata.yaml`` missing or unreadable, or a file cut short
            (the message says to run ``h4 bag recover``).
    """
    path = Path(path)
    if not path.exists():
        msg = f'bag {str(path)!r} not found'
        raise BagError(msg)
    if not path.is_dir():
        hint = f' (give its directory, {str(path.parent)!r})' if path.suffix == '.mcap' else ''
        msg = f'{str(path)!r} is not a rosbag2 bag (a directory with metadata.yaml){hint}'
        raise BagError(msg)
    meta = path / METADATA_FILE
    if not meta.is_file():
        mcaps = sorted(p.name for p in path.glob('*.mcap'))
        if mcaps:
            msg = (
                f'{meta} is missing, beside {", ".join(mcaps)}: the recording did not '
                f'finish (the recorder was killed or crashed); {_recover_hint(path)}'
            )
            raise IncompleteBagError(msg)
        msg = f'{str(path)!r} is not a rosbag2 bag (a directory with metadata.yaml)'
        raise BagError(msg)
    try:
        info = load_metadata(path)
    except BagError as err:
        msg = f'{err}; run `h4 bag recover {path} --force` to rebuild it from the storage files'
        raise IncompleteBagError(msg) from None
    files = tuple(path / name for name in info.relative_file_paths)
    if not files:
        msg = f'{meta} lists no storage file (relative_file_paths is empty)'
        raise BagError(msg)
    for file in files:
        if not file.is_file():
            msg = f'{meta} lists {file.name}, which is not in {path}'
            raise BagError(msg)
        if info.storage_identifier == 'mcap' or file.suffix == '.mcap':
            check_mcap_file(file, path)
    return BagDirectory(path, info, files)


def require_messages(bag: BagDirectory) -> None:
    """Refuse a bag with no message at all.

    Raises:
        EmptyBagError: naming the files and saying what to do.
    """
    if bag.info.message_count == 0:
        files = ', '.join(f.name for f in bag.files)
        topics = len(bag.info.topics)
        msg = (
            f'bag {bag.path} is empty: {files} holds no messages ({topics} topic(s) '
            'declared): the recording stopped before anything was published; record '
            'again while the graph runs'
        )
        raise EmptyBagError(msg)


def default_output(now: datetime | None = None) -> Path:
    """Return ``bags/<UTC time, YYYYmmddTHHMMSSZ>`` (relative to the working directory)."""
    now = now or datetime.now(UTC)
    return Path('bags') / now.strftime('%Y%m%dT%H%M%SZ')


def bag_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a new bag under the bags directory, or None when it can.

    >>> bag_name_problem('run1') is None, bag_name_problem('a/b'), bag_name_problem('..')
    (True, "bag name 'a/b': a name, not a path (no '/')", "bag name '..': not '.' or '..'")
    """
    if '/' in name or '\\' in name:
        return f"bag name {name!r}: a name, not a path (no '/')"
    if name in ('.', '..') or '..' in name:
        return f"bag name {name!r}: not '.' or '..'"
    if name.startswith(('.', '-')) or any(not c.isprintable() or c.isspace() for c in name):
        return f'bag name {name!r}: letters, digits and _-+=,@ (not starting with . or -)'
    return None
