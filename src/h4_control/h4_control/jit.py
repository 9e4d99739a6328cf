"""Compilation of the 1 kHz hot paths with numba: one decorator, one cache, one warm-up.

:func:`kernel` compiles in ``nopython`` mode, cached, GIL kept, numpy's error model, no
fastmath; the shared statements of :mod:`h4_kinematics.scalar` (:data:`SHARED`) are stamped
into each kernel's cache entry. :func:`warm_up` compiles before the loop starts. Why each
choice: ``doc/conventions.md`` (Compiled kernels).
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
