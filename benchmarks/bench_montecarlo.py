"""Benchmark: 1000 nonlinear patients, batched ETDRK4 vs the naive per-patient LSODA loop.

Measures, in one run on this machine:

* ``armctl.monte_carlo`` end to end (sampling, equilibria, references,
  feedforward, simulation, torque errors, statistics) for ``--patients``
  nonlinear patients, with ``--workers`` local processes and in-process;
* the naive approach on ``--naive`` of the same patients, end to end per
  patient: ``nonlinear_equilibrium``, ``reference_trajectories``,
  ``feedforward_torque`` and ``control.input_output_response(nonlinear_system(
  patient), ..., solve_ivp_method="LSODA")``, scaled to ``--patients``;
* the accuracy of both against an rtol=1e-10 LSODA solve of ``--tight``
  patients with the exact (not interpolated) feedforward torque.

Run: ``python benchmarks/bench_montecarlo.py [--patients 1000] [--naive 5]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import control as ct
import numpy as np
import scipy.integrate

from armctl import (
    ArmParameters,
    feedforward_torque,
    monte_carlo,
    nonlinear_equilibrium,
    nonlinear_system,
    reference_batch,
    reference_trajectories,
    sample_patients,
)
from armctl.nonlinear import accelerations, row5_torque


def naive_patient(p, q, z0, t):
    """The naive end-to-end pipeline for one patient; returns displacements (5, nt)."""
    q0 = nonlinear_equilibrium(q, z0=z0)
    refs = reference_trajectories(p, z0=z0, model="nonlinear", initial=q0)
    T = feedforward_torque(p, refs, t, model="nonlinear").torque
    U = np.vstack([T, np.zeros((2, t.size))])
    resp = ct.input_output_response(nonlinear_system(q), t, U,
                                    np.concatenate([q0, np.zeros(5)]),
                                    solve_ivp_method="LSODA")
    return resp.outputs


def tight_solve(p, patients, z0s, t):
    """rtol=1e-10 LSODA of several patients stacked, exact nominal feedforward torque."""
    k = len(patients)
    q0 = np.stack([nonlinear_equilibrium(q, z0=z) for q, z in zip(patients, z0s, strict=True)])
    refs = reference_batch(q0, nonlinear_equilibrium(p))
    coef, rn = refs.coefficients, np.multiply.outer(refs.rates, np.arange(1, 9))
    c0, c1, c2 = coef, -coef * rn, coef * rn**2
    nominal = p.to_dict()
    prm = {name: np.array([getattr(q, name) for q in patients]) for name in nominal}

    def torque(tt):
        e = np.exp(-rn * tt)
        q, qd, qdd = ((c * e).sum(axis=-1).T for c in (c0, c1, c2))
        return row5_torque(q, qd, qdd, nominal)

    def rhs(tt, x):
        X = x.reshape(10, k)
        return np.concatenate([X[5:], accelerations(X[:5], X[5:], prm,
                                                    torque=torque(tt))]).ravel()
    x0 = np.hstack([q0, np.zeros((k, 5))]).T.ravel()
    sol = scipy.integrate.solve_ivp(rhs, (t[0], t[-1]), x0, method="LSODA", rtol=1e-10,
                                    atol=1e-12, t_eval=t)
    assert sol.success, sol.message
    return sol.y.reshape(10, k, -1).transpose(1, 0, 2)[:, :5]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--naive", type=int, default=5, help="patients timed the naive way")
    ap.add_argument("--tight", type=int, default=4, help="patients checked against rtol=1e-10")
    ap.add_argument("--workers", type=int, default=None,
                    help="workers of the default run (default: the library's choice)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3, help="batched runs timed (median, best)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    p = ArmParameters.thesis()
    n = args.patients

    # Batched, end to end (after a small warm-up run: imports, caches), repeated: the
    # first full-size run also pays first-touch page faults on ~200 MB of new arrays.
    monte_carlo(p, n=4, seed=args.seed, quiet=True)
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        run = monte_carlo(p, n=n, seed=args.seed, workers=args.workers, quiet=True)
        times.append(time.perf_counter() - t0)
    batched = float(np.median(times))
    batched_best = min(times)
    # Two local processes over two chunks, for comparison.
    t0 = time.perf_counter()
    monte_carlo(p, n=n, seed=args.seed, workers=2, chunk_size=-(-n // 2), quiet=True)
    batched_2 = time.perf_counter() - t0

    # Naive, end to end, on the first patients of the same population.
    sample = sample_patients(p, n=max(args.naive, args.tight), seed=args.seed)
    t = run.timepts
    naive_out = []
    t0 = time.perf_counter()
    for i in range(args.naive):
        naive_out.append(naive_patient(p, sample.patients[i], sample.z0[i], t))
    naive_each = (time.perf_counter() - t0) / args.naive
    naive_total = naive_each * n

    # Accuracy against tight solves.
    k = args.tight
    y = tight_solve(p, sample.patients[:k], sample.z0[:k], t)
    err_batched = float(np.abs(run.simulated[:k] - y).max())
    strides = {}
    for stride in (1, 2, 4, 8, 16):
        t0 = time.perf_counter()
        rs = monte_carlo(p, n=n, seed=args.seed, workers=1, quiet=True, stride=stride)
        strides[stride] = {"s": time.perf_counter() - t0,
                           "max_error": float(np.abs(rs.simulated[:k] - y).max())}
    m = min(k, args.naive)
    err_naive = float(np.abs(np.stack(naive_out[:m]) - y[:m]).max()) if m else float("nan")

    out = {
        "machine": {"cpus": os.cpu_count(), "processor": platform.processor() or
                    platform.machine(), "python": platform.python_version(),
                    "load_average": list(os.getloadavg())},
        "patients": n, "workers": args.workers, "method": run.settings["method"],
        "batched_s": batched, "batched_best_s": batched_best, "batched_runs_s": times,
        "batched_2_processes_s": batched_2,
        "naive_per_patient_s": naive_each, "naive_scaled_s": naive_total,
        "speedup": naive_total / batched, "speedup_best": naive_total / batched_best,
        "speedup_2_processes": naive_total / batched_2,
        "max_error_batched": err_batched, "max_error_naive": err_naive,
        "tight_patients": k, "naive_patients": args.naive, "strides": strides,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(f"machine: {out['machine']}")
        print(f"batched ({run.settings['method']}), {n} patients, default execution: "
              f"{batched:.2f} s end to end, median of {len(times)} (best {batched_best:.2f} s, "
              f"first {times[0]:.2f} s); {batched_2:.2f} s on 2 processes x 2 chunks")
        print(f"naive LSODA loop: {naive_each * 1e3:.0f} ms/patient on {args.naive} patients "
              f"-> {naive_total:.1f} s for {n}")
        print(f"speed-up: {out['speedup']:.0f}x on the median ({out['speedup_best']:.0f}x on the "
              f"best; {out['speedup_2_processes']:.0f}x on 2 processes)")
        print(f"max |displacement error| vs rtol=1e-10 on {k} patients: batched "
              f"{err_batched:.2e}, naive {err_naive:.2e} [m or rad]")
        for stride, d in strides.items():
            print(f"  stride {stride:>2} (h = {stride} ms): {d['s']:.2f} s, max error "
                  f"{d['max_error']:.2e}")
    return out


if __name__ == "__main__":
    main()
