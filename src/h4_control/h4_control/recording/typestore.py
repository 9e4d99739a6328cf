"""Message definitions for bags: a rosbags typestore that knows every type of the h4 graph.

The typestore starts from rosbags' ROS 2 Jazzy store (``std_msgs``, ``sensor_msgs``,
``geometry_msgs``, ``diagnostic_msgs``, ...) and learns any other type on demand from the
``.msg`` files its package installs (``share/<package>/msg/<Name>.msg``, found through the
ament index, or in directories given explicitly), together with the types those refer to.
:func:`message_definition` then gives the text a bag embeds for a topic (the ``ros2msg``
concatenation that ``ros2 bag``, Foxglove and PlotJuggler parse) and its RIHS01 type hash.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from h4_control.errors import UnknownTypeError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator

    from rosbags.typesys.store import Typestore

__all__ = [
    "H4_INTERFACES",
    "ament_msg_file",
    "ensure_registered",
    "h4_typestore",
    "message_definition",
    "new_message",
    "register_msg_dir",
]

H4_INTERFACES = 'h4_interfaces'

# The package source of the h4 interfaces, for use without an installed workspace.
_SOURCE_MSG_DIR = Path(__file__).resolve().parents[3] / H4_INTERFACES / 'msg'


def ament_msg_file(msgtype: str) -> Path | None:
    """Return the installed ``.msg`` file of ``msgtype`` (``pkg/msg/Name``), or None.

    Looks in ``share/<pkg>/msg/`` of the package's ament prefix (``AMENT_PREFIX_PATH``).
    """
    package, _, name = msgtype.split('/', 2) if msgtype.count('/') == 2 else (msgtype, '', '')
    if not name:
        return None
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        path = Path(get_package_share_directory(package)) / 'msg' / f'{name}.msg'
    except (PackageNotFoundError, ValueError, KeyError):
        return None
    return path if path.is_file() else None


def register_msg_dir(typestore: Typestore, directory: Path, package: str) -> list[str]:
    """Register every ``*.msg`` of ``directory`` as ``package/msg/<stem>``.

    Args:
        typestore: the store to extend (in place).
        directory: a directory of ``.msg`` files.
        package: the package name the types belong to.

    Returns:
        The type names registered, sorted.
    """
    typs: dict[str, Any] = {}
    for path in sorted(directory.glob('*.msg')):
        typs.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
    typestore.register(typs)
    return sorted(typs)


def _referenced(fielddefs: Any) -> Iterator[str]:
    """Yield the complex type names that the field definitions of one type refer to."""
    _consts, fields = fielddefs

    def walk(desc: Any) -> Iterator[str]:
        kind, rest = desc
        if kind == Nodetype.NAME:
            yield rest
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            yield from walk(rest[0])

    for _name, desc in fields:
        yield from walk(desc)


def ensure_registered(
    typestore: Typestore,
    msgtype: str,
    find: Callable[[str], Path | None] = ament_msg_file,
) -> None:
    """Make sure ``msgtype`` and every type it refers to are in ``typestore``.

    Args:
        typestore: the store to extend (in place).
        msgtype: a ROS 2 message type, ``pkg/msg/Name``.
        find: returns the ``.msg`` file of a type, or None (default: the ament index).

    Raises:
        UnknownTypeError: when the definition of ``msgtype`` or of a type it uses is not found.
    """
    pending = [msgtype]
    seen: set[str] = set()
    typs: dict[str, Any] = {}
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        if name in typestore.fielddefs:
            fielddefs = typestore.fielddefs[name]
        else:
            path = find(name)
            if path is None:
                msg = (
                    f'no message definition for {name!r}'
                    + ('' if name == msgtype else f' (used by {msgtype!r})')
                    + ': its package does not install msg/<Name>.msg on AMENT_PREFIX_PATH'
                )
                raise UnknownTypeError(msg)
            found = get_types_from_msg(path.read_text(), name)
            typs.update(found)
            fielddefs = found[name]
        pending.extend(_referenced(fielddefs))
    if typs:
        typestore.register(typs)


def h4_typestore(msg_dirs: Iterable[tuple[Path, str]] | None = None) -> Typestore:
    """Return a Jazzy typestore that also holds the ``h4_interfaces`` messages.

    Args:
        msg_dirs: ``(directory, package)`` pairs of ``.msg`` files to register; default: the
            installed ``share/h4_interfaces/msg`` if the ament index has it, else the package
            source beside this one (``src/h4_interfaces/msg``).

    Returns:
        A new typestore (independent of any other).

    Raises:
        UnknownTypeError: when no ``h4_interfaces`` message definitions can be found.
    """
    typestore = get_typestore(Stores.ROS2_JAZZY)
    if msg_dirs is None:
        installed = ament_msg_file(f'{H4_INTERFACES}/msg/ControllerState')
        directory = installed.parent if installed is not None else _SOURCE_MSG_DIR
        if not directory.is_dir():
            msg = f'no h4_interfaces message definitions: neither installed nor in {directory}'
            raise UnknownTypeError(msg)
        msg_dirs = [(directory, H4_INTERFACES)]
    for directory, package in msg_dirs:
        register_msg_dir(typestore, Path(directory), package)
    return typestore


def message_definition(typestore: Typestore, msgtype: str) -> tuple[str, str]:
    """Return the ``ros2msg`` definition text of ``msgtype`` and its RIHS01 type hash.

    The text is the type's own definition followed by each type it uses, separated by the
    ``====...`` / ``MSG: pkg/Name`` lines of rosbag2's MCAP schemas.

    Raises:
        UnknownTypeError: when ``msgtype`` (or a type it uses) is not in the store.
    """
    try:
        text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        return text, typestore.hash_rihs01(msgtype)
    except Exception as err:  # rosbags raises TypesysError / KeyError for unknown types
        msg = f'cannot build the message definition of {msgtype!r}: {err}'
        raise UnknownTypeError(msg) from None


_BASE_DEFAULTS: dict[str, Any] = {'bool': False, 'string': '', 'wstring': ''}
_NUMPY_TYPES = {
    'bool': np.bool_,
    'byte': np.uint8,
    'char': np.uint8,
    'octet': np.uint8,
    'int8': np.int8,
    'uint8': np.uint8,
    'int16': np.int16,
    'uint16': np.uint16,
    'int32': np.int32,
    'uint32': np.uint32,
    'int64': np.int64,
    'uint64': np.uint64,
    'float32': np.float32,
    'float64': np.float64,
}


def _default(typestore: Typestore, desc: Any) -> Any:
    kind, rest = desc
    if kind == Nodetype.BASE:
        name = rest[0]
        return _BASE_DEFAULTS.get(name, 0.0 if name.startswith('float') else 0)
    if kind == Nodetype.NAME:
        return new_message(typestore, rest)
    (sub_kind, sub_rest), length = rest
    if kind == Nodetype.ARRAY and sub_kind == Nodetype.BASE and sub_rest[0] in _NUMPY_TYPES:
        return np.zeros(length, dtype=_NUMPY_TYPES[sub_rest[0]])
    if kind == Nodetype.ARRAY:
        return [_default(typestore, rest[0]) for _ in range(length)]
    if sub_kind == Nodetype.BASE and sub_rest[0] in _NUMPY_TYPES:
        return np.zeros(0, dtype=_NUMPY_TYPES[sub_rest[0]])
    return []


def new_message(typestore: Typestore, msgtype: str, **fields: Any) -> Any:
    """Build a rosbags message of ``msgtype``, every field not given at its zero value.

    Args:
        typestore: a store that knows ``msgtype`` and the types it uses.
        msgtype: ``pkg/msg/Name``.
        **fields: values of some fields (the others are 0, '', False, zero arrays, []).

    Returns:
        A message object that ``typestore.serialize_cdr(msg, msgtype)`` serializes.

    Raises:
        UnknownTypeError: ``msgtype`` is not in the store, or a field name is not one of it.

    >>> ts = h4_typestore()
    >>> new_message(ts, 'h4_interfaces/msg/DriveCommand', seq=3).seq
    3
    """
    if msgtype not in typestore.fielddefs:
        msg = f'{msgtype!r} is not in the typestore'
        raise UnknownTypeError(msg)
    _consts, field_defs = typestore.fielddefs[msgtype]
    unknown = set(fields) - {name for name, _ in field_defs}
    if unknown:
        msg = f'{msgtype} has no field(s) {", ".join(sorted(unknown))}'
        raise UnknownTypeError(msg)
    values = {
        name: fields[name] if name in fields else _default(typestore, desc)
        for name, desc in field_defs
    }
    return typestore.types[msgtype](**values)
