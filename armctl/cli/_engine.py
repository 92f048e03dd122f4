"""The execution options of the commands that run many simulations, built in one place.

``--workers N`` runs the chunks on N local processes (:func:`armctl.process_pool`),
``--scheduler ADDRESS`` on a Dask cluster (``client.get_executor()``);
``--chunk-size`` and ``--quiet`` go to the :class:`armctl.Engine` as they are.
"""

from __future__ import annotations

import argparse
import contextlib
import os

from ..engine import DEFAULT_CHUNK_SIZE, Engine, process_pool

__all__ = ["add_engine_options", "engine_from_args"]


def add_engine_options(parser: argparse.ArgumentParser, workers: str) -> None:
    """Add ``--workers``, ``--chunk-size``, ``--scheduler`` and ``--quiet``.

    ``workers`` is the help text's default of ``--workers`` (the command's own).
    """
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help=f"local processes over the chunks (default: {workers}; "
                             "1 = in-process)")
    parser.add_argument("--chunk-size", type=int, default=None, metavar="N",
                        help=f"patients (samples) per chunk (default {DEFAULT_CHUNK_SIZE})")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run the chunks on this Dask scheduler, e.g. tcp://host:8786 "
                             "(needs armctl[dask])")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


@contextlib.contextmanager
def engine_from_args(args: argparse.Namespace, tasks: int = 1):
    """The :class:`armctl.Engine` of the options; its processes or client closed after.

    Parameters
    ----------
    args : argparse.Namespace
        Parsed options of :func:`add_engine_options`.
    tasks : int, default 1
        Chunks of the run: without ``--workers``, more than one runs on
        ``min(CPU count, tasks)`` local processes, one runs in-process.

    Raises
    ------
    ValueError
        Naming ``--workers`` or ``--chunk-size`` for a bad value, or both
        ``--workers`` and ``--scheduler``.
    RuntimeError
        For ``--scheduler`` without Dask installed.
    """
    workers, address = args.workers, args.scheduler
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise ValueError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if workers is not None and address is not None:
        raise ValueError("give --workers (local processes) or --scheduler (a Dask cluster), "
                         "not both")
    if workers is None:
        workers = min(os.cpu_count() or 1, tasks)
    with contextlib.ExitStack() as stack:
        executor = None
        if address is not None:
            try:
                import distributed
            except ImportError:
                raise RuntimeError("--scheduler needs Dask distributed: "
                                   "pip install 'armctl[dask]'") from None
            client = stack.enter_context(distributed.Client(address))
            executor = client.get_executor()
        elif workers > 1:
            executor = stack.enter_context(process_pool(workers))
        yield Engine(chunk_size=args.chunk_size, executor=executor, quiet=args.quiet)
