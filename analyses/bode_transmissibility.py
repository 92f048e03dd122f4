"""Bode plots of the arm's transmissibility z0 -> each DOF (dz0 = s*z0 folded in) and of T -> theta.

Not a thesis figure (the thesis shows time responses only); the modal table and
the DC gains are the static sensitivities of eq. (3.51).

Usage: python analyses/bode_transmissibility.py [OUTDIR]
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
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)

    p = armctl.ArmParameters.thesis()
    tr = armctl.transmissibility(p)
    print(tr)
    print()
    modes = armctl.modal_table(p)
    print(modes)
    for source, dofs, name in (("z0", None, "bode_transmissibility_z0"),
                               ("T", ["theta"], "bode_torque_theta")):
        cplt = tr.plot(source, dofs=dofs)
        cplt.figure.set_size_inches(7, 6)
        cplt.figure.savefig(out / f"{name}.png", dpi=110)
        plt.close(cplt.figure)
        print(f"wrote {out / (name + '.png')}")
    ax = modes.plot()
    ax.figure.savefig(out / "modal_participation.png", dpi=110)
    plt.close(ax.figure)
    return tr, modes


if __name__ == "__main__":
    main()
