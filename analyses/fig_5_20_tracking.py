"""Reproduces Figs. 5.20-5.24: reference versus simulated displacements under the feedforward.

For z0 = 5, 15 and 25 cm the thesis's design (linear references, eq. 4.18
torque) is applied to the linear arm (eq. 3.50, control.forced_response) and
to the nonlinear arm (eq. 3.43, control.input_output_response); the nonlinear
design (nonlinear equilibria, eq. 3.43 row-5 torque) on the nonlinear arm is
added for comparison. Prints the tracking errors at 0.35 s and 1 s
(docs/feedforward.md).

Usage: python analyses/fig_5_20_tracking.py [OUTDIR] [--linear-only]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import armctl  # noqa: E402

Z0S = (0.05, 0.15, 0.25)
FIGS = (("5.20", "z1", "hand", 100.0, "cm"), ("5.21", "z2", "forearm", 100.0, "cm"),
        ("5.22", "z3", "horizontal elbow", 100.0, "cm"),
        ("5.23", "y1", "vertical elbow", 100.0, "cm"),
        ("5.24", "theta", "elbow angle", np.degrees(1.0), "deg"))
RUNS = (("linear", "linear", "-", "linear arm"),
        ("linear", "nonlinear", ":", "nonlinear arm"),
        ("nonlinear", "nonlinear", "-.", "nonlinear design, nonlinear arm"))


def fmt(dof, v):
    return f"{1e3 * v:+9.4f} mm" if dof != "theta" else f"{np.degrees(v):+9.5f} deg"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
    parser.add_argument("--linear-only", action="store_true",
                        help="skip the (slower) nonlinear simulations")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    p = armctl.ArmParameters.thesis()
    runs = RUNS[:1] if args.linear_only else RUNS
    res = {}
    for design, model, _, _ in runs:
        for z in Z0S:
            res[design, model, z] = armctl.track(p, z0=z, model=model, feedforward=design)

    for fig_no, dof, label, _, unit in FIGS:
        fig, ax = plt.subplots(figsize=(7.0, 4.4), layout="constrained")
        for j, z in enumerate(Z0S):
            color = f"C{j}"
            res["linear", "linear", z].plot(
                dofs=[dof], axes=[ax], simulated=False,
                reference_label="reference (linear design)" if j == 0 else None,
                reference_style=dict(ls="--", color="k", lw=0.8))
            for design, model, ls, name in runs:
                res[design, model, z].plot(dofs=[dof], axes=[ax], reference=False,
                                           label=f"z0 = {100 * z:g} cm, {name}", ls=ls,
                                           color=color, lw=1.2)
        ax.set_ylabel(f"{dof} [{unit}]")
        ax.set_title(f"Fig. {fig_no}: reference and simulated {label} displacement",
                     fontsize="medium")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize="x-small", ncol=2)
        name = f"fig_{fig_no.replace('.', '_')}_tracking_{dof}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        print(f"wrote {out / name}")

    print("\nTracking errors (simulated - reference), absolute coordinates")
    for design, model, _, _ in runs:
        for z in Z0S:
            r = res[design, model, z]
            print(f"\n{design} design on the {model} arm, z0 = {100 * z:g} cm: peak torque "
                  f"{r.feedforward.peak:.3f} N·m")
            e_max = np.max(np.abs(r.errors), axis=1)
            for d, dof in enumerate(armctl.DOFS):
                e35, e1 = r.error_at(0.35)[d], r.error_at(1.0)[d]
                print(f"  {dof:>5}: at 0.35 s {fmt(dof, e35)}   at 1 s {fmt(dof, e1)}   "
                      f"max |e| on [0, 1] s {fmt(dof, e_max[d])}")
    if not args.linear_only:
        gap = armctl.nonlinear_equilibrium(p) - armctl.equilibrium(p)
        print("\nNonlinear minus linear unforced equilibrium (the linear design's "
              "steady-state error on the nonlinear arm):")
        print("  " + ", ".join(f"{d} {fmt(d, v).strip()}" for d, v in zip(armctl.DOFS, gap,
                                                                       strict=True)))


if __name__ == "__main__":
    main()
