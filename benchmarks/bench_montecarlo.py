"""Benchmark: the nonlinear Monte Carlo against naive loops, both backends, in one run.

Reports, for each arm model of ``--arm`` (default both, ``thesis`` and ``arm6``; sizes and
names from ``p.model``), in ONE run per arm on this machine (docs/performance.md shows and
explains it):

(a) the naive **core** loop: ``control.input_output_response(nonlinear_system(patient),
    t, U, X0, solve_ivp_method="LSODA")`` per patient, with the torque samples and the
    initial states of armctl's own run, no reference fitting (timed on ``--core``
    patients, scaled to ``--patients``);
(b) the naive **end-to-end** loop: per patient ``nonlinear_equilibrium``,
    ``reference_trajectories``, ``feedforward_torque`` and the same LSODA solve (timed on
    ``--naive`` patients, scaled);
(c) ``armctl.monte_carlo`` end to end with ``backend="numba"`` and ``"numpy"``, and
    their integration alone (one ``simulate_nonlinear_batch`` call on the run's patients,
    initial states and torque), plus the compiled ETDRK4 stepping floor (the kernel's
    steps alone, coefficients precomputed), called in turn round after round
    (``timed_interleaved``) so that neither side alone pays the process's first faults;
(d) the max displacement error of each against an rtol = 1e-10 LSODA solve of
    ``--tight`` patients with the exact feedforward torque;
(e) the n-scaling with ``histories=False`` (``--scaling``), each n in a fresh
    subprocess, with time and peak RSS (the process's ``VmHWM``; its workers'
    largest ``ru_maxrss``, which counts pages shared with it at fork);
(f) ``armctl.process_pool(2)`` (two processes over two chunks);
plus the compile cost of the numba kernels (cold cache, then cached) and the batched
Taylor ``expm`` against ``scipy.linalg.expm`` on 1000 augmented ETDRK4 matrices.

Each arm's speed-ups are checked against its targets (:data:`TARGETS`).

Run: ``python benchmarks/bench_montecarlo.py`` (~3–6 min per arm on two idle cores; writes
``benchmarks/results/bench_montecarlo.{json,md}``; an arm not in ``--arm`` keeps its entry of
the existing results, each entry carrying its own date and load). ``--smoke`` runs everything
on a few patients in seconds (no meaningful timings) and writes to a temporary directory.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import control as ct
import numpy as np
import scipy
import scipy.integrate
import scipy.linalg

from armctl import (
    ARM_MODELS,
    Engine,
    arm_model,
    feedforward_torque,
    kernels,
    monte_carlo,
    nonlinear_equilibrium,
    nonlinear_system,
    process_pool,
    reference_batch,
    reference_trajectories,
    sample_patients,
)
from armctl._io import atomic_open
from armctl.engine import DEFAULT_CHUNK_SIZE
from armctl.integrators import (
    batch_jacobian,
    divergence_limits,
    etd_phi_functions,
    etdrk4_coefficients,
    simulate_nonlinear_batch,
)
from armctl.nonlinear import accelerations, row5_torque

HERE = Path(__file__).resolve().parent
#: Untimed full-size runs before the end-to-end medians (steady state of a process).
WARMUP = 3
#: Untimed rounds before the interleaved integration, coefficients and floor. Each of the
#: integration's and the floor's kernel calls faults in a fresh 40 MB output; on this VM
#: (transparent huge pages on madvise, as numpy asks) the first four or five such calls of a
#: process took 0.07-0.13 s against 0.040 s after, for both (timers around each call, 12
#: rounds), so three rounds left slow ones in the medians.
INTEGRATION_WARMUP = 6
#: Speed-up targets against (a), end to end with histories, per arm and backend [×].
TARGETS = {"thesis": {"numba": 150, "numpy": 50}, "arm6": {"numba": 100}}
#: Largest displacement error against the rtol = 1e-10 solve [m or rad], every arm.
ACCURACY_TARGET = 1e-6
#: Largest integration / stepping-floor ratio (numba), the thesis's arm.
FLOOR_TARGET = {"thesis": 2.0}


# ---------------------------------------------------------------------------
# The naive loops and the tight reference
# ---------------------------------------------------------------------------
def naive_core(patient, torque, x0, t):
    """(a): one LSODA solve of the patient's nonlinear system under given torque samples."""
    sys = nonlinear_system(patient)
    U = np.vstack([torque, np.zeros((sys.ninputs - 1, t.size))])
    resp = ct.input_output_response(sys, t, U, x0,
                                    solve_ivp_method="LSODA")
    return resp.outputs


def naive_end_to_end(p, q, z0, t):
    """(b): the naive pipeline for one patient, references and feedforward included."""
    q0 = nonlinear_equilibrium(q, z0=z0)
    refs = reference_trajectories(p, z0=z0, model="nonlinear", initial=q0)
    T = feedforward_torque(p, refs, t, model="nonlinear").torque
    return naive_core(q, T, np.concatenate([q0, np.zeros(q0.size)]), t)


def tight_solve(p, patients, z0s, t):
    """rtol=1e-10 LSODA of several patients stacked, exact nominal feedforward torque."""
    k, nq = len(patients), len(p.model.dofs)
    q0 = np.stack([nonlinear_equilibrium(q, z0=z) for q, z in zip(patients, z0s, strict=True)])
    refs = reference_batch(q0, nonlinear_equilibrium(p), arm=p.model)
    coef = refs.coefficients
    rn = np.multiply.outer(refs.rates, np.arange(1, coef.shape[-1] + 1))
    c0, c1, c2 = coef, -coef * rn, coef * rn**2
    nominal = p.to_dict()
    prm = {name: np.array([getattr(q, name) for q in patients]) for name in nominal}

    def torque(tt):
        e = np.exp(-rn * tt)
        q, qd, qdd = ((c * e).sum(axis=-1).T for c in (c0, c1, c2))
        return row5_torque(q, qd, qdd, nominal)

    def rhs(tt, x):
        X = x.reshape(2 * nq, k)
        return np.concatenate([X[nq:], accelerations(X[:nq], X[nq:], prm,
                                                     torque=torque(tt))]).ravel()
    x0 = np.hstack([q0, np.zeros((k, nq))]).T.ravel()
    sol = scipy.integrate.solve_ivp(rhs, (t[0], t[-1]), x0, method="LSODA", rtol=1e-10,
                                    atol=1e-12, t_eval=t)
    assert sol.success, sol.message
    return sol.y.reshape(2 * nq, k, -1).transpose(1, 0, 2)[:, :nq]


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------
def timed(fn, repeat):
    """(median, best, all) wall-clock seconds of ``repeat`` calls, and the last result."""
    stats, last = timed_interleaved({"fn": fn}, repeat)
    return stats["fn"], last["fn"]


def timed_interleaved(fns, repeat, warmup=0):
    """Time several functions called in turn, round after round (as :func:`timed` one).

    Every function sees the same state of the process (caches, allocator,
    first faults of fresh result arrays), so a ratio of two of them has no
    order bias: timed one block after the other, the first block alone paid
    the first faults of its ~40 MB results (up to 2.4x slower calls on this VM
    for the first ~8). ``warmup`` untimed rounds first. Returns ``{key: stats}``
    and ``{key: last result}``.
    """
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times = {k: [] for k in fns}
    last = {}
    for _ in range(repeat):
        for k, fn in fns.items():
            last[k] = None              # the previous result is freed outside the timing
            t0 = time.perf_counter()
            last[k] = fn()
            times[k].append(time.perf_counter() - t0)
    return {k: {"median_s": float(np.median(v)), "best_s": min(v), "runs_s": v}
            for k, v in times.items()}, last


def grid_torque(samples, t):
    """The run's torque samples as ``f(stage times)`` (stage times are grid times)."""
    dt = t[1] - t[0]

    def f(times):
        return samples[:, np.rint((np.asarray(times) - t[0]) / dt).astype(int)]
    return f


def child(argv):
    """``--child-scaling N BACKEND ARM``: one histories=False run; print JSON (time, RSS)."""
    n, backend = int(argv[0]), argv[1]
    p = arm_model(argv[2]).defaults()
    monte_carlo(p, n=8, engine=Engine(backend=backend, quiet=True), histories=False)  # warm-up
    # `armctl montecarlo`'s default: one process per CPU when there is more than one chunk
    workers = min(os.cpu_count() or 1, -(-n // DEFAULT_CHUNK_SIZE))
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(process_pool(workers)) if workers > 1 else None
        r = monte_carlo(p, n=n, histories=False,
                        engine=Engine(backend=backend, executor=pool, quiet=True))
    elapsed = time.perf_counter() - t0
    me = _vm_hwm_mb()
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    chunk = r.settings["chunk_size"]
    print(json.dumps({"n": n, "backend": backend, "s": elapsed, "rss_parent_mb": me,
                      "rss_worker_max_mb": kids, "workers": workers, "chunk_size": chunk,
                      "counts": {k: int(v) for k, v in r.summary().counts.items()}}))


def _vm_hwm_mb():
    """Peak RSS of this process [MB] (``VmHWM``; ``ru_maxrss`` would include the
    high-water mark inherited from the benchmark process that forked it)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def scaling_point(n, backend, arm):
    out = subprocess.run([sys.executable, __file__, "--child-scaling", str(n), backend, arm],
                         capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def compile_cost(arm):
    """Seconds of the first numba call in a fresh process: cold cache, then cached."""
    code = ("import time; t0 = time.perf_counter(); import numpy as np;"
            "from armctl import arm_model, sample_patients;"
            "from armctl.integrators import batch_equilibrium, simulate_nonlinear_batch;"
            "from armctl.kernels import error_statistics;"
            f"s = sample_patients(arm_model({arm!r}).defaults(), n=4); P = s.params;"
            "q = batch_equilibrium(P); x0 = np.hstack([q, np.zeros_like(q)]);"
            "t = np.linspace(0, 0.02, 21); t1 = time.perf_counter();"
            "r = simulate_nonlinear_batch(P, x0, t, 1.0, backend='numba', velocities=False);"
            "z = np.zeros((4, q.shape[1], 21));"
            "error_statistics(r.states, z, z[:, 0], t, 0.02, backend='numba');"
            "print(time.perf_counter() - t1)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        cold = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                    text=True, check=True).stdout)
        warm = float(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                                    text=True, check=True).stdout)
    return {"cold_s": cold, "cached_s": warm}


def expm_comparison(run, n=1000, h=4e-3):
    """Batched Taylor expm (armctl) vs scipy.linalg.expm on n augmented 5nq x 5nq matrices."""
    m = min(n, run.n)
    nq = run.simulated.shape[1]
    d = 2 * nq
    params = {k: (v[:m] if np.ndim(v) else v) for k, v in run.params.items()}
    x0 = np.hstack([run.simulated[:m, :, 0], np.zeros((m, nq))])
    A = np.moveaxis(batch_jacobian(params, x0.T), 2, 0)
    # The same augmented matrices etd_phi_functions(method="expm") exponentiates:
    # [[hA, B, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]], B = [0; I].
    W = np.zeros((m, d + 3 * nq, d + 3 * nq))
    W[:, :d, :d] = h * A
    for j, i in enumerate((nq, d, d + nq)):
        W[:, i:i + nq, d + j * nq:d + (j + 1) * nq] = np.eye(nq)
    ours, got = timed(lambda: etd_phi_functions(A, h, method="expm"), 3)
    theirs, E = timed(lambda: scipy.linalg.expm(W), 1)
    ref = (E[:, :d, :d],) + tuple(E[:, :d, d + j * nq:d + (j + 1) * nq] for j in range(3))
    rel = max(float(np.max(np.abs(g - r)) / np.max(np.abs(r))) for g, r in zip(got, ref,
                                                                                strict=True))
    return {"matrices": m, "size": d + 3 * nq, "armctl_taylor_s": ours["best_s"],
            "scipy_expm_s": theirs["best_s"], "max_rel_difference": rel}


# ---------------------------------------------------------------------------
# Main
# ---------------------------------------------------------------------------
def end_to_end(p, backends, args):
    """(c) ``monte_carlo`` end to end on each backend, after a warm-up (imports, kernel
    cache load): ``({key: stats}, {key: last run})``."""
    n = args.patients
    runs, stats_all = {}, {}
    for b in backends:
        e = Engine(backend=b, quiet=True)
        monte_carlo(p, n=4, seed=args.seed, engine=e)
        # The first full-size run of the process, timed on its own: it also pays the first
        # faults of the result arrays (transparent huge pages, ~200 MB) that later runs reuse;
        # then WARMUP untimed runs, so the medians below are the steady state of a process.
        stats, _ = timed(lambda e=e: monte_carlo(p, n=n, seed=args.seed, engine=e), 1)
        stats_all[b + "_first"] = stats
        timed(lambda e=e: monte_carlo(p, n=n, seed=args.seed, engine=e), WARMUP)
        stats, runs[b] = timed(lambda e=e: monte_carlo(p, n=n, seed=args.seed, engine=e),
                               args.repeat)
        stats_all[b] = stats
        stats, _ = timed(lambda e=e: monte_carlo(p, n=n, seed=args.seed, engine=e,
                                                 histories=False), args.repeat)
        stats_all[b + "_no_histories"] = stats
        # The same with the finer step h = 4 ms (stride 4): the accuracy/cost trade-off.
        stats, runs[b + "_h4"] = timed(lambda e=e: monte_carlo(
            p, n=n, seed=args.seed, engine=e, stride=4), args.repeat)
        stats_all[b + "_h4"] = stats
    return stats_all, runs


def integration(p, run, x0, backends, args):
    """(c) the integration alone on each backend and the compiled stepping floor, on the
    run's own patients, initial states ``x0`` and torque, interleaved round after round."""
    n, nq, t, stride = run.n, x0.shape[1] // 2, run.timepts, run.settings["stride"]
    params = run.params
    torque = grid_torque(np.ascontiguousarray(run.torque), t)
    fns = {b: (lambda b=b: simulate_nonlinear_batch(
        params, x0, t, torque, stride=stride, velocities=False, backend=b)) for b in backends}
    if "numba" in backends:
        h = stride * (t[1] - t[0])
        nsteps = (t.size - 1) // stride
        T_all = np.ascontiguousarray(torque(t[0] + 0.5 * h * np.arange(2 * nsteps + 1)))
        A = np.ascontiguousarray(np.moveaxis(batch_jacobian(params, x0.T, torque=T_all[:, 0]),
                                             2, 0))
        coef = etdrk4_coefficients(A, h, stride=stride, nout=nq)
        kargs = (kernels.model_functions(params), kernels.pack_parameters(params, n),
                 np.zeros(n), np.ascontiguousarray(x0), T_all, *coef,
                 np.ascontiguousarray(A[:, nq:]), np.array(divergence_limits(p.model)), t,
                 stride, 1, nsteps, nq)
        fns["coefficients"] = lambda: etdrk4_coefficients(A, h, stride=stride, nout=nq)
        fns["numba_stepping_floor"] = lambda: kernels.etdrk4_kernel(*kargs)
    # Interleaved: the integration and the floor it is compared with, round after round.
    return timed_interleaved(fns, args.repeat, warmup=INTEGRATION_WARMUP)[0]


def run_benchmark(arm, args) -> dict:
    """Every measurement of the module docstring on the arm model ``arm`` (its name)."""
    p = arm_model(arm).defaults()
    n, nq = args.patients, len(p.model.dofs)
    load_before = list(os.getloadavg())
    backends = ["numba", "numpy"] if kernels.numba_available() else ["numpy"]
    out = {"machine": {"cpus": os.cpu_count(), "processor": platform.processor()
                       or platform.machine(), "python": platform.python_version(),
                       "numpy": np.__version__, "scipy": scipy.__version__,
                       "control": ct.__version__,
                       "numba": (importlib.metadata.version("numba")
                                 if kernels.numba_available() else None)},
           "arm": arm, "dofs": list(p.model.dofs), "patients": n, "seed": args.seed,
           "repeat": args.repeat,
           "date_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M")}
    if "numba" in backends and not args.smoke:
        out["numba_compile"] = compile_cost(arm)

    out["end_to_end"], runs = end_to_end(p, backends, args)
    run = runs[backends[0]]
    t = run.timepts
    out["method"] = run.settings["method"]
    if len(backends) == 2:
        out["backends_max_difference"] = {
            k: float(np.nanmax(np.abs(getattr(runs["numba"], k) - getattr(runs["numpy"], k))))
            for k in ("simulated", "torque", "torque_error", "final_errors", "settling_time",
                      "overshoot")}

    x0 = np.hstack([run.simulated[:, :, 0], np.zeros((n, nq))])
    out["integration"] = integration(p, run, x0, backends, args)

    # (a) the naive core loop, same torque samples and initial states as the run.
    patients = run.patients
    core = []
    t0 = time.perf_counter()
    for i in range(args.core):
        core.append(naive_core(patients[i], run.torque[i], x0[i], t))
    out["naive_core"] = {"patients_timed": args.core,
                         "per_patient_s": (time.perf_counter() - t0) / args.core}
    out["naive_core"]["scaled_s"] = out["naive_core"]["per_patient_s"] * n

    # (b) the naive end-to-end loop.
    sample = sample_patients(p, n=max(args.naive, args.tight), seed=args.seed)
    naive = []
    t0 = time.perf_counter()
    for i in range(args.naive):
        naive.append(naive_end_to_end(p, sample.patients[i], sample.z0[i], t))
    out["naive_end_to_end"] = {"patients_timed": args.naive,
                               "per_patient_s": (time.perf_counter() - t0) / args.naive}
    out["naive_end_to_end"]["scaled_s"] = out["naive_end_to_end"]["per_patient_s"] * n

    # (d) accuracy against the tight solve.
    k = args.tight
    y = tight_solve(p, sample.patients[:k], sample.z0[:k], t)
    acc = {f"armctl_{b}": float(np.abs(runs[b].simulated[:k] - y).max()) for b in backends}
    acc.update({f"armctl_{b}_h4": float(np.abs(runs[b + "_h4"].simulated[:k] - y).max())
                for b in backends})
    m = min(k, args.core)
    acc["naive_core"] = float(np.abs(np.stack(core[:m]) - y[:m]).max())
    m = min(k, args.naive)
    acc["naive_end_to_end"] = float(np.abs(np.stack(naive[:m]) - y[:m]).max())
    out["max_error_vs_tight"] = acc
    out["tight_patients"] = k

    # (f) two processes over two chunks.
    with process_pool(2) as pool:
        stats, _ = timed(lambda: monte_carlo(p, n=n, seed=args.seed, engine=Engine(
            chunk_size=-(-n // 2), executor=pool, quiet=True)), 1)
    out["workers_2"] = stats

    # (e) n-scaling, histories=False, fresh processes.
    out["scaling"] = [scaling_point(s, b, arm) for s in args.scaling for b in backends
                      if b == backends[0] or s <= args.scaling_numpy_max]

    out["expm"] = expm_comparison(run, n=min(n, 1000))

    base = out["naive_core"]["scaled_s"]
    ratios = {f"end_to_end_{b}": base / out["end_to_end"][b]["median_s"] for b in backends}
    ratios.update({f"end_to_end_{b}_no_histories":
                   base / out["end_to_end"][b + "_no_histories"]["median_s"] for b in backends})
    ratios.update({f"integration_{b}": base / out["integration"][b]["median_s"]
                   for b in backends})
    ratios["workers_2"] = base / out["workers_2"]["median_s"]
    ratios["naive_end_to_end"] = base / out["naive_end_to_end"]["scaled_s"]
    out["speedup_vs_naive_core"] = ratios
    if "numba" in backends:
        out["integration_over_floor"] = (out["integration"]["numba"]["median_s"]
                                         / out["integration"]["numba_stepping_floor"]["median_s"])
    out["machine"]["load_average_before"] = load_before
    out["machine"]["load_average_after"] = list(os.getloadavg())
    out["targets"] = targets(out)
    return out


def targets(o) -> list[dict]:
    """The arm's targets (:data:`TARGETS`, :data:`ACCURACY_TARGET`, :data:`FLOOR_TARGET`),
    each with its measured value and whether it is met."""
    arm, r, acc = o["arm"], o["speedup_vs_naive_core"], o["max_error_vs_tight"]
    rows = []
    for b, goal in TARGETS.get(arm, {}).items():
        if f"end_to_end_{b}" in r:
            rows.append({"target": f"end to end ≥ {goal}× (a), {b}", "value": r[f"end_to_end_{b}"],
                         "text": f"{r[f'end_to_end_{b}']:.0f}× "
                                 f"({r[f'end_to_end_{b}_no_histories']:.0f}× with "
                                 f"`histories=False`)", "met": r[f"end_to_end_{b}"] >= goal})
    worst = max(v for k, v in acc.items() if k.startswith("armctl_") and not k.endswith("_h4"))
    goal = f"{ACCURACY_TARGET:.0e}".replace("e-0", "e-")
    rows.append({"target": f"accuracy ≤ {goal} m or rad vs rtol 1e-10",
                 "value": worst, "text": f"{worst:.1e}", "met": worst <= ACCURACY_TARGET})
    if arm in FLOOR_TARGET and "integration_over_floor" in o:
        f = o["integration_over_floor"]
        rows.append({"target": f"integration within {FLOOR_TARGET[arm]:g}× of the stepping "
                               "floor", "value": f, "text": f"{f:.2f}×",
                     "met": f <= FLOOR_TARGET[arm]})
    return rows


def markdown(results) -> str:
    """The results of every arm as the Markdown tables docs/performance.md shows."""
    arms = results["arms"]
    L = []
    for o in arms.values():
        L += [f"**Arm `{o['arm']}`** ({len(o['dofs'])} DOFs: {', '.join(o['dofs'])}), "
              f"run {o['date_utc']} UTC.", "", arm_markdown(o)]
    L += ["**Targets**, end to end with histories (the default); each arm's ratios from its own "
          "run:", "", "| arm | target | measured | met |", "|---|---|---|---|"]
    for o in arms.values():
        L += [f"| {o['arm']} | {t['target']} | {t['text']} | {'yes' if t['met'] else '**no**'} |"
              for t in o["targets"]]
    return "\n".join(L) + "\n"


def arm_markdown(o) -> str:
    """One arm's results: machine and load, the run table, the n-scaling."""
    n = o["patients"]
    m = o["machine"]
    base = o["naive_core"]["scaled_s"]
    L = [f"Machine: {m['cpus']} CPUs ({m['processor']}), Python {m['python']}, numpy "
         f"{m['numpy']}, scipy {m['scipy']}, python-control {m['control']}, numba {m['numba']}. "
         f"Load average (1, 5, 15 min) before: "
         + ", ".join(f"{x:.2f}" for x in m["load_average_before"]) + "; after: "
         + ", ".join(f"{x:.2f}" for x in m["load_average_after"]) + ".", "",
         f"{n} nonlinear patients, seed {o['seed']}, {o['method']}; times are medians of "
         f"{o['repeat']} runs unless stated; ratios against (a) from the same run.", "",
         "| run | time [s] | × vs (a) | max error vs rtol 1e-10 [m, rad] |",
         "|---|---|---|---|"]
    acc = o["max_error_vs_tight"]
    nc = o["naive_core"]
    L.append(f"| (a) naive core loop: `input_output_response` LSODA, same torque and initial "
             f"states, no reference fitting ({nc['patients_timed']} timed, "
             f"{nc['per_patient_s'] * 1e3:.1f} ms each, scaled) | {base:.2f} | 1 | "
             f"{acc['naive_core']:.1e} |")
    ne = o["naive_end_to_end"]
    L.append(f"| (b) naive end to end: equilibrium, reference fit, feedforward, LSODA "
             f"({ne['patients_timed']} timed, {ne['per_patient_s'] * 1e3:.1f} ms each, scaled) "
             f"| {ne['scaled_s']:.2f} | {base / ne['scaled_s']:.2f} | "
             f"{acc['naive_end_to_end']:.1e} |")
    for b in ("numba", "numpy"):
        if b not in o["end_to_end"]:
            continue
        e = o["end_to_end"][b]
        L.append(f"| (c) `monte_carlo(backend=\"{b}\")` end to end, 1 process, histories "
                 f"(best {e['best_s']:.3f}) | {e['median_s']:.3f} | "
                 f"**{base / e['median_s']:.0f}** | {acc['armctl_' + b]:.1e} |")
        if b + "_first" in o["end_to_end"]:
            e = o["end_to_end"][b + "_first"]
            L.append(f"| (c) the same, the first {n}-patient run of the process (once; the "
                     f"medians follow {WARMUP} untimed runs) | "
                     f"{e['median_s']:.3f} | {base / e['median_s']:.0f} | |")
        e = o["end_to_end"][b + "_no_histories"]
        L.append(f"| (c) the same, `histories=False` | {e['median_s']:.3f} | "
                 f"{base / e['median_s']:.0f} | |")
        if b + "_h4" in o["end_to_end"]:
            e = o["end_to_end"][b + "_h4"]
            L.append(f"| (c) the same with histories and h = 4 ms (`stride=4`) | "
                     f"{e['median_s']:.3f} | {base / e['median_s']:.0f} | "
                     f"{acc['armctl_' + b + '_h4']:.1e} |")
    for b in ("numba", "numpy"):
        if b in o["integration"]:
            e = o["integration"][b]
            L.append(f"| (c) integration alone, `simulate_nonlinear_batch(backend=\"{b}\")` "
                     f"(Jacobians, φ-functions, steps) | {e['median_s']:.3f} | "
                     f"{base / e['median_s']:.0f} | |")
    if "numba_stepping_floor" in o["integration"]:
        e = o["integration"]["numba_stepping_floor"]
        c = o["integration"]["coefficients"]
        L.append(f"| compiled ETDRK4 stepping floor (kernel steps only) | {e['median_s']:.3f} | "
                 f"{base / e['median_s']:.0f} | |")
        L.append(f"| of which not stepping: coefficients (`etdrk4_coefficients`) | "
                 f"{c['median_s']:.3f} | | |")
    w = o["workers_2"]
    L.append(f"| (f) `process_pool(2)`, 2 chunks of {-(-n // 2)}, default backend | "
             f"{w['median_s']:.3f} | {base / w['median_s']:.0f} | |")
    L.append("")
    if "integration_over_floor" in o:
        L.append(f"Integration (numba) / stepping floor: {o['integration_over_floor']:.2f}.")
    if "backends_max_difference" in o:
        d = o["backends_max_difference"]
        L.append("Largest difference numba − numpy over the whole run: "
                 + ", ".join(f"{k} {v:.1e}" for k, v in d.items()) + ".")
    if "numba_compile" in o:
        c = o["numba_compile"]
        L.append(f"numba compile cost, first call in a fresh process: {c['cold_s']:.1f} s "
                 f"with an empty cache, {c['cached_s']:.2f} s with the cache (`cache=True`).")
    x = o["expm"]
    L.append(f"Batched Taylor expm vs `scipy.linalg.expm` on {x['matrices']} augmented "
             f"{x['size']}×{x['size']} ETDRK4 matrices: {x['armctl_taylor_s']:.3f} s vs "
             f"{x['scipy_expm_s']:.3f} s, max relative difference {x['max_rel_difference']:.1e}.")
    L += ["", "(e) n-scaling, `histories=False`, each in a fresh process (default workers and "
          "chunking):", "", "| patients | backend | workers | chunk | time [s] | "
          "peak RSS process [MB] | peak RSS largest worker [MB] |", "|---|---|---|---|---|---|---|"]
    for s in o["scaling"]:
        L.append(f"| {s['n']:,} | {s['backend']} | {s['workers']} | {s['chunk_size']} | "
                 f"{s['s']:.2f} | {s['rss_parent_mb']:.0f} | {s['rss_worker_max_mb']:.0f} |")
    return "\n".join(L) + "\n"


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--child-scaling"]:
        return child(argv[1:])
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arm", type=lambda s: s.split(","), default=["thesis", "arm6"],
                    help=f"arm models, comma-separated (of {', '.join(ARM_MODELS)}; default "
                         "thesis,arm6)")
    ap.add_argument("--patients", type=int, default=1000)
    ap.add_argument("--core", type=int, default=50, help="patients timed in the core loop (a)")
    ap.add_argument("--naive", type=int, default=5, help="patients timed end to end (b)")
    ap.add_argument("--tight", type=int, default=4, help="patients checked against rtol=1e-10")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=9, help="timed runs per measurement (median)")
    ap.add_argument("--scaling", type=lambda s: [int(x) for x in s.split(",")],
                    default=[1000, 10000, 100000])
    ap.add_argument("--scaling-numpy-max", type=int, default=10000,
                    help="largest n of the scaling also run with the numpy backend")
    ap.add_argument("--out", type=Path, default=None,
                    help="directory for bench_montecarlo.json and .md (default "
                         "benchmarks/results; with --smoke a new temporary directory, so "
                         "that the committed results stay)")
    ap.add_argument("--smoke", action="store_true",
                    help="a few patients, one repeat: checks that the script runs")
    args = ap.parse_args(argv)
    unknown = [a for a in args.arm if a not in ARM_MODELS]
    if unknown:
        ap.error(f"--arm: unknown arm model(s) {unknown} (known: {', '.join(ARM_MODELS)})")
    if args.smoke:
        args.patients, args.core, args.naive, args.tight, args.repeat = 12, 2, 1, 2, 1
        args.scaling, args.scaling_numpy_max = [16], 16
    if args.out is None:
        args.out = (Path(tempfile.mkdtemp(prefix="bench_montecarlo-smoke-")) if args.smoke
                    else HERE / "results")
    path = args.out / "bench_montecarlo.json"
    old = json.loads(path.read_text()).get("arms", {}) if path.exists() else {}
    new = {a: run_benchmark(a, args) for a in args.arm}
    out = {"arms": {a: new.get(a, old.get(a)) for a in ARM_MODELS if a in new or a in old}}
    md = markdown(out)
    args.out.mkdir(parents=True, exist_ok=True)
    for name, text in ((path.name, json.dumps(out, indent=2) + "\n"), ("bench_montecarlo.md", md)):
        with atomic_open(args.out / name, "w", encoding="utf-8") as fh:
            fh.write(text)
    print(md)
    print(f"written to {args.out}", file=sys.stderr)
    return out


if __name__ == "__main__":
    main()
