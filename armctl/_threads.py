"""Blocks of patients on threads: how the numpy steps of one process use every core.

The heavy numpy steps of a batch (the eigendecompositions and products of
the ETDRK4 coefficients, the numpy twins of the error statistics and of the
reference torques) work patient by patient, so a batch can be cut into
blocks that run on threads: numpy releases the GIL inside LAPACK, ``matmul``
and its element-wise loops. Each patient's numbers are computed by the same
code whatever block it is in, so the results do not depend on the number of
threads.

Threads are used in the main process only, and only during the call (a pool per
call: no thread is left running when the process later forks). Worker processes
(an :class:`armctl.Engine`'s executor) already share the cores and run their
blocks one after the other — the rule of
:func:`armctl.kernels.compiled_kernel` for numba's threads. While an engine
runs, its ``threads`` (:func:`thread_limit`) decide instead.
"""

from __future__ import annotations

import contextlib
import contextvars
import multiprocessing
import os
import threading
from concurrent.futures import ThreadPoolExecutor

__all__ = ["thread_count", "thread_limit", "map_blocks"]

_LIMIT: contextvars.ContextVar = contextvars.ContextVar("armctl_threads", default=None)


def thread_count() -> int:
    """Threads a batch may use here: the :func:`thread_limit` if one is set, else all
    cores in the main process and 1 in a worker."""
    limit = _LIMIT.get()
    if limit is not None:
        return limit
    if multiprocessing.parent_process() is not None:
        return 1
    return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def thread_limit(threads: int | None):
    """Within the block (this thread), :func:`thread_count` is ``threads`` (None: unchanged)."""
    if threads is None:
        yield
        return
    token = _LIMIT.set(threads)
    try:
        yield
    finally:
        _LIMIT.reset(token)


def map_blocks(fn, n: int, block: int | None = None) -> list:
    """``[fn(slice) for slice in blocks of range(n)]``, the blocks run on threads.

    Parameters
    ----------
    fn : callable
        ``fn(s)`` for a ``slice`` of patients; it writes its own rows of
        preallocated outputs (or returns a value).
    n : int
        Number of patients.
    block : int, optional
        Patients per block; default: ``n`` split evenly over the threads.

    Returns
    -------
    list
        The return values, in block order.
    """
    threads = thread_count()
    if block is None:
        block = max(1, -(-n // threads))
    slices = [slice(a, min(a + block, n)) for a in range(0, n, block)]
    if threads == 1 or len(slices) <= 1 or threading.current_thread().name.startswith(
            "armctl-block"):
        return [fn(s) for s in slices]
    # A pool per call (~0.1 ms): no thread outlives the call, so a later fork (the report's
    # child, worker processes) starts from a process with no extra threads.
    with ThreadPoolExecutor(max_workers=min(threads, len(slices)),
                            thread_name_prefix="armctl-block") as pool:
        return list(pool.map(fn, slices))
