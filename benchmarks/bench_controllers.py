"""Benchmark: the closed-loop Monte Carlo against the open-loop one, in one run.

Reports, in ONE run on this machine:

(a) ``armctl.monte_carlo`` open loop (the thesis's feedforward), ``backend="numba"`` and
    ``"numpy"``, 1000 patients, ``histories=False``, in-process (the default ``Engine()``);
(b) the same run with each controller in the loop (``controller="lqr"``, ``"lqi"``,
    ``"lqg"``, ``"pid"``, ``"smc"``: batched closed-loop ETDRK4,
    :func:`armctl.simulate_closed_loop_batch`), with each backend, and its ratio to the
    open-loop time of the same backend (the goal: within 2x);
(c) the max displacement error of the batched closed loop (LQI, both backends) on
    ``--tight`` patients against ``control.input_output_response`` of
    :func:`armctl.closed_loop` with LSODA at rtol = 1e-10 (that system is itself checked
    against a DOP853 solve of the law written out in ``tests/test_closedloop.py``);
(d) the load average before and after (the machine has other work; the two cores are
    shared).

Timings are the median of ``--repeat`` runs after a warm-up (the compiled kernels load
from numba's cache), open and closed loops interleaved so that the machine's load
affects them alike. Run: ``python benchmarks/bench_controllers.py`` (writes
``benchmarks/results/bench_controllers.{json,md}``); ``--smoke`` runs on a few patients
(no meaningful timings).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import warnings
from pathlib import Path

import control as ct
import numpy as np
from bench_montecarlo import timed_interleaved

from armctl import ArmParameters, Engine, closed_loop, monte_carlo, sample_patients
from armctl.closedloop import simulate_closed_loop_batch
from armctl.controllers import CONTROLLERS, make_controller
from armctl.integrators import batch_equilibrium

HERE = Path(__file__).resolve().parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--tight", type=int, default=2)
    ap.add_argument("--smoke", action="store_true")
    args = ap.parse_args(argv)
    if args.smoke:
        args.patients, args.repeat, args.tight = 8, 1, 1
    p = ArmParameters.thesis()
    n = args.patients
    load_before = os.getloadavg()
    ctrls = {name: make_controller(p, name) for name in CONTROLLERS}
    backends = ("numba", "numpy")
    runs = {}
    for b in backends:
        e = Engine(backend=b, quiet=True)
        runs[("open loop", b)] = (lambda e=e: monte_carlo(p, n=n, histories=False, engine=e))
        for name, c in ctrls.items():
            runs[(name, b)] = (lambda c=c, e=e: monte_carlo(p, n=n, histories=False,
                                                            controller=c, engine=e))
    for k in runs:                   # warm-up: numba's cache, first-call costs
        monte_carlo(p, n=2, engine=Engine(backend=k[1], quiet=True),
                    controller=None if k[0] == "open loop" else ctrls[k[0]])
    for fn in runs.values():         # and one full-size run each (first faults of the arrays)
        fn()
    stats, _ = timed_interleaved(runs, args.repeat)
    times = {k: v["runs_s"] for k, v in stats.items()}
    med = {k: v["median_s"] for k, v in stats.items()}

    # Accuracy: batched LQI (both backends) against a tight solve of closed_loop.
    s = sample_patients(p, n=max(args.tight, 1), seed=0)
    t = np.linspace(0.0, 1.0, 1001)
    q0 = batch_equilibrium(s.params, z0=s.z0)
    c = ctrls["lqi"]
    batch = {b: simulate_closed_loop_batch(p, c, s.params, q0, t, backend=b) for b in backends}
    errs = {b: [] for b in backends}
    for i in range(args.tight):
        sys = closed_loop(p, c, patient=s.patients[i], z0=float(s.z0[i]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            r = ct.input_output_response(sys, t, np.zeros((sys.ninputs, t.size)),
                                         sys.initial_state, solve_ivp_method="LSODA",
                                         solve_ivp_kwargs={"rtol": 1e-10, "atol": 1e-12})
        for b in backends:
            errs[b].append(float(np.max(np.abs(np.asarray(r.outputs)[:5]
                                               - batch[b].positions[i]))))
    agree = float(np.max(np.abs(batch["numba"].positions - batch["numpy"].positions)))
    load_after = os.getloadavg()

    def key(k):
        return f"{k[0]} ({k[1]})"

    ratio = {b: {k: med[(k, b)] / med[("open loop", b)] for k in ctrls} for b in backends}
    result = {
        "patients": n, "repeat": args.repeat, "machine": platform.machine(),
        "cpus": os.cpu_count(), "load_average_before": load_before,
        "load_average_after": load_after, "python": platform.python_version(),
        "median_s": {key(k): v for k, v in med.items()},
        "all_s": {key(k): v for k, v in times.items()},
        "ratio_closed_to_open_numba": ratio["numba"],
        "ratio_closed_to_open_numpy": ratio["numpy"],
        "lqi_max_error_vs_rtol_1e-10": {b: max(errs[b]) if errs[b] else None
                                         for b in backends},
        "lqi_numba_vs_numpy_max_difference": agree, "tight_patients": args.tight,
    }
    la, lb = load_before, load_after
    lines = [f"# Closed-loop Monte Carlo benchmark ({n} patients, median of {args.repeat})",
             "", f"Load average before {la[0]:.2f} / {la[1]:.2f} / {la[2]:.2f}, after "
             f"{lb[0]:.2f} / {lb[1]:.2f} / {lb[2]:.2f} (1 / 5 / 15 min) on "
             f"{os.cpu_count()} CPUs; in-process (Engine()), histories=False.", "",
             "| run | numba [s] | closed / open (numba) | numpy [s] | closed / open (numpy) |",
             "|---|---|---|---|---|"]
    for name in ("open loop",) + tuple(ctrls):
        rn = "1.00" if name == "open loop" else f"{ratio['numba'][name]:.2f}"
        rp = "1.00" if name == "open loop" else f"{ratio['numpy'][name]:.2f}"
        lines.append(f"| {name} | {med[(name, 'numba')]:.3f} | {rn} | "
                     f"{med[(name, 'numpy')]:.3f} | {rp} |")
    e = result["lqi_max_error_vs_rtol_1e-10"]
    lines += ["", f"Batched LQI closed loop against LSODA rtol 1e-10 on {args.tight} "
              f"patients: max displacement error {e['numba']:.2e} (numba), "
              f"{e['numpy']:.2e} (numpy) m or rad; the two backends differ by at most "
              f"{agree:.1e}."]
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
