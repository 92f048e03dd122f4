"""Benchmark: wall-clock time of ``armctl --help`` and of every ``armctl CMD --help``.

Each help is run ``--repeat`` times as a fresh ``python -m armctl ... --help``
process (what a user's shell does); the minimum and the median are reported with
the load average, since the machine's other work slows every run alike. The
goal is at most 1 s per help on two cores. Run from the checkout:
``python benchmarks/bench_cli.py [--repeat N] [--json]``; nothing is written.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

from _emit import emit

from armctl.cli import COMMANDS


def timed(argv, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "armctl", *argv], check=True,
                       stdout=subprocess.DEVNULL)
        times.append(time.perf_counter() - t0)
    return times


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs per help (default 7)")
    ap.add_argument("--json", action="store_true", help="print JSON instead of a table")
    args = ap.parse_args(argv)
    load_before = os.getloadavg()
    rows = {}
    for cmd in ("",) + COMMANDS:
        argv_ = ([cmd] if cmd else []) + ["--help"]
        t = timed(argv_, args.repeat)
        rows[" ".join(["armctl", *argv_])] = {"min_s": min(t), "median_s": statistics.median(t)}
    out = {"repeat": args.repeat, "load_before": load_before, "load_after": os.getloadavg(),
           "cpu_count": os.cpu_count(), "python": sys.version.split()[0], "help": rows}
    lines = [f"{'command':<34} {'min [s]':>8} {'median [s]':>11}"]
    lines += [f"{name:<34} {r['min_s']:8.3f} {r['median_s']:11.3f}" for name, r in rows.items()]
    return emit(out, args.json, lines + [f"{args.repeat} runs each"])

if __name__ == "__main__":
    sys.exit(main())
