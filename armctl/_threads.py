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

:func:`serial_blas` is the other half: code whose BLAS calls would change in the
last bit with the BLAS's own thread count (the optimizer, the batched step
metrics) runs them on one BLAS thread.
"""

from __future__ import annotations

import contextlib
import contextvars
import ctypes
import functools
import multiprocessing
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

__all__ = ["thread_count", "thread_limit", "map_blocks", "serial_blas"]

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


# (setter, getter) of the thread count of the BLAS libraries numpy and scipy load: OpenBLAS
# under its own names and those of the scipy-openblas wheels (prefix scipy_, 64-bit-integer
# suffix 64_), and MKL
_BLAS_THREAD_API = tuple((f"{pre}openblas_set_num_threads{suf}",
                          f"{pre}openblas_get_num_threads{suf}")
                         for pre in ("", "scipy_") for suf in ("", "64_")) + (
    ("MKL_Set_Num_Threads", "MKL_Get_Max_Threads"),)


def _loaded_libraries() -> list[str]:
    """Paths of the shared libraries that may hold a BLAS: mapped into this process (Linux),
    else those bundled with numpy's and scipy's wheels."""
    maps = Path("/proc/self/maps")
    if maps.exists():
        # address, permissions, offset, device, inode, path (absent for anonymous memory)
        fields = (line.split(None, 5) for line in maps.read_text().splitlines())
        return sorted({f[5].strip() for f in fields if len(f) == 6 and ".so" in f[5]})
    import numpy
    import scipy

    found = []
    for pkg in (numpy, scipy):
        root = Path(pkg.__file__).parent
        for d in (root.parent / f"{pkg.__name__}.libs", root / ".dylibs"):
            found += [str(f) for f in d.glob("*") if f.suffix in (".so", ".dylib", ".dll")]
    return sorted(found)


@functools.cache
def _blas_controls() -> tuple:
    """``(set_threads, get_threads)`` of every BLAS loaded in this process."""
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS before the search)

    controls = []
    for path in _loaded_libraries():
        name = Path(path).name.lower()
        if "openblas" not in name and "mkl_rt" not in name:
            continue
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for setter, getter in _BLAS_THREAD_API:
            if hasattr(lib, setter) and hasattr(lib, getter):
                get = getattr(lib, getter)
                get.restype = ctypes.c_int
                controls.append((getattr(lib, setter), get))
                break
    return tuple(controls)


_serial_lock = threading.Lock()
_serial_depth = 0
_serial_saved: list = []


@contextlib.contextmanager
def serial_blas():
    """Run the block with every loaded BLAS on one thread (its previous count restored after).

    OpenBLAS splits some operations over its threads in an order that depends on
    their number even for tiny operands (its packed triangular product ``dtpmv``
    from n = 5 on, which SciPy's SLSQP uses for its quasi-Newton matrix; ``dgemm``
    from about 80 × 80 × 80), so their last bits change with the thread count.
    Inside this block they do not. Reentrant and safe to enter from several
    threads: the count is restored when the last block ends.

    Notes
    -----
    Covers OpenBLAS (the BLAS of numpy's and scipy's wheels) and MKL; on Linux every
    such library loaded in the process, elsewhere those bundled with numpy's and
    scipy's wheels. Set ``OPENBLAS_NUM_THREADS=1`` (or your BLAS's equivalent) for
    others.
    """
    global _serial_depth, _serial_saved
    with _serial_lock:
        if _serial_depth == 0:
            _serial_saved = [(set_, get()) for set_, get in _blas_controls()]
            for set_, _ in _serial_saved:
                set_(1)
        _serial_depth += 1
    try:
        yield
    finally:
        with _serial_lock:
            _serial_depth -= 1
            if _serial_depth == 0:
                for set_, n in _serial_saved:
                    set_(n)
