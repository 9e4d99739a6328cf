"""Compilation of the 1 kHz hot paths with numba: one decorator, one cache, one warm-up.

The real-time kernels (the plant's substep integration, the controller's forward recurrence
and cascade law) are plain-float functions over small float64 arrays. :func:`kernel`
compiles them with numba in ``nopython`` mode:

* ``cache=True``: the machine code is written beside the module (``__pycache__``, or
  ``NUMBA_CACHE_DIR`` when set), so only the very first start of a fresh clone or install
  compiles; later processes load it in milliseconds;
* the GIL is kept (no ``nogil``): the kernels take microseconds, and a real-time thread that
  lets go of the GIL in the middle of its cycle hands it to whichever thread of the process
  is waiting (the executor, planning a move), then waits up to the switch interval to get it
  back, which turns a cycle of microseconds into one of hundreds;
* ``error_model="numpy"``: a division by zero gives inf/nan as numpy does (the callers check
  finiteness) instead of raising inside a real-time cycle;
* no ``fastmath``: the arithmetic is IEEE in the order written, so a kernel agrees with its
  numpy reference to rounding.

Formulas shared with h4_kinematics (the scalar statements of :mod:`h4_kinematics.scalar`,
plain Python run as it is by the kinematics) are compiled into the kernels that call them:
each is registered once with numba (:data:`SHARED`), and every kernel's cache entry is
stamped with the content of that module as well as its own, so that a change of a shared
formula recompiles the kernels (numba alone watches only the kernel's own file).

With ``NUMBA_DISABLE_JIT=1`` the same functions run as ordinary Python (slowly), which is how
a debugger or coverage sees them.

Compilation happens at the first call; the nodes call :func:`warm_up` (through their core
objects) before their loop thread starts, so that no cycle ever compiles.
"""

from __future__ import annotations

import hashlib
import inspect
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar, cast

import numba
from numba.extending import register_jitable

from h4_kinematics import scalar

__all__ = ["SHARED", "kernel", "warm_up"]

F = TypeVar("F", bound=Callable[..., object])

SHARED = (scalar,)
"""The modules of plain-Python statements that kernels call (every function is registered)."""


def _register(module: object) -> bytes:
    """Register every function of ``module`` with numba; return the digest of its source."""
    for _, fn in inspect.getmembers(module, inspect.isfunction):
        if fn.__module__ == getattr(module, "__name__", None):
            register_jitable(error_model="numpy", _nrt=False)(fn)
    source = Path(inspect.getfile(module)).read_bytes()  # type: ignore[arg-type]
    return hashlib.sha256(source).digest()


_SHARED_DIGEST = b"".join(_register(module) for module in SHARED)


def kernel(fn: F) -> F:
    """Compile ``fn`` as a real-time kernel (nopython, cached, GIL kept, IEEE maths)."""
    dispatcher = numba.njit(cache=True, error_model="numpy")(fn)
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    stamp = getattr(cache_file, "_source_stamp", None)
    if stamp is not None:  # the shared statements are part of what the cache entry holds
        cache_file._source_stamp = (stamp, _SHARED_DIGEST)  # type: ignore[union-attr]
    return cast(F, dispatcher)


def warm_up(*calls: Callable[[], object]) -> float:
    """Run each zero-argument call once (compiling or loading its kernels); return seconds.

    Args:
        calls: closures that call the kernels with representative arguments.

    Returns:
        The wall time the calls took (s): the first start's compile cost, or the cache load.
    """
    t0 = time.perf_counter()
    for call in calls:
        call()
    return time.perf_counter() - t0
