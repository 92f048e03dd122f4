"""Generated blocks of the README's "Reference trajectories and feedforward" section."""

from __future__ import annotations

import contextlib
import io

import numpy as np

import armctl
from armctl.cli import main


def track_console() -> str:
    """``armctl track --z0 0.15`` as the README shows it (the command's own output)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["track", "--z0", "0.15"])
    if code != 0:
        raise RuntimeError(f"armctl track --z0 0.15 exited {code}")
    return ("```console\n$ armctl track --z0 0.15                                 "
            "# linear design on the linear arm\n" + out.getvalue().rstrip("\n") + "\n```")


def feedforward_summary() -> str:
    """Peak torques at the three Table 5.3 excitations and the nonlinear arm's θ bias."""
    p = armctl.ArmParameters.thesis()
    t = np.linspace(0.0, 1.0, 1001)
    peaks = []
    for z0 in armctl.thesis.TABLE_5_3_Z0:
        refs = armctl.reference_trajectories(p, z0=z0, model="linear")
        peaks.append(armctl.feedforward_torque(p, refs, t, model="linear").peak)
    limit = armctl.thesis.TORQUE_LIMIT
    bias = np.degrees(armctl.nonlinear_equilibrium(p)[4] - armctl.equilibrium(p)[4])
    nl = []
    for z0 in armctl.thesis.TABLE_5_3_Z0:
        refs = armctl.reference_trajectories(p, z0=z0, model="nonlinear")
        nl.append(armctl.feedforward_torque(p, refs, t, model="nonlinear").peak)
    zs = ", ".join(f"{100 * z:g}" for z in armctl.thesis.TABLE_5_3_Z0[:-1])
    return (f"Peak torques of the linear design are {peaks[0]:.1f}, {peaks[1]:.1f} and "
            f"{peaks[2]:.1f} N·m at z0 = {zs} and {100 * armctl.thesis.TABLE_5_3_Z0[-1]:g} cm, "
            f"all under {limit:g} N·m. The thesis's linear design leaves the nonlinear arm with "
            f"a steady-state elbow-angle error of {bias:+.2f}°, the gap between the two models' "
            f"equilibria; references between the nonlinear equilibria remove it and need at most "
            f"{max(nl):.2f} N·m.")


BLOCKS = {
    "readme.track_output": track_console,
    "readme.feedforward": feedforward_summary,
}
