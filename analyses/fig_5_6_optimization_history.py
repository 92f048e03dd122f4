"""Reproduces Figs. 5.6-5.8: objective and the fifteen parameters over the optimisation iterations.

Runs armctl.optimize_parameters (SLSQP, z0 = 15 cm, Table 3.1's requirements)
from Table 5.2 or from a seeded random start and draws the objective and each
parameter against iteration (2-D analog of the thesis's 3-D surfaces). Writes
OUTDIR/fig_5_6_optimization_history.png and OUTDIR/optimal_parameters.toml.

Usage: python analyses/fig_5_6_optimization_history.py [OUTDIR] [--seed N]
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
    parser.add_argument("--seed", type=int, default=None,
                        help="start from Table 5.2 times U[0.7, 1.3] (default: Table 5.2)")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    start = (armctl.ArmParameters.thesis() if args.seed is None
             else armctl.random_start(args.seed))
    res = armctl.optimize_parameters(start, z0=0.15)
    print(res)
    axes = res.plot()
    fig = axes[0].figure
    fig.suptitle("optimisation history (SLSQP, z0 = 15 cm, definition matlab-r2021a)")
    fig.tight_layout()
    fig.savefig(out / "fig_5_6_optimization_history.png", dpi=110)
    plt.close(fig)
    res.params.save(out / "optimal_parameters.toml")
    print(f"wrote {out / 'fig_5_6_optimization_history.png'} and "
          f"{out / 'optimal_parameters.toml'}")
    return res


if __name__ == "__main__":
    main()
