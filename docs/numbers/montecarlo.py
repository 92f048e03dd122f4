"""Generated numbers of docs/monte-carlo.md and docs/feedforward.md (armctl's own runs).

Cheap by design: three 1000-patient Monte Carlo runs (about 1.5 s each on one
core), a few references and torques, and the nominal tracking runs by the
batched integrators (one call per design/arm pairing) instead of the
solve_ivp runs of ``armctl track``.
"""

from __future__ import annotations

import functools
import math

import numpy as np

import armctl
from armctl import thesis
from armctl.montecarlo import nominal_target, simulate_patients
from armctl.patients import stack_parameters

P = armctl.ArmParameters.thesis()
DEG = 180.0 / math.pi
PAIRINGS = (("NL/NL", "nonlinear", None), ("NL/L", "nonlinear", "linear"),
            ("L/L", "linear", None))


@functools.cache
def _run(model, feedforward):
    return armctl.monte_carlo(P, n=thesis.MONTE_CARLO.n_patients, model=model,
                              feedforward=feedforward, seed=0,
                              histories=(model, feedforward) == ("nonlinear", None))


def _runs():
    return [(name, _run(m, f)) for name, m, f in PAIRINGS]


def _ok(r):
    return r.status == "ok"


def _g(x, digits=2):
    """Engineering-style number: 3 significant digits by default."""
    return f"{x:.{digits + 1}g}" if abs(x) >= 1e-3 or x == 0 else f"{x:.{digits}e}"


def claims() -> str:
    mc = thesis.MONTE_CARLO
    rows = []
    cells = {k: [] for k in ("settle", "over", "theta", "y1", "terr", "peak")}
    for _, r in _runs():
        ok = _ok(r)
        st, ov = r.settling_time[ok], r.overshoot[ok]
        fe, te = r.final_errors[ok], r.final_torque_error[ok]
        cells["settle"].append(f"z1–z3 max {st[:, :3].max(axis=0).min():.3f}–"
                               f"{st[:, :3].max(axis=0).max():.3f} s; y1 {st[:, 3].max():.2f} s, "
                               f"θ {st[:, 4].max():.2f} s")
        cells["over"].append(f"z1–z3 max {ov[:, :3].max():.1e} %; y1 {ov[:, 3].max():.3g} %, "
                             f"θ {ov[:, 4].max():.3g} %")
        th = fe[:, 4] * DEG
        cells["theta"].append(f"{th.min():+.3g} … {th.max():+.3g} ° "
                              f"(max \\|θ\\| {np.abs(th).max() / mc.max_theta_error_deg:.3g}× "
                              "the claim)")
        cells["y1"].append(f"min {fe[:, 3].min():.3g} m "
                           f"({fe[:, 3].min() / mc.min_y1_error:.3g}× the claim)")
        cells["terr"].append(f"{te.min():+.3g} … {te.max():+.3g} N·m")
        s = r.summary().peak_torque
        cells["peak"].append(f"max {np.nanmax(r.peak_torque):.3g} N·m, "
                             f"{s['above_limit']} above {s['limit']:g}")
    claims_text = [
        ("settle", f"errors settle within {mc.settling_time:g} s"),
        ("over", f"no overshoot ({mc.overshoot:g} %)"),
        ("theta", f"largest final elbow-angle error {mc.max_theta_error_deg:g} °"),
        ("y1", f"minimum vertical elbow error {mc.min_y1_error:g} m"),
        ("terr", f"elbow torque error as low as {mc.min_torque_error:g} N·m"),
        ("peak", f"torque below {mc.peak_torque:g} N·m"),
    ]
    head = "| thesis claim (section 5.5, abstract) | " + " | ".join(n for n, *_ in PAIRINGS)
    rows = [head + " |", "|---" * (1 + len(PAIRINGS)) + "|"]
    for key, text in claims_text:
        rows.append(f"| {text} | " + " | ".join(cells[key]) + " |")
    counts = ", ".join(f"{name}: " + ", ".join(f"{v} {k}" for k, v in
                                                r.summary().counts.items() if v)
                       for name, r in _runs())
    return "\n".join(rows) + f"\n\nStatus counts ({mc.n_patients} patients, seed 0): {counts}."


def final_errors() -> str:
    rows = ["| final error at 1 s | " + " | ".join(n for n, *_ in PAIRINGS) + " |",
            "|---" * (1 + len(PAIRINGS)) + "|"]
    for k, dof in enumerate(armctl.DOFS):
        unit, scale = ("mm", 1e3) if dof != "theta" else ("°", DEG)
        cells = []
        for _, r in _runs():
            x = r.final_errors[_ok(r), k] * scale
            cells.append(f"{x.min():+.3g} … {x.max():+.3g} {unit} (std {x.std():.2g})")
        rows.append(f"| {dof} | " + " | ".join(cells) + " |")
    qf = nominal_target(P, "nonlinear")
    return ("\n".join(rows) + f"\n\nThe nominal arm's unforced nonlinear equilibrium has z3 = "
            f"{qf[2]:.3f} m.")


def equilibria() -> str:
    lin = [armctl.equilibrium(P, z0=z)[4] * DEG for z in (0.05, 0.25)]
    nl = [armctl.nonlinear_equilibrium(P, z0=z)[4] * DEG for z in (0.05, 0.25)]
    lin0 = armctl.equilibrium(P)[4] * DEG
    nl0 = armctl.nonlinear_equilibrium(P)[4] * DEG
    bias = _run("nonlinear", "linear")
    th = bias.final_errors[_ok(bias), 4] * DEG
    return (f"Eq. (4.18)'s target is the linear equilibrium K⁻¹F (θ = {lin0:.2f} °); the "
            f"nonlinear arm's unforced equilibrium is at {nl0:.2f} °, and NL/L's final θ "
            f"errors lie in {th.min():+.3f} … {th.max():+.3f} °. Between z0 = 5 and 25 cm the "
            f"nonlinear equilibrium angle moves from {nl[0]:.3f} ° to {nl[1]:.3f} ° "
            f"(unforced {nl0:.3f} °), the linear one from {lin[0]:.2f} ° to {lin[1]:.2f} ° "
            f"(unforced {lin0:.2f} °).")


def histories() -> str:
    r = _run("nonlinear", None)
    E = r.errors[_ok(r)]
    t = r.timepts
    parts = []
    for k, dof in enumerate(armctl.DOFS):
        i, j = np.unravel_index(np.argmax(np.abs(E[:, k])), E[:, k].shape)
        scale, unit = (1.0, "m") if dof != "theta" else (DEG, "°")
        parts.append(f"{dof} {E[i, k, j] * scale:+.3g} {unit} at {t[j] * 1e3:.0f} ms")
    return "Largest error of each DOF over all patients (NL/NL): " + ", ".join(parts) + "."


@functools.lru_cache(maxsize=1)
def _chunk_runs():
    kw = dict(n=12, seed=9, t_final=0.5)
    return (armctl.monte_carlo(P, engine=armctl.Engine(chunk_size=12), **kw),
            armctl.monte_carlo(P, engine=armctl.Engine(chunk_size=1), **kw))


def determinism() -> str:
    a, b = _chunk_runs()
    names = ("final_errors", "simulated", "torque", "torque_error", "overshoot", "settling_time")
    same = [name for name in names if np.array_equal(getattr(a, name), getattr(b, name),
                                                     equal_nan=True)]
    diff = {name: float(np.nanmax(np.abs(getattr(a, name) - getattr(b, name))))
            for name in names if name not in same}
    text = ("Measured between chunk sizes 12 and 1 (12 patients, seed 9, 0.5 s): "
            + (f"bit-identical in {', '.join(same)}" if same else "no array bit-identical"))
    if diff:
        text += "; largest differences " + ", ".join(f"{k} {v:.1e}" for k, v in diff.items())
    return text + "."


# ---------------------------------------------------------------------------
# docs/feedforward.md
# ---------------------------------------------------------------------------
def _confluent(rate, knots=thesis.THESIS_KNOTS, n=8):
    """The confluent Vandermonde system of section 4.2, written out independently."""
    k = np.arange(1, n + 1)
    rows = []
    for t in knots:
        rows.append(np.exp(-rate * k * t))
        rows.append(-rate * k * np.exp(-rate * k * t))
    return np.array(rows)


def conditioning() -> str:
    parts = []
    for r in (1.5, 0.5):
        ref = armctl.ExponentialReference.fit(1.0, 0.0, r)
        parts.append(f"{np.linalg.cond(_confluent(r)):.2g} unscaled and {ref.cond:.2g} after "
                     f"equilibration for r = {r:g} s⁻¹")
    refs = armctl.reference_trajectories(P, z0=0.15)
    th = refs["theta"]
    travel = abs(th.initial - th.final)
    return (f"Condition numbers: {'; '.join(parts)}. The θ reference of z0 = 15 cm has "
            f"coefficients up to {np.abs(th.coefficients).max():.2g} for a travel of "
            f"{travel:.2g} rad.")


def references() -> str:
    refs = armctl.reference_trajectories(P, z0=0.15)
    z1 = refs["z1"]
    t = np.linspace(0.35, 1.0, 6501)
    ripple_z = max(float(np.max(np.abs(refs[d].position(t) - refs[d].final)))
                   for d in ("z1", "z2", "z3"))
    ripple_th = float(np.max(np.abs(refs["theta"].position(t) - refs["theta"].final)))
    bare = abs(float(z1.position(10.0, hold=False)) / z1.final)
    ff = armctl.feedforward_torque(P, refs, np.array([1.0 - 1e-9, 1.0 + 1e-9]))
    step = abs(ff.torque[1] - ff.torque[0])
    return (f"Between 0.35 and 1 s the references deviate from their targets by up to "
            f"{ripple_z * 1e3:.2f} mm (z1, z2, z3) and {ripple_th:.1e} rad (θ); at t = 10 s "
            f"the bare z1 sum is {bare:.1e} of its target; the held torque steps at 1 s by "
            f"{step:.1e} N·m (z0 = 15 cm).")


def peaks() -> str:
    t = np.linspace(0.0, 1.0, 2001)
    rows = ["| z0 | linear design (eq. 4.18) | at t | nonlinear design (eq. 3.43 row 5) | at t |",
            "|---|---|---|---|---|"]
    ratios = []
    for z in thesis.TABLE_5_3_Z0:
        lin = armctl.feedforward_torque(P, armctl.reference_trajectories(P, z0=z), t)
        nl = armctl.feedforward_torque(P, armctl.reference_trajectories(
            P, z0=z, model="nonlinear"), t, model="nonlinear")
        ratios.append(lin.peak / nl.peak)
        rows.append(f"| {z * 100:g} cm | {lin.peak:.2f} N·m | {lin.peak_time:.3f} s | "
                    f"{nl.peak:.2f} N·m | {nl.peak_time:.3f} s |")
    d_lin = (armctl.equilibrium(P, z0=0.15)[4] - armctl.equilibrium(P)[4]) * DEG
    d_nl = (armctl.nonlinear_equilibrium(P, z0=0.15)[4] - armctl.nonlinear_equilibrium(P)[4])
    return ("\n".join(rows) + f"\n\nThe linear design needs {min(ratios):.0f} to "
            f"{max(ratios):.0f} times the torque of the nonlinear one; z0 = 15 cm moves the "
            f"target θ by {abs(d_lin):.2f} ° in the linear model and by {abs(d_nl) * DEG:.3f} ° "
            "in the nonlinear one.")


def _track(design, arm, z0s, t):
    """Nominal tracking of section 5.4 for several z0 at once (batched integrators).

    References between the design model's equilibria (under z0, unforced); the arm
    starts at rest in its own equilibrium under z0; the design's torque, open loop.
    """
    eq = {"linear": armctl.equilibrium, "nonlinear": armctl.nonlinear_equilibrium}
    q_start = np.stack([eq[design](P, z0=z) for z in z0s])
    refs = armctl.reference_batch(q_start, eq[design](P))
    ff = armctl.feedforward_torque(P, refs, t, model=design)
    arm0 = np.stack([eq[arm](P, z0=z) for z in z0s])
    params = stack_parameters([P] * len(z0s))
    res = simulate_patients(params, arm0, t, ff.torque, model=arm, stride=1,
                            off_grid=lambda s: armctl.feedforward_torque(
                                P, refs, s, model=design).torque)
    return res.states - refs.position(t), ff


def _small(x, scale, unit, floor):
    v = x * scale
    return f"< {floor:g} {unit}" if abs(v) < floor else f"{v:+.2g} {unit}"


def tracking() -> str:
    t = np.linspace(0.0, 1.0, 2001)
    z0s = thesis.TABLE_5_3_Z0
    i35, i1 = int(np.searchsorted(t, 0.35)), t.size - 1
    rows = ["| design → arm | z0 | at 0.35 s: max \\|e\\| z1–y1 | θ | at 1 s: z1, z2, z3, y1 "
            "| θ | max \\|e\\| z1 on [0, 1] s | max \\|e\\| θ |", "|---" * 8 + "|"]
    for design, arm in (("linear", "linear"), ("linear", "nonlinear"),
                        ("nonlinear", "nonlinear")):
        E, _ = _track(design, arm, z0s, t)
        for i, z in enumerate(z0s):
            e35, e1 = E[i, :, i35], E[i, :, i1]
            rows.append(
                f"| {design} → {arm} | {z * 100:g} cm | "
                f"{_small(np.abs(e35[:4]).max(), 1e3, 'mm', 1e-4)} | "
                f"{_small(e35[4], DEG, '°', 1e-5)} | "
                + ", ".join(_small(x, 1e3, "mm", 1e-4) for x in e1[:4]) + " | "
                f"{_small(e1[4], DEG, '°', 1e-5)} | {np.abs(E[i, 0]).max() * 1e3:.0f} mm | "
                f"{np.abs(E[i, 4]).max() * DEG:.3g} ° |")
    gap = armctl.nonlinear_equilibrium(P) - armctl.equilibrium(P)
    hold = armctl.feedforward_torque(P, armctl.reference_trajectories(
        P, initial=armctl.equilibrium(P), final=armctl.equilibrium(P)), np.array([2.0]),
        model="nonlinear").torque[0]
    return ("\n".join(rows) + "\n\nThe steady-state error of the linear design on the "
            "nonlinear arm is the gap between the two unforced equilibria, "
            + ", ".join(f"{d} {g * (DEG if d == 'theta' else 1e3):+.3g} "
                        f"{'°' if d == 'theta' else 'mm'}"
                        for d, g in zip(armctl.DOFS, gap, strict=True))
            + f"; holding the nonlinear arm at the linear target would take {hold:+.1f} N·m of "
            "steady torque. (Computed for this page by the Monte Carlo's batched integrators with "
            "0.5 ms steps, whose accuracy tests/test_batch.py checks against rtol = 1e-10 "
            "solves; `analyses/fig_5_20_tracking.py` computes the same table with "
            "`armctl.track`.)")


def readme_console() -> str:
    lines = str(_run("nonlinear", None).summary()).splitlines()
    keep = lines[:6] + [lines[6], "..."] + [x for x in lines if x.startswith(("theta [deg]",
                                                                               "T error"))]
    return ("```console\n$ armctl montecarlo                                   "
            "# 1000 nonlinear patients, seed 0\n" + "\n".join(keep) + "\n...\n```")


BLOCKS = {
    "readme.montecarlo": readme_console,
    "monte-carlo.claims": claims,
    "monte-carlo.final-errors": final_errors,
    "monte-carlo.equilibria": equilibria,
    "monte-carlo.histories": histories,
    "monte-carlo.determinism": determinism,
    "feedforward.conditioning": conditioning,
    "feedforward.references": references,
    "feedforward.peaks": peaks,
    "feedforward.tracking": tracking,
}
