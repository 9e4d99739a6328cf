"""The processes a node starts: never under the real-time policy of the thread that starts them.

A process inherits the scheduling policy of the thread that starts it. Started from a thread
under SCHED_FIFO, a child's whole start-up (its interpreter, its imports, its kernels: hundreds
of milliseconds of CPU) runs above every thread of the default policy and level with the
threads of the loops' processes at SCHED_FIFO 1 that hand the GIL back to the loops, which
then wait behind it (``doc/realtime.md``, "The rest of the process").
"""

from __future__ import annotations

import contextlib
import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator

__all__ = ["children_at_default_policy"]


@contextlib.contextmanager
def children_at_default_policy() -> Iterator[None]:
    """Run the block with the calling thread under the default policy, then restore its own.

    Start children inside it (``subprocess.Popen``): they start under the default policy. Other
    threads keep theirs. Should the OS refuse the thread its policy back (it granted it once),
    the thread stays under the default policy.
    """
    try:
        policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    except (AttributeError, OSError):  # no scheduling policies here: nothing to leave
        yield
        return
    if policy == os.SCHED_OTHER:
        yield
        return
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.sched_setscheduler(0, policy, param)
