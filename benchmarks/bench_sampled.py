"""Benchmark: the sampled-data Monte Carlo against the open-loop one, in one run.

Times, called in turn round after round on the same patients (1000 by default, 1 s):

- ``armctl.sampled.simulate_sampled_batch`` with the default LQG, ``backend="numba"``
  (when numba is importable) and ``backend="numpy"``;
- ``armctl.monte_carlo(p)``, the open-loop Monte Carlo, with ``backend="numpy"`` and
  ``backend="numba"`` (when numba is importable).

Run: ``python benchmarks/bench_sampled.py [--patients N] [--repeat R] [--json]``; prints the
medians, the ratio sampled / open loop per backend (the goal: at most 3 with numba) and the
load average (``os.getloadavg``) before and after. Nothing is written.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time

import numpy as np
from _emit import emit

import armctl
from armctl.sampled import sampled_lqg, simulate_sampled_batch


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print JSON instead of text")
    args = ap.parse_args(argv)
    p = armctl.ArmParameters.thesis()
    pats = armctl.sample_patients(p, args.patients)
    lqg = sampled_lqg(p)
    backends = ["numba", "numpy"] if importlib.util.find_spec("numba") else ["numpy"]
    fns = {}
    for b in backends:
        engine = armctl.Engine(backend=b, quiet=True)
        fns[f"sampled LQG ({b})"] = lambda e=engine: simulate_sampled_batch(lqg, pats, engine=e)
        fns[f"open loop monte_carlo ({b})"] = lambda e=engine: armctl.monte_carlo(
            p, n=args.patients, engine=e)
    for fn in fns.values():        # warm-up: compilation, first faults
        fn()
    load0 = os.getloadavg()
    times = {k: [] for k in fns}
    for _ in range(args.repeat):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in times.items()}
    ratio = {b: med[f"sampled LQG ({b})"] / med[f"open loop monte_carlo ({b})"]
             for b in backends}
    out = {"patients": args.patients, "repeat": args.repeat, "median_s": med,
           "sampled_over_open_loop": ratio, "cpu_count": os.cpu_count(),
           "load_before": load0, "load_after": os.getloadavg()}
    lines = [f"{args.patients} patients, 1 s, medians of {args.repeat} rounds:"]
    lines += [f"  {k:<32}{v:7.3f} s" for k, v in med.items()]
    lines += [f"  sampled / open loop ({b}): {r:.2f}" for b, r in ratio.items()]
    return emit(out, args.json, lines)


if __name__ == "__main__":
    sys.exit(main())
