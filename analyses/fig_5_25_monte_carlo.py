"""Figs. 5.25-5.30: error histories of the five displacements and the torque, 1000 patients.

Runs ``armctl.monte_carlo`` (nonlinear patients, nominal feedforward applied
open loop, ±6 % dispersion, z0 ~ U(5, 25) cm) or loads a saved run, and draws
one panel per thesis figure: hand, forearm, horizontal elbow, vertical elbow
and elbow-angle errors (simulated − reference), the applied torque with the
60 N·m limit (Fig. 5.30), and the torque error, by ``MonteCarloResult.plot``.

Usage: python analyses/fig_5_25_monte_carlo.py [OUTDIR] [--patients N] [--model M]
       [--feedforward M] [--load FILE]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import armctl  # noqa: E402


def run_or_load(args):
    if args.load:
        return armctl.MonteCarloResult.load(args.load)
    p = armctl.ArmParameters.thesis()
    return armctl.monte_carlo(p, n=args.patients, model=args.model,
                              feedforward=args.feedforward, seed=args.seed)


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

    r = run_or_load(args)
    print(r.summary())
    fig = r.plot("errors")      # the result draws its own figure (history sample if needed)
    path = out / f"fig_5_25_monte_carlo_{r.settings['model']}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return r


if __name__ == "__main__":
    main()
