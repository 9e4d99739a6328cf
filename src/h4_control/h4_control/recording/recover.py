"""``h4 bag recover DIR``: rebuild an indexed MCAP file and ``metadata.yaml`` from what is on disk.

A recording that did not finish (the recorder killed with SIGKILL, a crash, a full disk)
leaves an MCAP file without summary or footer and no ``metadata.yaml``; a copy cut short
leaves a file that stops inside a record. :func:`recover_bag` reads each storage file record
by record (:func:`~.mcap_salvage.salvage`): every complete record is kept, and so are the complete
messages of a chunk cut short. It writes them into a new, indexed MCAP file with the same
schemas, channels (QoS included) and message times, moves the original aside
(``<name>.mcap.orig``, unless ``backup=False``) and writes ``metadata.yaml``, with the
``custom_data`` the recorder stored at the start of the file and a ``recovered`` entry.

A bag whose files are whole is left alone, except that a missing or unreadable
``metadata.yaml`` is rebuilt from their summaries (what ``ros2 bag reindex`` does); with
``force=True`` every file is rewritten.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import NamedTuple

from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import parse_qos

from h4_control.errors import BagError
from h4_control.recording.bagdir import check_mcap_file
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.mcap_salvage import salvage
from h4_control.recording.mcap_writer import McapWriter
from h4_control.recording.metadata import (
    METADATA_FILE,
    BagInfo,
    FileInfo,
    TopicInfo,
    load_metadata,
    ros_distro,
    serialized_metadata,
    write_metadata,
)
from h4_control.recording.writer import CUSTOM_DATA_RECORD, writer_name

__all__ = ["FileRecovery", "RecoverReport", "recover_bag"]


class FileRecovery(NamedTuple):
    """What happened to one storage file."""

    name: str
    rewritten: bool  # a new file was written (False: it was whole and left as it is)
    problem: str | None  # why it needed recovery (None: it was whole)
    messages: int  # messages in the file now
    partial_messages: int  # of which kept from a chunk cut short
    kept_bytes: int  # bytes of the original up to its last complete record
    discarded_bytes: int  # bytes of the original after it (a cut record)
    backup: str | None  # where the original went
    start_ns: int  # first log time (ns since the epoch), 0 when no message
    end_ns: int


class RecoverReport(NamedTuple):
    """The outcome of :func:`recover_bag`."""

    path: Path
    files: tuple[FileRecovery, ...]
    metadata_written: bool
    info: BagInfo

    @property
    def changed(self) -> bool:
        """Whether anything was written."""
        return self.metadata_written or any(f.rewritten for f in self.files)


def _storage_files(path: Path) -> tuple[list[Path], BagInfo | None, str | None]:
    """The bag's MCAP files, its metadata if readable, and why the metadata is not."""
    try:
        info: BagInfo | None = load_metadata(path)
        problem = None
    except BagError as err:
        info, problem = None, str(err)
    if info is not None and info.storage_identifier != 'mcap':
        msg = (
            f'{path} uses {info.storage_identifier} storage: h4 bag recover rebuilds MCAP bags only'
        )
        raise BagError(msg)
    if info is not None and info.relative_file_paths:
        files = [path / name for name in info.relative_file_paths]
        missing = [f.name for f in files if not f.is_file()]
        if missing:
            msg = f'{path / METADATA_FILE} lists {", ".join(missing)}, which is not in {path}'
            raise BagError(msg)
    else:
        files = sorted(path.glob('*.mcap'))
    if not files:
        msg = f'{path} holds no .mcap file: there is nothing to recover'
        raise BagError(msg)
    return files, info, problem


def _backup_name(file: Path) -> Path:
    candidate = file.with_name(file.name + '.orig')
    k = 1
    while candidate.exists():
        candidate = file.with_name(f'{file.name}.orig{k}')
        k += 1
    return candidate


def _rewrite(file: Path, backup: bool) -> tuple[FileRecovery, dict[str, str], list[TopicInfo]]:
    """Write a new indexed copy of what ``file`` holds; return the outcome, custom data, topics.

    Raises:
        BagError: nothing in the file can be read (not MCAP, empty).
    """
    found = salvage(file)
    problem = found.error or (
        'rewritten on request' if found.complete else 'it has no summary and footer'
    )
    tmp = file.with_name(file.name + '.recovering')
    tmp.unlink(missing_ok=True)
    writer = McapWriter(tmp, library=f'{writer_name()} (h4 bag recover)', flush_period=0.0)
    schema_ids = {s.id: writer.add_schema(s.name, s.encoding, s.data) for s in found.schemas}
    channel_ids: dict[int, int] = {}
    types: dict[int, str] = {}
    for ch in found.channels:
        schema = next((s for s in found.schemas if s.id == ch.schema_id), None)
        if schema is None:
            continue  # a channel without its schema: its messages cannot be typed
        channel_ids[ch.id] = writer.add_channel(
            schema_ids[schema.id], ch.topic, ch.message_encoding, ch.metadata
        )
        types[ch.id] = schema.name
    kept = 0
    start, end = 2**64, 0
    for (cid, log_time, publish_time, data), seq in zip(
        found.messages, found.sequences, strict=True
    ):
        new = channel_ids.get(cid)
        if new is None:
            continue
        writer.write_many(new, [data], [log_time], [publish_time], [seq])  # sequence kept
        kept += 1
        start, end = min(start, log_time), max(end, log_time)
    custom: dict[str, str] = {}
    for name, mapping in found.metadata:
        if name == CUSTOM_DATA_RECORD:
            custom.update(mapping)
    counts_by_old = {cid: 0 for cid in channel_ids}
    for cid, *_ in found.messages:
        if cid in counts_by_old:
            counts_by_old[cid] += 1
    topics = []
    for ch in found.channels:
        if ch.id not in channel_ids:
            continue
        try:
            qos = tuple(parse_qos(ch.metadata.get('offered_qos_profiles', '')))
        except ReaderError:
            qos = ()
        topics.append(
            TopicInfo(
                ch.topic,
                types[ch.id],
                ch.message_encoding,
                qos,
                ch.metadata.get('topic_type_hash', ''),
                counts_by_old[ch.id],
            )
        )
    recovered = (
        f'{datetime.now(UTC).isoformat(timespec="seconds")} by h4 bag recover: '
        f'{problem}; kept {kept} messages, discarded {found.discarded} bytes'
    )
    custom['recovered'] = recovered
    info = _bag_info([(file.name, kept, start if kept else 0, end)], topics, custom, None)
    writer.close(metadata={'rosbag2': serialized_metadata(info)})
    backup_path = None
    if backup:
        backup_path = _backup_name(file)
        file.rename(backup_path)
    tmp.replace(file)
    outcome = FileRecovery(
        file.name,
        True,
        problem,
        kept,
        found.partial_messages,
        found.valid_end,
        found.size - found.valid_end,
        backup_path.name if backup_path else None,
        start if kept else 0,
        end,
    )
    return outcome, custom, topics


def _summary_of(file: Path) -> tuple[FileRecovery, dict[str, str], list[TopicInfo]]:
    """A whole file: its counts and topics from its summary (nothing written)."""
    with McapFile(file) as mcap:
        counts = mcap.counts()
        stats = mcap.statistics
        topics = []
        for cid, ch in sorted(mcap.channels.items()):
            schema = mcap.schemas.get(ch.schema_id)
            try:
                qos = tuple(parse_qos(ch.metadata.get('offered_qos_profiles', '')))
            except ReaderError:
                qos = ()
            topics.append(
                TopicInfo(
                    ch.topic,
                    schema.name if schema else '',
                    ch.message_encoding,
                    qos,
                    ch.metadata.get('topic_type_hash', ''),
                    counts.get(cid, 0),
                )
            )
        custom = mcap.metadata(CUSTOM_DATA_RECORD) or {}
        n = mcap.message_count
        start = stats.message_start_time if stats and n else 0
        end = stats.message_end_time if stats and n else 0
        size = mcap.size
    return (FileRecovery(file.name, False, None, n, 0, size, 0, None, start, end), custom, topics)


def _bag_info(
    files: list[tuple[str, int, int, int]],
    topics: list[TopicInfo],
    custom: dict[str, str],
    old: BagInfo | None,
) -> BagInfo:
    merged: dict[str, TopicInfo] = {}
    for t in topics:
        if t.name in merged:
            prev = merged[t.name]
            merged[t.name] = prev._replace(message_count=prev.message_count + t.message_count)
        else:
            merged[t.name] = t
    if old is not None:  # keep what the old metadata knew better (hashes, QoS)
        for t in old.topics:
            if t.name in merged:
                m = merged[t.name]
                merged[t.name] = m._replace(
                    type_description_hash=m.type_description_hash or t.type_description_hash,
                    offered_qos_profiles=m.offered_qos_profiles or t.offered_qos_profiles,
                )
    with_messages = [f for f in files if f[1]]
    start = min((f[2] for f in with_messages), default=0)
    end = max((f[3] for f in with_messages), default=0)
    total = sum(f[1] for f in files)
    return BagInfo(
        storage_identifier='mcap',
        relative_file_paths=tuple(f[0] for f in files),
        starting_time=start,
        duration=end - start if with_messages else 0,
        message_count=total,
        topics=tuple(merged.values()),
        files=tuple(
            FileInfo(name, s if n else start, (e - s) if n else 0, n) for name, n, s, e in files
        ),
        custom_data=custom,
        ros_distro=old.ros_distro if old is not None and old.ros_distro else ros_distro(),
    )


def recover_bag(path: Path | str, *, backup: bool = True, force: bool = False) -> RecoverReport:
    """Recover the bag directory ``path`` in place.

    Args:
        path: the bag directory.
        backup: keep each rewritten original as ``<name>.mcap.orig``.
        force: rewrite every file, whole or not, and the metadata.

    Returns:
        What was found and done, file by file.

    Raises:
        BagError: not a directory, no MCAP file, a file with nothing readable in it.
    """
    path = Path(path)
    if not path.is_dir():
        msg = (
            f'bag {str(path)!r} not found'
            if not path.exists()
            else (f'{str(path)!r} is not a bag directory')
        )
        raise BagError(msg)
    files, old, metadata_problem = _storage_files(path)
    outcomes: list[FileRecovery] = []
    custom: dict[str, str] = dict(old.custom_data) if old is not None else {}
    topics: list[TopicInfo] = []
    for file in files:
        whole = True
        if not force:
            try:
                check_mcap_file(file, path)
                McapFile(file).close()
            except BagError:
                whole = False
        if whole and not force:
            outcome, file_custom, file_topics = _summary_of(file)
        else:
            outcome, file_custom, file_topics = _rewrite(file, backup)
        outcomes.append(outcome)
        for key, value in file_custom.items():
            custom.setdefault(key, value)
        if 'recovered' in file_custom:
            custom['recovered'] = file_custom['recovered']
        topics.extend(file_topics)
    rewritten = any(o.rewritten for o in outcomes)
    info = _bag_info(
        [(o.name, o.messages, o.start_ns, o.end_ns) for o in outcomes], topics, custom, old
    )
    write = rewritten or old is None or force
    if write:
        if metadata_problem and not rewritten:
            info = info._replace(
                custom_data={
                    **info.custom_data,
                    'recovered': (
                        f'{datetime.now(UTC).isoformat(timespec="seconds")} by h4 bag recover: '
                        f'metadata rebuilt ({metadata_problem})'
                    ),
                }
            )
        write_metadata(path, info)
    return RecoverReport(path, tuple(outcomes), write, info)
