"""Fast DDS shared-memory files that outlived their processes, found and removed before a start.

A process that dies without closing its DDS participant (SIGKILL, a crash) leaves its
shared-memory ports and segments in ``/dev/shm``. Port names do not depend on the ROS domain
(``fastrtps_port7001`` is the second participant's of every domain), so the next participant
that gets the same index opens the dead one's port: its health check waits for a listener that
never answers, three times 333 ms, holding the port's named mutex, and every process that
opens the port meanwhile waits with it, its participant's sends blocked (doc/realtime.md,
"Fast DDS's shared-memory ports"). :func:`remove_stale_files` deletes the files of segments
that no live process maps, and of ports whose listener is gone: no live process maps them, or
nobody binds their number as a UDP port (each participant binds the UDP port of each of its
shared-memory ports; a dead one's port stays mapped by the live processes that sent to it).
A participant with shared memory and no UDP transport would have its ports taken for dead:
h4's always have both (rmw_fastrtps's LOCALHOST range), other configurations are not checked.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

SHM_DIR = Path('/dev/shm')
PROC_DIR = Path('/proc')
UDP_TABLES = (Path('/proc/net/udp'), Path('/proc/net/udp6'))
MIN_AGE = 5.0  # s: a file younger than this may be one a live process is setting up
# Fast DDS's files: port segments, participant segments with their lock files, and the ports'
# named mutexes (POSIX semaphores, ``sem.`` + name).
FASTDDS_FILE = re.compile(r'^(sem\.)?fastrtps_(port\d+(_mutex)?|[0-9a-f]{16}(_el)?)$')
PORT = re.compile(r'^fastrtps_port(\d+)$')


def mapped_files(proc_dir: Path = PROC_DIR, shm_dir: Path = SHM_DIR) -> set[str]:
    """The names of the files of ``shm_dir`` that a live process maps (from ``/proc/*/maps``)."""
    prefix = f'{shm_dir}/'
    names: set[str] = set()
    for entry in proc_dir.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            text = (entry / 'maps').read_text()
        except OSError:  # exited meanwhile, or not ours to read
            continue
        for line in text.splitlines():
            at = line.find(prefix)
            if at >= 0:
                names.add(line[at + len(prefix) :].split(' (deleted)')[0].strip())
    return names


def bound_udp_ports(tables: tuple[Path, ...] = UDP_TABLES) -> set[int] | None:
    """The local port numbers of the machine's UDP sockets; None when no table is readable."""
    ports: set[int] = set()
    read = False
    for table in tables:
        try:
            lines = table.read_text().splitlines()[1:]
        except OSError:
            continue
        read = True
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ':' in fields[1]:
                ports.add(int(fields[1].rsplit(':', 1)[1], 16))
    return ports if read else None


def stale_files(
    shm_dir: Path = SHM_DIR,
    mapped: set[str] | None = None,
    now: float | None = None,
    min_age: float = MIN_AGE,
    bound: set[int] | None = None,
) -> list[Path]:
    """Fast DDS's files in ``shm_dir`` whose owner is gone, older than ``min_age`` (s).

    A segment is gone when no live process maps it; a port, also when no live process binds
    its number as a UDP port (``bound``, default :func:`bound_udp_ports`; not checked when
    unknown). A participant segment's lock file (``..._el``) and a port's named mutex
    (``sem....._mutex``, mapped only while a process opens the port) go with what they
    belong to.
    """
    mapped = mapped_files(shm_dir=shm_dir) if mapped is None else mapped
    bound = bound_udp_ports() if bound is None else bound
    now = time.time() if now is None else now
    names = {p.name for p in shm_dir.iterdir() if FASTDDS_FILE.match(p.name)}
    out = []
    for name in sorted(names):
        path = shm_dir / name
        owner = owner_of(name)
        port = PORT.match(owner)
        listener_gone = bound is not None and port is not None and int(port[1]) not in bound
        if (owner in mapped or name in mapped) and not listener_gone:
            continue
        try:
            age = now - path.stat().st_mtime
        except FileNotFoundError:
            continue
        if age >= min_age:
            out.append(path)
    return out


def owner_of(name: str) -> str:
    """The port or segment a Fast DDS file belongs to (itself for a port or a segment)."""
    if name.startswith('sem.') and name.endswith('_mutex'):
        return name[len('sem.') : -len('_mutex')]
    return name.removesuffix('_el')


def remove_stale_files(
    shm_dir: Path = SHM_DIR, min_age: float = MIN_AGE, bound: set[int] | None = None
) -> list[str]:
    """Remove :func:`stale_files`; return the names removed (not those removed meanwhile)."""
    removed = []
    for path in stale_files(shm_dir, min_age=min_age, bound=bound):
        try:
            os.unlink(path)
        except FileNotFoundError:
            continue
        except PermissionError:  # another user's: not ours to remove
            continue
        removed.append(path.name)
    return removed
