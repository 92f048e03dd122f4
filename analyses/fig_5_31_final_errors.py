"""Figs. 5.31-5.36: histograms of the final displacement and elbow-torque errors over 1000 patients.

Runs ``armctl.monte_carlo`` (statistics only, no histories kept) or loads a
saved run, and draws the distribution of the error at t_final for the hand,
forearm, horizontal elbow, vertical elbow and elbow-angle displacements and
the elbow torque, with the thesis's quoted extremes marked where it gives one.

Usage: python analyses/fig_5_31_final_errors.py [OUTDIR] [--patients N] [--model M]
       [--feedforward M] [--load FILE]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import armctl  # noqa: E402

PANELS = [
    ("Fig. 5.31", "hand z1", "m", None),
    ("Fig. 5.32", "forearm z2", "m", None),
    ("Fig. 5.33", "horizontal elbow z3", "m", None),
    ("Fig. 5.34", "vertical elbow y1", "m", -1e-5),       # thesis: minimum -1e-5 m
    ("Fig. 5.35", "elbow angle θ", "deg", 4e-3),          # thesis: maximum 4e-3 deg
    ("Fig. 5.36", "elbow torque", "N·m", -0.4),           # thesis: minimum -0.4 N·m
]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output")
    parser.add_argument("--patients", type=int, default=1000)
    parser.add_argument("--model", choices=("nonlinear", "linear"), default="nonlinear")
    parser.add_argument("--feedforward", choices=("nonlinear", "linear"), default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--load", default=None, help="a run saved by MonteCarloResult.save")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    if args.load:
        r = armctl.MonteCarloResult.load(args.load)
    else:
        r = armctl.monte_carlo(armctl.ArmParameters.thesis(), n=args.patients,
                               model=args.model, feedforward=args.feedforward,
                               seed=args.seed, histories=False)
    print(r.summary())
    ok = r.status == "ok"
    finals = [r.final_errors[ok, k] for k in range(4)]
    finals += [np.degrees(r.final_errors[ok, 4]), r.final_torque_error[ok]]

    fig, axes = plt.subplots(3, 2, figsize=(11, 10))
    for ax, (num, what, unit, thesis), x in zip(axes.ravel(), PANELS, finals, strict=True):
        ax.hist(x, bins=40, color="C0", alpha=0.8)
        ax.axvline(x.min(), color="C2", ls=":", lw=1, label=f"min {x.min():.2e}")
        ax.axvline(x.max(), color="C3", ls=":", lw=1, label=f"max {x.max():.2e}")
        if thesis is not None:
            ax.axvline(thesis, color="k", ls="--", lw=1, label=f"thesis {thesis:g}")
        ax.set_title(f"{num}: final {what} error")
        ax.set_xlabel(f"error at t = {r.settings['t_final']:g} s [{unit}]")
        ax.set_ylabel("patients")
        ax.legend(fontsize=8)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Final errors, {int(ok.sum())} patients ({r.settings['model']} patients, "
                 f"{r.settings['feedforward']} feedforward, ±{r.settings['dispersion']:g})")
    fig.tight_layout()
    path = out / f"fig_5_31_final_errors_{r.settings['model']}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return r


if __name__ == "__main__":
    main()
