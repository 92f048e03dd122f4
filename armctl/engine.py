"""Where and how many simulations run: the execution settings, in one object.

Every function of armctl that runs many simulations (:func:`armctl.monte_carlo`,
:func:`armctl.compare_controllers`, :func:`armctl.sensitivity`) takes
``engine=``, an :class:`Engine`; its physics arguments stay in its own
signature. The work is cut into independent chunks of patients; the engine
runs them in this process (on ``threads`` threads) or on any
:class:`concurrent.futures.Executor` — a :class:`~concurrent.futures.ProcessPoolExecutor`
(:func:`process_pool` makes one whose workers never outlive this process),
Dask's ``client.get_executor()``, loky — and hands the results back in chunk
order. Each patient's numbers depend on its own data only (patients are
seeded one by one), so the results are the same whatever the executor.

Examples
--------
>>> from concurrent.futures import ThreadPoolExecutor
>>> from armctl import ArmParameters, Engine, monte_carlo
>>> with ThreadPoolExecutor(2) as pool:
...     r = monte_carlo(ArmParameters.thesis(), n=4, seed=1,
...                     engine=Engine(executor=pool, chunk_size=2, quiet=True))
>>> r.status.tolist()
['ok', 'ok', 'ok', 'ok']
"""

from __future__ import annotations

import os
import sys
import threading
import time
import weakref
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from dataclasses import dataclass

from . import kernels
from ._io import forked_child_signals, signals_deferred
from ._progress import progress
from ._threads import thread_limit
from ._validate import check_bool, check_choice, check_int

__all__ = ["DEFAULT_CHUNK_SIZE", "Engine", "as_engine", "process_pool"]

#: Patients per chunk when :attr:`Engine.chunk_size` is None: one batched
#: integration of 1000 patients is ~0.1 s compiled, large enough to amortise a
#: chunk's fixed cost and small enough to bound memory without histories.
DEFAULT_CHUNK_SIZE: int = 1000
#: Seconds between two checks, in a worker of :func:`process_pool`, that its parent is alive.
_PARENT_POLL = 0.5


@dataclass(frozen=True)
class Engine:
    """Execution settings of the functions that run many simulations.

    Parameters
    ----------
    backend : {"auto", "numpy", "numba"}, default "auto"
        Batched numpy, or the compiled kernels of :mod:`armctl.kernels`
        (optional extra ``armctl[fast]``); "auto" is numba when it is
        importable. The two agree to 1e-12.
    threads : int, optional
        Threads of one chunk in this process (numba's and the numpy blocks');
        default all cores in this process and 1 per task on an executor (its
        workers already share the cores). Results do not depend on it.
    chunk_size : int, optional
        Patients (samples) per chunk, default :data:`DEFAULT_CHUNK_SIZE`. The
        unit of work an executor receives; peak memory grows with the chunk,
        not with the number of patients, when histories are not kept.
    executor : concurrent.futures.Executor, optional
        Run the chunks there instead of in this process: a
        ``ProcessPoolExecutor`` (:func:`process_pool`), Dask's
        ``client.get_executor()``, a loky executor. The callables are
        module-level functions, so any pickling executor works. The engine
        never shuts it down: its owner does.
    quiet : bool, default False
        No progress bar (it is also silent when stderr is not a terminal).

    Raises
    ------
    ValueError
        Naming ``backend``, ``threads``, ``chunk_size`` or ``quiet`` for a bad value.
    TypeError
        If ``executor`` is not a ``concurrent.futures.Executor``.

    Examples
    --------
    >>> Engine(chunk_size=250, quiet=True)
    Engine(backend='auto', threads=None, chunk_size=250, executor=None, quiet=True)
    >>> Engine(executor=5)
    Traceback (most recent call last):
    ...
    TypeError: executor must be a concurrent.futures.Executor or None, got int
    """

    backend: str = "auto"
    threads: int | None = None
    chunk_size: int | None = None
    executor: Executor | None = None
    quiet: bool = False

    def __post_init__(self):
        check_choice("backend", self.backend, kernels.BACKENDS)
        if self.threads is not None:
            object.__setattr__(self, "threads", check_int("threads", self.threads, 1))
        if self.chunk_size is not None:
            object.__setattr__(self, "chunk_size", check_int("chunk_size", self.chunk_size, 1))
        if self.executor is not None and not isinstance(self.executor, Executor):
            raise TypeError("executor must be a concurrent.futures.Executor or None, got "
                            f"{type(self.executor).__name__}")
        object.__setattr__(self, "quiet", check_bool("quiet", self.quiet))

    def resolved_backend(self) -> str:
        """``"numpy"`` or ``"numba"`` (:func:`armctl.kernels.resolve_backend`)."""
        return kernels.resolve_backend(self.backend)

    def chunks(self, n: int) -> list[slice]:
        """``range(n)`` cut into consecutive chunks of :attr:`chunk_size` (at least one)."""
        size = DEFAULT_CHUNK_SIZE if self.chunk_size is None else self.chunk_size
        return [slice(a, min(a + size, n)) for a in range(0, n, size)] or [slice(0, 0)]

    def map(self, fn, tasks, *, desc: str = "tasks", unit: str = "chunk", sink=None):
        """``[fn(task) for task in tasks]``, in this process or on :attr:`executor`.

        Parameters
        ----------
        fn : callable
            A module-level (picklable) function of one task.
        tasks : iterable
            Independent tasks, submitted in this order.
        desc, unit : str
            Label and unit of the progress bar.
        sink : callable, optional
            ``sink(i, result)`` for each result as it arrives (results are then
            not kept); without it the results are returned in task order.

        Returns
        -------
        list or None
            The results in task order (None with ``sink``).

        Notes
        -----
        On an interrupt (Ctrl-C, SIGTERM) the chunks not yet started are
        cancelled and the workers of a :func:`process_pool` are stopped at
        once; the interrupt is then re-raised.
        """
        tasks = list(tasks)
        results = [None] * len(tasks)
        keep = sink or results.__setitem__
        bar = progress(len(tasks), desc, unit=unit, quiet=self.quiet)
        try:
            if self.executor is None:
                with thread_limit(self.threads), kernels.compile_notice(not self.quiet):
                    for i, task in enumerate(tasks):
                        keep(i, fn(task))
                        bar.update(1)
            else:
                self._on_executor(_Task(fn, self.threads or 1), tasks, keep, bar)
        finally:
            bar.close()
        return None if sink else results

    def _on_executor(self, task, tasks, keep, bar):
        pending = {}
        with signals_deferred():        # a Ctrl-C during a worker's fork is this process's
            try:
                for i, t in enumerate(tasks):
                    pending[self.executor.submit(task, t)] = i
            except Exception as exc:    # a shut-down pool, a closed Dask client, ...
                for f in pending:
                    f.cancel()
                raise RuntimeError(f"Engine.executor ({type(self.executor).__name__}) did not "
                                   f"accept the tasks; is it shut down or its client closed? "
                                   f"({type(exc).__name__}: {exc})") from exc
        try:
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in sorted(done, key=pending.get):
                    keep(pending.pop(f), f.result())
                    bar.update(1)
        except BaseException as exc:
            for f in pending:
                f.cancel()
            if not isinstance(exc, Exception) and self.executor in _OWN_POOLS:
                _terminate(self.executor)      # an interrupt: stop the running chunks too
            raise


def as_engine(engine) -> Engine:
    """``engine``, or ``Engine()`` for None; a TypeError naming ``engine`` for anything else."""
    if engine is None:
        return Engine()
    if not isinstance(engine, Engine):
        raise TypeError(f"engine must be an armctl.Engine or None, got {type(engine).__name__}")
    return engine


class _Task:
    """``fn`` run on an executor with ``threads`` threads (picklable)."""

    def __init__(self, fn, threads):
        self.fn, self.threads = fn, threads

    def __call__(self, item):
        with thread_limit(self.threads):
            out = self.fn(item)
        # A chunk finished after the parent died has nobody to go to: exit quietly
        # instead of failing on the broken result pipe (a BrokenPipeError traceback).
        _exit_if_orphaned()
        return out


# ---------------------------------------------------------------------------
# Local worker processes that never outlive their parent
# ---------------------------------------------------------------------------
_OWN_POOLS: weakref.WeakSet = weakref.WeakSet()
_parent_pid = None    # set in each worker by _worker_init


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A ``ProcessPoolExecutor`` of ``workers`` local processes for :attr:`Engine.executor`.

    Its workers ignore SIGINT (Ctrl-C reaches the whole process group; the
    parent alone decides), exit by themselves within 0.5 s if this process
    dies (even by SIGKILL), and are stopped at once when a run on them is
    interrupted. Use it as a context manager (or call ``shutdown()``).

    Raises
    ------
    ValueError
        If ``workers`` is not an integer >= 1.
    """
    workers = check_int("workers", workers, 1)
    pool = ProcessPoolExecutor(max_workers=workers, initializer=_worker_init,
                               initargs=(os.getpid(),))
    _OWN_POOLS.add(pool)
    return pool


def _exit_if_orphaned():
    """Exit this worker at once if its parent is gone (re-parented, even after SIGKILL)."""
    if _parent_pid is not None and os.getppid() != _parent_pid:
        os._exit(1)


def _watch_parent():
    while True:
        time.sleep(_PARENT_POLL)
        _exit_if_orphaned()


class _QuietOnBrokenPipe:
    """A worker's stderr that drops what is written while a broken result pipe is handled.

    A worker that finishes a chunk just as its parent dies fails to send the
    result (BrokenPipeError), and multiprocessing prints that traceback from
    inside its ``except`` block; nobody is left to read it. Everything else
    passes through unchanged.
    """

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        if isinstance(sys.exc_info()[1], (BrokenPipeError, ConnectionResetError, EOFError)):
            return len(text)
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _worker_init(parent_pid):
    """Initializer of every worker of :func:`process_pool`.

    SIGINT is ignored, SIGTERM gets its default action (the parent's handler
    is inherited through fork), and a daemon thread exits the worker within
    :data:`_PARENT_POLL` s once the parent is gone — a worker blocked on its
    task pipe would otherwise wait forever.
    """
    global _parent_pid
    _parent_pid = parent_pid
    sys.stderr = _QuietOnBrokenPipe(sys.stderr)
    forked_child_signals()
    threading.Thread(target=_watch_parent, daemon=True, name="armctl-parent-watch").start()


def _terminate(pool, timeout: float = 1.0) -> None:
    """Stop the workers of ``pool`` now (after an interrupt); never hang."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.terminate()
    for p in procs:
        p.join(timeout)
        if p.is_alive():
            p.kill()
            p.join(timeout)
