"""Fast DDS shared-memory files that outlived their processes, found and removed before a start.

A process that dies without closing its DDS participant (SIGKILL, a crash) leaves its
shared-memory ports and segments in ``/dev/shm``. Port names do not depend on the ROS domain
(``fastrtps_port7001`` is the second participant's of every domain), so the next participant
that gets the same index opens the dead one's port: its health check waits for a listener that
never answers, three times 333 ms, holding the port's named mutex, and every process that
opens the port meanwhile waits with it, its participant's sends blocked (doc/realtime.md,
"Fast DDS's shared-memory ports"). :func:`remove_stale_files` deletes the files of ports and
segments that no live process maps.
"""

from __future__ import annotations

import os
import re
import time
from pathlib import Path

SHM_DIR = Path('/dev/shm')
PROC_DIR = Path('/proc')
MIN_AGE = 5.0  # s: a file younger than this may be one a live process is setting up
# Fast DDS's files: port segments, participant segments with their lock files, and the ports'
# named mutexes (POSIX semaphores, ``sem.`` + name).
FASTDDS_FILE = re.compile(r'^(sem\.)?fastrtps_(port\d+(_mutex)?|[0-9a-f]{16}(_el)?)$')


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


def stale_files(
    shm_dir: Path = SHM_DIR,
    mapped: set[str] | None = None,
    now: float | None = None,
    min_age: float = MIN_AGE,
) -> list[Path]:
    """Fast DDS's files in ``shm_dir`` that no live process maps, older than ``min_age`` (s).

    A participant segment's lock file (``..._el``, opened, never mapped) and a port's named
    mutex (``sem....._mutex``, mapped only while a process opens the port) are stale when what
    they belong to is: unmapped, or gone.
    """
    mapped = mapped_files(shm_dir=shm_dir) if mapped is None else mapped
    now = time.time() if now is None else now
    names = {p.name for p in shm_dir.iterdir() if FASTDDS_FILE.match(p.name)}
    out = []
    for name in sorted(names):
        path = shm_dir / name
        if owner_of(name) in mapped or name in mapped:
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


def remove_stale_files(shm_dir: Path = SHM_DIR, min_age: float = MIN_AGE) -> list[str]:
    """Remove :func:`stale_files`; return the names removed (not those removed meanwhile)."""
    removed = []
    for path in stale_files(shm_dir, min_age=min_age):
        try:
            os.unlink(path)
        except FileNotFoundError:
            continue
        except PermissionError:  # another user's: not ours to remove
            continue
        removed.append(path.name)
    return removed
