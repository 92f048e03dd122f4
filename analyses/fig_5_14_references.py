"""Reproduces Figs. 5.14-5.19: reference displacements and elbow torque for z0 = 5, 15, 25 cm.

The references are the eight-term exponentials of eqs. (4.3)-(4.7) from the
z0 equilibrium (eq. 3.51) to the unforced one (eq. 3.52), the torque that of
eq. (4.18)/(4.19) (errata 2-3 fixed). Dashed: the same construction between
the nonlinear model's own equilibria with the torque of eq. (3.43) row 5
(not in the thesis). Prints the peak torques (docs/feedforward.md).

Usage: python analyses/fig_5_14_references.py [OUTDIR]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import armctl  # noqa: E402

Z0S = armctl.thesis.TABLE_5_3_Z0
FIGS = (("5.14", "z1", "hand"), ("5.15", "z2", "forearm"), ("5.16", "z3", "horizontal elbow"),
        ("5.17", "y1", "vertical elbow"), ("5.18", "theta", "elbow angle"))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    p = armctl.ArmParameters.thesis()
    t = np.linspace(0.0, armctl.thesis.THESIS_KNOTS[-1], 2001)
    refs = {(m, z): armctl.reference_trajectories(p, z0=z, model=m)
            for m in ("linear", "nonlinear") for z in Z0S}
    torques = {(m, z): armctl.feedforward_torque(p, refs[m, z], t, model=m)
               for m in ("linear", "nonlinear") for z in Z0S}

    for fig_no, dof, label in FIGS:
        fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
        for j, z in enumerate(Z0S):
            refs["linear", z].plot(t, axes=[ax], dofs=[dof], color=f"C{j}",
                                   label=f"z0 = {100 * z:g} cm")
            refs["nonlinear", z].plot(t, axes=[ax], dofs=[dof], color=f"C{j}", ls="--", lw=1)
        ax.set_title(f"Fig. {fig_no}: reference {label} displacement\n"
                     "(solid: eq. 3.51/3.52 equilibria; dashed: nonlinear equilibria)",
                     fontsize="medium")
        ax.legend(fontsize="small")
        name = f"fig_{fig_no.replace('.', '_')}_reference_{dof}.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        print(f"wrote {out / name}")

    fig, ax = plt.subplots(figsize=(6.4, 4.0), layout="constrained")
    for j, z in enumerate(Z0S):
        torques["linear", z].plot(ax=ax, color=f"C{j}", label=f"z0 = {100 * z:g} cm")
        torques["nonlinear", z].plot(ax=ax, color=f"C{j}", ls="--", lw=1)
    ax.set_title("Fig. 5.19: feedforward elbow torque\n"
                 "(solid: eq. 4.18 linear; dashed: eq. 3.43 row 5 on nonlinear references)",
                 fontsize="medium")
    ax.legend(fontsize="small")
    fig.savefig(out / "fig_5_19_torque.png", dpi=110)
    plt.close(fig)
    print(f"wrote {out / 'fig_5_19_torque.png'}")

    print(f"\nPeak feedforward torque |T| on [0, 1] s (limit {armctl.thesis.TORQUE_LIMIT:g} N·m)")
    print(f"{'z0 [cm]':>8} {'design':>10} {'peak [N·m]':>11} {'at t [s]':>9} "
          f"{'T(0) [N·m]':>11} {'within':>7}")
    for m in ("linear", "nonlinear"):
        for z in Z0S:
            ff = torques[m, z]
            print(f"{100 * z:8g} {m:>10} {ff.peak:11.3f} {ff.peak_time:9.4f} "
                  f"{ff.torque[0]:11.4f} {str(ff.within_limit):>7}")
    print("\nHolding torque the nonlinear arm needs at the linear references' target "
          "(eq. 3.43 row 5 at K⁻¹F):")
    ff = armctl.feedforward_torque(p, refs["linear", 0.15], np.array([1.5]), model="nonlinear")
    print(f"  {ff.torque[0]:.3f} N·m")
    print("\nCondition numbers of the equilibrated 8x8 systems: "
          + ", ".join(f"r = {r.rate:g}: {r.cond:.2e}" for r in refs["linear", 0.15].references[3:]))


if __name__ == "__main__":
    main()
