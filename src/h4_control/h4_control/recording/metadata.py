"""A bag's ``metadata.yaml``: what rosbag2 (format version 9, ROS 2 Jazzy) writes and reads.

:class:`BagInfo` holds every field of ``rosbag2_bagfile_information``; :func:`dump_metadata`
renders it the way ``ros2 bag record`` does (``ros2 bag info``, rosbags and the ``h4`` tools
read it), :func:`write_metadata` writes it atomically (a temporary file, then a rename) and
:func:`load_metadata` reads and checks one. ``ros_distro`` is the distribution whose message
definitions the bag carries (``jazzy``, or ``ROS_DISTRO`` when set); the writing library is
named in ``custom_data`` (``writer``), as rosbag2 leaves that field to its users.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import yaml
from rosbags.rosbag2.errors import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from h4_control.errors import BagError

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from rosbags.interfaces import Qos

__all__ = [
    "METADATA_FILE",
    "METADATA_VERSION",
    "BagInfo",
    "FileInfo",
    "TopicInfo",
    "dump_metadata",
    "load_metadata",
    "qos_yaml",
    "ros_distro",
    "serialized_metadata",
    "write_metadata",
]

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9  # rosbag2 in Jazzy
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)  # libyaml when there, else Python


def ros_distro() -> str:
    """The ROS 2 distribution bags are written for: ``ROS_DISTRO``, else ``jazzy``."""
    return os.environ.get('ROS_DISTRO') or 'jazzy'


class TopicInfo(NamedTuple):
    """One topic of a bag."""

    name: str
    type: str  # pkg/msg/Name
    serialization_format: str  # cdr
    offered_qos_profiles: tuple[Qos, ...]
    type_description_hash: str  # RIHS01_..., '' when unknown
    message_count: int


class FileInfo(NamedTuple):
    """One storage file of a bag (times in ns)."""

    path: str  # relative to the bag directory
    starting_time: int  # ns since the epoch
    duration: int  # ns
    message_count: int


class BagInfo(NamedTuple):
    """``rosbag2_bagfile_information`` of a bag (times in ns)."""

    storage_identifier: str  # mcap
    relative_file_paths: tuple[str, ...]
    starting_time: int  # ns since the epoch, first message's log time
    duration: int  # ns, last minus first log time
    message_count: int
    topics: tuple[TopicInfo, ...]
    files: tuple[FileInfo, ...]
    custom_data: dict[str, str]
    ros_distro: str
    compression_format: str = ''
    compression_mode: str = ''
    version: int = METADATA_VERSION

    @property
    def end_time(self) -> int:
        """Log time of the last message (ns since the epoch)."""
        return self.starting_time + self.duration


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """The ``offered_qos_profiles`` text of an MCAP channel (rosbag2's YAML list)."""
    if not profiles:
        return ''
    return yaml.safe_dump(
        dump_qos_v9(list(profiles)), sort_keys=False, default_flow_style=False
    ).strip()


def _as_dict(info: BagInfo) -> dict[str, Any]:
    return {
        'version': info.version,
        'storage_identifier': info.storage_identifier,
        'duration': {'nanoseconds': int(info.duration)},
        'starting_time': {'nanoseconds_since_epoch': int(info.starting_time)},
        'message_count': int(info.message_count),
        'topics_with_message_count': [
            {
                'topic_metadata': {
                    'name': t.name,
                    'type': t.type,
                    'serialization_format': t.serialization_format,
                    'offered_qos_profiles': dump_qos_v9(list(t.offered_qos_profiles)),
                    'type_description_hash': t.type_description_hash,
                },
                'message_count': int(t.message_count),
            }
            for t in info.topics
        ],
        'compression_format': info.compression_format,
        'compression_mode': info.compression_mode,
        'relative_file_paths': list(info.relative_file_paths),
        'files': [
            {
                'path': f.path,
                'starting_time': {'nanoseconds_since_epoch': int(f.starting_time)},
                'duration': {'nanoseconds': int(f.duration)},
                'message_count': int(f.message_count),
            }
            for f in info.files
        ],
        'custom_data': dict(info.custom_data) or None,
        'ros_distro': info.ros_distro,
    }


def dump_metadata(info: BagInfo) -> str:
    """Render ``metadata.yaml`` (the ``rosbag2_bagfile_information`` document)."""
    return yaml.safe_dump(
        {'rosbag2_bagfile_information': _as_dict(info)},
        sort_keys=False,
        default_flow_style=False,
        allow_unicode=True,
    )


def serialized_metadata(info: BagInfo) -> Mapping[str, str]:
    """The ``rosbag2`` metadata record of an MCAP file (``serialized_metadata``)."""
    return {
        'serialized_metadata': yaml.safe_dump(
            _as_dict(info), sort_keys=False, default_flow_style=False
        ).strip()
    }


def write_metadata(directory: Path | str, info: BagInfo) -> Path:
    """Write ``directory/metadata.yaml`` atomically; return its path."""
    path = Path(directory) / METADATA_FILE
    tmp = path.with_name(METADATA_FILE + '.tmp')
    with tmp.open('w', encoding='utf-8') as f:
        f.write(dump_metadata(info))
        f.flush()
        os.fsync(f.fileno())
    tmp.replace(path)
    return path


def _ns(node: Any, key: str, where: str) -> int:
    try:
        return int(node[key])
    except (KeyError, TypeError, ValueError):
        msg = f'{where}: {key} is missing or not an integer'
        raise BagError(msg) from None


def load_metadata(directory: Path | str) -> BagInfo:
    """Read and check ``directory/metadata.yaml``.

    Raises:
        BagError: the file is missing, is not YAML, or lacks a field rosbag2 requires; the
            message names the file.
    """
    path = Path(directory) / METADATA_FILE
    try:
        doc = yaml.load(path.read_text(encoding='utf-8'), Loader=_LOADER)
    except FileNotFoundError:
        msg = f'{path} not found'
        raise BagError(msg) from None
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as err:
        msg = f'{path} cannot be read: {err}'
        raise BagError(msg) from None
    where = str(path)
    if not isinstance(doc, dict) or not isinstance(
        info := doc.get('rosbag2_bagfile_information'), dict
    ):
        msg = f'{where} has no rosbag2_bagfile_information: not a rosbag2 metadata file'
        raise BagError(msg)
    try:
        topics = tuple(
            TopicInfo(
                name=str(t['topic_metadata']['name']),
                type=str(t['topic_metadata']['type']),
                serialization_format=str(t['topic_metadata'].get('serialization_format', 'cdr')),
                offered_qos_profiles=tuple(
                    parse_qos(t['topic_metadata'].get('offered_qos_profiles') or [])
                ),
                type_description_hash=str(t['topic_metadata'].get('type_description_hash', '')),
                message_count=int(t.get('message_count', 0)),
            )
            for t in info.get('topics_with_message_count') or []
        )
        files = tuple(
            FileInfo(
                str(f['path']),
                _ns(f['starting_time'], 'nanoseconds_since_epoch', where),
                _ns(f['duration'], 'nanoseconds', where),
                int(f.get('message_count', 0)),
            )
            for f in info.get('files') or []
        )
        custom = info.get('custom_data') or {}
        return BagInfo(
            storage_identifier=str(info['storage_identifier']),
            relative_file_paths=tuple(str(p) for p in info.get('relative_file_paths') or []),
            starting_time=_ns(info['starting_time'], 'nanoseconds_since_epoch', where),
            duration=_ns(info['duration'], 'nanoseconds', where),
            message_count=int(info.get('message_count', 0)),
            topics=topics,
            files=files,
            custom_data={str(k): str(v) for k, v in custom.items()},
            ros_distro=str(info.get('ros_distro', '')),
            compression_format=str(info.get('compression_format') or ''),
            compression_mode=str(info.get('compression_mode') or ''),
            version=int(info.get('version', 0)),
        )
    except (KeyError, TypeError, ValueError, AttributeError, ReaderError) as err:
        msg = f'{where} lacks a field rosbag2 requires or has a bad one ({err!r})'
        raise BagError(msg) from None
