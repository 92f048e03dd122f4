"""Benchmark: the closed-loop Monte Carlo against the open-loop one, in one run.

Reports, in ONE run on this machine:

(a) ``armctl.monte_carlo`` open loop (the thesis's feedforward), ``backend="numba"`` and
    ``"numpy"``, 1000 patients, ``histories=False``, in-process (``workers=1``);
(b) the same run with each controller in the loop (``controller="lqr"``, ``"lqi"``,
    ``"lqg"``, ``"pid"``, ``"smc"``: batched closed-loop ETDRK4,
    :func:`armctl.simulate_closed_loop_batch`), and its ratio to each open-loop time
    (issue 12: at most 3x; issue 11: within 2x);
(c) the max displacement error of the batched closed loop (LQI) on ``--tight``
    patients against ``control.input_output_response`` of :func:`armctl.closed_loop`
    with LSODA at rtol = 1e-10 (that system is itself checked against a DOP853 solve of
    the law written out in ``tests/test_closedloop.py``).

Timings are the median of ``--repeat`` runs, open and closed loops interleaved so that
the machine's load affects them alike. Run: ``python benchmarks/bench_controllers.py``
(writes ``benchmarks/results/bench_controllers.{json,md}``); ``--smoke`` runs on a few
patients (no meaningful timings).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from pathlib import Path

import control as ct
import numpy as np

from armctl import ArmParameters, closed_loop, monte_carlo, sample_patients
from armctl.closedloop import simulate_closed_loop_batch
from armctl.controllers import CONTROLLERS, make_controller
from armctl.integrators import batch_equilibrium

HERE = Path(__file__).resolve().parent


def _time(fn, repeat):
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--tight", type=int, default=2)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.patients, args.repeat, args.tight = 8, 1, 1
    p = ArmParameters.thesis()
    n = args.patients
    ctrls = {name: make_controller(p, name) for name in CONTROLLERS}
    runs = {"open loop (numba)": lambda: monte_carlo(p, n=n, quiet=True, workers=1,
                                                      histories=False, backend="numba"),
            "open loop (numpy)": lambda: monte_carlo(p, n=n, quiet=True, workers=1,
                                                      histories=False, backend="numpy")}
    for name, c in ctrls.items():
        runs[name] = (lambda c=c: monte_carlo(p, n=n, quiet=True, workers=1, histories=False,
                                              controller=c))
    monte_carlo(p, n=2, quiet=True, workers=1, backend="numba")   # warm-up (numba cache)
    times = {k: [] for k in runs}
    for _ in range(args.repeat):
        for k, fn in runs.items():
            times[k] += _time(fn, 1)
    med = {k: float(np.median(v)) for k, v in times.items()}

    # Accuracy: batched LQI against a tight solve of closed_loop.
    s = sample_patients(p, n=max(args.tight, 1), seed=0)
    t = np.linspace(0.0, 1.0, 1001)
    q0 = batch_equilibrium(s.params, z0=s.z0)
    c = ctrls["lqi"]
    batch = simulate_closed_loop_batch(p, c, s.params, q0, t)
    errs = []
    for i in range(args.tight):
        sys = closed_loop(p, c, patient=s.patients[i], z0=float(s.z0[i]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            r = ct.input_output_response(sys, t, np.zeros((sys.ninputs, t.size)),
                                         sys.initial_state, solve_ivp_method="LSODA",
                                         solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
        errs.append(float(np.max(np.abs(np.asarray(r.outputs)[:5] - batch.positions[i]))))

    result = {
        "patients": n, "repeat": args.repeat, "machine": platform.machine(),
        "cpus": os.cpu_count(), "load_average": os.getloadavg(),
        "python": platform.python_version(), "median_s": med, "all_s": times,
        "ratio_to_open_loop_numba": {k: med[k] / med["open loop (numba)"] for k in ctrls},
        "ratio_to_open_loop_numpy": {k: med[k] / med["open loop (numpy)"] for k in ctrls},
        "lqi_max_error_vs_rtol_1e-10": max(errs) if errs else None, "tight_patients": args.tight,
    }
    lines = [f"# Closed-loop Monte Carlo benchmark ({n} patients, median of {args.repeat}, "
             f"load {result['load_average'][0]:.1f} on {os.cpu_count()} CPUs)", "",
             "| run | time [s] | / open loop numba | / open loop numpy |", "|---|---|---|---|"]
    for k, v in med.items():
        rn = v / med["open loop (numba)"]
        rp = v / med["open loop (numpy)"]
        lines.append(f"| {k} | {v:.3f} | {rn:.2f} | {rp:.2f} |")
    lines += ["", f"Batched LQI closed loop against LSODA rtol 1e-10 on {args.tight} "
              f"patients: max displacement error {result['lqi_max_error_vs_rtol_1e-10']:.2e} "
              "m or rad."]
    text = "\n".join(lines)
    print(text)
    if not args.smoke:
        out = HERE / "results"
        out.mkdir(exist_ok=True)
        (out / "bench_controllers.json").write_text(json.dumps(result, indent=2))
        (out / "bench_controllers.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
