"""Every thread of a real-time process under SCHED_FIFO: the loop's input and its GIL.

:func:`process_threads` lists the threads from ``/proc/self/task``; :func:`raise_threads`
puts the middleware's threads just below the loop and every other thread at a low
SCHED_FIFO priority, and says in one :class:`~h4_control.realtime.os_setup.SetupStep` what
the OS granted. Why the loop needs them: ``doc/realtime.md`` (The rest of the process).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from h4_control.realtime.os_setup import SetupStep, set_fifo_priority

MIDDLEWARE_PREFIXES = ('dds.',)
"""Name prefix of Fast DDS's threads (receive ports, events, shared-memory watchdog)."""
TASKS = Path('/proc/self/task')
"""This process's threads, one directory per kernel thread id."""


class ProcessThread(NamedTuple):
    """One thread of this process.

    Attributes:
        tid: kernel thread id.
        name: the thread's name (``comm``, at most 15 characters).
        policy: its scheduling policy (``os.SCHED_OTHER``, ``os.SCHED_FIFO``, ...).
    """

    tid: int
    name: str
    policy: int

    @property
    def middleware(self) -> bool:
        """True for a thread of the middleware (by its name)."""
        return self.name.startswith(MIDDLEWARE_PREFIXES)


def process_threads(task_dir: Path = TASKS) -> list[ProcessThread]:
    """The threads of this process, sorted by id (empty without ``/proc``).

    Args:
        task_dir: the process's task directory.
    """
    found = []
    try:
        tasks = list(task_dir.iterdir())
    except OSError:
        return []
    for task in tasks:
        try:
            tid = int(task.name)
            name = (task / 'comm').read_text().strip()
            policy = os.sched_getscheduler(tid)
        except (OSError, ValueError):  # the thread ended meanwhile
            continue
        found.append(ProcessThread(tid, name, policy))
    return sorted(found)


def raise_threads(
    middleware_priority: int, process_priority: int, task_dir: Path = TASKS
) -> SetupStep:
    """Put this process's threads under SCHED_FIFO; leave those already real-time alone.

    Args:
        middleware_priority: priority of the middleware's threads (1..98; 0 = leave them).
        process_priority: priority of every other thread under the default policy (the
            executor's, the main one; 0 = leave them).
        task_dir: the process's task directory.

    Returns:
        What holds now: granted with the counts of threads raised, or refused with the OS's
        reason and what it means.
    """
    if middleware_priority <= 0 and process_priority <= 0:
        return SetupStep(True, 'the other threads under the default policy')
    ordinary = [t for t in process_threads(task_dir) if t.policy == os.SCHED_OTHER]
    wanted = [(t, middleware_priority if t.middleware else process_priority) for t in ordinary]
    plan = [(t, priority) for t, priority in wanted if priority > 0]
    for thread, priority in plan:
        why = set_fifo_priority(priority, thread.tid)
        if why is not None:
            return SetupStep(
                False,
                f'thread {thread.name} ({thread.tid}): {why}: a busy machine can hold the'
                ' loop\'s input and the GIL back from it',
            )
    middleware = sum(1 for t, _ in plan if t.middleware)
    parts = []
    if middleware_priority > 0:
        parts.append(f'{middleware} middleware threads at SCHED_FIFO {middleware_priority}')
    if process_priority > 0:
        parts.append(f'{len(plan) - middleware} others at SCHED_FIFO {process_priority}')
    return SetupStep(True, ', '.join(parts))
