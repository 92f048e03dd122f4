"""Figs. 5.25-5.30: error histories of the five displacements and the torque, 1000 patients.

Runs ``armctl.monte_carlo`` (nonlinear patients, nominal feedforward applied
open loop, ±6 % dispersion, z0 ~ U(5, 25) cm) or loads a saved run, and draws
one panel per thesis figure: hand, forearm, horizontal elbow, vertical elbow
and elbow-angle errors (simulated − reference), the applied torque with the
60 N·m limit (Fig. 5.30), and the torque error.

Usage: python analyses/fig_5_25_monte_carlo.py [OUTDIR] [--patients N] [--model M]
       [--feedforward M] [--load FILE]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

import armctl  # noqa: E402

TITLES = {
    "z1": ("Fig. 5.25", "hand displacement error", "m"),
    "z2": ("Fig. 5.26", "forearm displacement error", "m"),
    "z3": ("Fig. 5.27", "horizontal elbow displacement error", "m"),
    "y1": ("Fig. 5.28", "vertical elbow displacement error", "m"),
    "theta": ("Fig. 5.29", "elbow angle error", "deg"),
}


def _histories(ax, t, Y, color):
    segs = np.stack([np.broadcast_to(t, Y.shape), Y], axis=-1)
    ax.add_collection(LineCollection(segs, linewidths=0.3, colors=color, alpha=0.35))
    ax.set_xlim(t[0], t[-1])
    lo, hi = np.nanmin(Y), np.nanmax(Y)
    pad = 0.05 * (hi - lo or 1.0)
    ax.set_ylim(lo - pad, hi + pad)
    ax.grid(True, alpha=0.3)


def run_or_load(args):
    if args.load:
        return armctl.MonteCarloResult.load(args.load)
    p = armctl.ArmParameters.thesis()
    return armctl.monte_carlo(p, n=args.patients, model=args.model,
                              feedforward=args.feedforward, seed=args.seed)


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

    r = run_or_load(args)
    if r.simulated is None:
        raise SystemExit("the loaded run has no histories (histories=False)")
    print(r.summary())
    t = r.timepts
    E = r.errors
    tag = f"{r.settings['model']} patients, {r.settings['feedforward']} feedforward"

    fig, axes = plt.subplots(4, 2, figsize=(11, 12), sharex=True)
    axes = axes.ravel()
    for k, dof in enumerate(armctl.DOFS):
        num, what, unit = TITLES[dof]
        Y = np.degrees(E[:, k]) if dof == "theta" else E[:, k]
        _histories(axes[k], t, Y, "C0")
        axes[k].set_title(f"{num}: {what}")
        axes[k].set_ylabel(f"error [{unit}]")
    _histories(axes[5], t, r.torque, "C1")
    limit = r.settings["torque_limit"]
    peak = float(np.nanmax(np.abs(r.torque)))
    if peak > 0.5 * limit:
        axes[5].axhline(limit, color="k", ls="--", lw=1, label=f"limit {limit:g} N·m")
        axes[5].set_ylim(top=1.05 * limit)
        axes[5].legend(loc="upper right")
    axes[5].set_title(f"Fig. 5.30: applied torque (peak {peak:.3g}, limit {limit:g} N·m)")
    axes[5].set_ylabel("T [N·m]")
    _histories(axes[6], t, r.torque_error, "C3")
    axes[6].set_title("Torque error (patient's need − applied)")
    axes[6].set_ylabel("ΔT [N·m]")
    axes[7].axis("off")
    axes[7].text(0.0, 0.9, f"{r.n} patients, {tag}\n"
                 f"dispersion ±{r.settings['dispersion']:g} ({r.settings['distribution']}), "
                 f"seed {r.seed}\nz0 in {r.settings['z0_range']} m\n"
                 f"status: {r.summary().counts}", va="top", family="monospace", fontsize=9)
    for ax in axes[4:7]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"Monte Carlo: {tag}")
    fig.tight_layout()
    path = out / f"fig_5_25_monte_carlo_{r.settings['model']}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")
    return r


if __name__ == "__main__":
    main()
