"""Benchmark: the sampled-data Monte Carlo against the open-loop one, in one run.

Times, called in turn round after round on the same patients (1000 by default, 1 s):

- ``armctl.sampled.simulate_sampled_batch`` with the default LQG, ``backend="numba"``
  (when numba is importable) and ``backend="numpy"``;
- ``armctl.monte_carlo(p)``, the open-loop Monte Carlo, with ``backend="numpy"`` and
  ``backend="numba"`` (when numba is importable).

Run: ``python benchmarks/bench_sampled.py [--patients N] [--repeat R]``; prints the medians,
the ratios and the load average (``os.getloadavg``) before and after.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import time

import numpy as np

import armctl
from armctl.sampled import sampled_lqg, simulate_sampled_batch


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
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
    out = {"patients": args.patients, "repeat": args.repeat, "median_s": med,
           "sampled_over_open_loop": {b: med[f"sampled LQG ({b})"]
                                      / med[f"open loop monte_carlo ({b})"] for b in backends},
           "loadavg_before": load0, "loadavg_after": os.getloadavg()}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
