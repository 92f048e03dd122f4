"""Reproduces Figs. 5.1-5.5: free response of the linear and nonlinear arm models at z0 = 15 cm.

Besides the thesis's linear model (eq. 3.50, expanded about theta = 0) and the
nonlinear model (eq. 3.43) this draws the Jacobian linearization about the
nonlinear model's true equilibrium, and prints the deviations of both linear
models from the nonlinear one (docs/linear-vs-nonlinear.md).

Usage: python analyses/fig_5_1_linear_vs_nonlinear.py [OUTDIR] [--z0 M]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import armctl  # noqa: E402

FIGURES = {"z1": "fig_5_1_hand", "z2": "fig_5_2_forearm", "z3": "fig_5_3_elbow",
           "y1": "fig_5_4_vertical_elbow", "theta": "fig_5_5_elbow_angle"}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
    parser.add_argument("--z0", type=float, default=0.15, help="excitation [m] (default 0.15)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    p = armctl.ArmParameters.thesis()
    cmp = armctl.compare_models(p, z0=args.z0, t_final=1.0)
    print(cmp)
    for dof, name in FIGURES.items():
        fig, ax = plt.subplots(figsize=(6.5, 3.2))
        cmp.plot(dof, axes=[ax], t_max=0.3)
        fig.savefig(out / f"{name}.png", dpi=120)
        plt.close(fig)
        print(f"wrote {out / (name + '.png')}")
    return cmp


if __name__ == "__main__":
    main()
