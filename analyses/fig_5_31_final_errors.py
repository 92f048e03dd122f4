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

import armctl  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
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
    fig = r.plot("final")       # histograms with the thesis's quoted extremes
    path = out / f"fig_5_31_final_errors_{r.settings['model']}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return r


if __name__ == "__main__":
    main()
