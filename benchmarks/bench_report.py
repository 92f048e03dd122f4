"""Benchmark: wall-clock time of a warm ``armctl report``, in total and per section.

Runs ``python -m armctl report --out TMP --quiet`` once to warm the caches (numba's
compiled kernels, the file system), then ``--repeat`` times, and reports the
fastest run's wall-clock and CPU time (the report's two processes together) with
its per-section times (``results.json["timings_s"]``; the background sections
run in a second process, beside the others, so they do not add up to the total)
and the load average before and after: on a shared machine other work slows
every run, and the minimum is the best estimate of the idle time. The goal is at
most 15 s on two cores. Run: ``python benchmarks/bench_report.py [--repeat N]
[--json]``; the reports go to a temporary directory, nothing else is written.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _emit import emit


def run_once(out: Path, extra) -> dict:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "armctl", "report", "--out", str(out), "--quiet",
                    *extra], check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    results = json.loads((out / "results.json").read_text(encoding="utf-8"))
    return {"wall_s": wall, "cpu_s": cpu, "elapsed_s": results["elapsed_s"],
            "timings_s": results["timings_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3, help="timed runs after the warm-up")
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    ap.add_argument("report_args", nargs="*", help="extra arguments of armctl report")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_report-") as tmp:
        out = Path(tmp) / "report"
        run_once(out, args.report_args)                       # warm-up
        load_before = os.getloadavg()
        runs = [run_once(out, args.report_args) for _ in range(args.repeat)]
        load_after = os.getloadavg()
    best = min(runs, key=lambda r: r["wall_s"])
    result = {"repeat": args.repeat, "cpu_count": os.cpu_count(), "load_before": load_before,
              "load_after": load_after, "wall_s": [r["wall_s"] for r in runs],
              "cpu_s": [r["cpu_s"] for r in runs], "best": best}
    lines = [f"armctl report, warm, {args.repeat} runs: wall {min(result['wall_s']):.1f} s "
             f"(min; all: {', '.join(f'{w:.1f}' for w in result['wall_s'])}), CPU "
             f"{best['cpu_s']:.1f} s in the fastest run", "per section in the fastest run [s]:"]
    lines += [f"  {name:<14}{t:6.2f}"
              for name, t in sorted(best["timings_s"].items(), key=lambda kv: -kv[1])]
    return emit(result, args.json, lines)

if __name__ == "__main__":
    sys.exit(main())
