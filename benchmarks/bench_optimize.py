"""Benchmark of the design optimisation: time per objective evaluation and per full optimisation.

Plain script (no pytest): prints the numbers quoted in docs/optimization.md.
One "objective evaluation" = assemble M, C, K for one design, solve the linear
free response of the Table 5.3 scenario exactly (modal solution, 601 samples
on [0, 0.3] s) and compute settling time and overshoot of the five DOFs.

Usage: python benchmarks/bench_optimize.py [--starts N]
"""

import argparse
import os
import statistics
import time
import timeit

import numpy as np

import armctl
from armctl.optimize import DesignProblem, batch_step_metrics


def per_call(fn, number, repeat=7, timer=time.perf_counter):
    times = [t / number for t in timeit.repeat(fn, number=number, repeat=repeat, timer=timer)]
    return min(times), statistics.median(times)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=5, help="random starts to time")
    args = parser.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    p = armctl.ArmParameters.thesis()
    prob = DesignProblem(p, armctl.THESIS_DESIGN_REQUIREMENTS, z0=0.15)
    x = p.design_vector()[None, :]
    X16 = np.repeat(x, 16, axis=0)
    for timer, label in ((time.perf_counter, "wall"), (time.process_time, "CPU ")):
        best, med = per_call(lambda: prob.metrics(x), 200, timer=timer)
        print(f"objective evaluation, one design ({label}):  min {1e6 * best:7.1f} us, "
              f"median {1e6 * med:7.1f} us")
        best, med = per_call(lambda: prob.metrics(X16), 50, timer=timer)
        print(f"  per design in a batch of 16, value + gradient ({label}): "
              f"min {1e6 * best / 16:7.1f} us, median {1e6 * med / 16:7.1f} us")
    best, med = per_call(lambda: armctl.step_table(p, z0=(0.05, 0.15, 0.25)), 3, repeat=3)
    print(f"step_table (3 z0, 10001 samples, linear): min {1e3 * best:7.1f} ms")
    sample = armctl.sample_patients(p, n=10000, seed=1)
    for label, params in (("stacked parameters", sample.params),
                          ("ArmParameters objects", sample.patients)):
        t0 = time.perf_counter()
        batch_step_metrics(params, z0=0.15)
        wall = time.perf_counter() - t0
        print(f"batch_step_metrics, 10000 patients at z0 = 15 cm, {label}: {wall:.2f} s "
              f"({1e6 * wall / 10000:.0f} us/arm)")

    for outputs, n in ((("step",), 512), (("equilibrium", "step"), 512)):
        t0, c0 = time.perf_counter(), time.process_time()
        r = armctl.sensitivity(outputs=outputs, n=n)
        print(f"sensitivity {'+'.join(outputs)}, Sobol N = {n} ({r.evaluations} model "
              f"evaluations, backend {r.settings['backend']}): "
              f"{time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU; "
              f"converged {r.converged}")

    runs = []
    for label, start in [("Table 5.2", p)] + [
            (f"seed {s}", armctl.random_start(s)) for s in range(args.starts)]:
        t0 = time.perf_counter()
        res = armctl.optimize_parameters(start, recheck=False)
        wall = time.perf_counter() - t0
        runs.append(wall)
        print(f"optimize_parameters from {label:>9}: {wall:6.2f} s, nit {res.nit:4d}, "
              f"nfev {res.nfev:6d} ({1e6 * wall / res.nfev:6.1f} us/design), "
              f"feasible {res.feasible}, objective {res.objective:.4g}")
    print(f"full optimisation: median {statistics.median(runs):.2f} s, max {max(runs):.2f} s")


if __name__ == "__main__":
    main()
