"""Generated numbers of docs/new-arm.md and docs/architecture.md: the registered arm models.

arm6 beside the thesis's arm at their defaults (Table 5.2; k6, c6 = Table 5.2's k5, c5):
modal tables of eq. (3.50) and the static equilibria; the generated modules' sizes.
"""

from __future__ import annotations

import math

import armctl
from armctl import derive, thesis

_ARMS = ("thesis", "arm6")


def _modes_table(name):
    p = armctl.arm_model(name).defaults()
    lines = ["| mode | natural frequency [Hz] | damping ratio | dominant DOF (energy share) |",
             "|---|---|---|---|"]
    for k, m in enumerate(armctl.modal_table(p), start=1):
        zeta = f"{m.damping_ratio:.4f}" if m.oscillatory else "1 (real)"
        lines.append(f"| {k} | {m.natural_frequency:.3f} | {zeta} | {m.dominant_dof} "
                     f"({m.participation[m.dominant_dof]:.3f}) |")
    return "\n".join(lines)


def new_arm_modes():
    return (f"**thesis** (5 DOFs)\n\n{_modes_table('thesis')}\n\n"
            f"**arm6** (6 DOFs)\n\n{_modes_table('arm6')}")


def new_arm_equilibria():
    lines = ["| arm | z0 [m] | θ linear [°] | θ nonlinear [°] | y1 nonlinear [mm] | "
             "yf nonlinear [mm] |", "|---|---|---|---|---|---|"]
    for name in _ARMS:
        model = armctl.arm_model(name)
        p = model.defaults()
        th, y1 = model.dofs.index("theta"), model.dofs.index("y1")
        for z0 in (0.0, thesis.NOMINAL_Z0):
            a = armctl.equilibrium(p, z0=z0)
            b = armctl.nonlinear_equilibrium(p, z0=z0)
            yf = f"{1e3 * b[model.dofs.index('yf')]:+.3f}" if "yf" in model.dofs else "—"
            lines.append(f"| {name} | {z0:g} | {math.degrees(a[th]):+.3f} | "
                         f"{math.degrees(b[th]):+.3f} | {1e3 * b[y1]:+.3f} | {yf} |"
                         .replace("-", "−"))
    return "\n".join(lines)


def architecture_generated():
    lines = ["| model | DOFs | parameters | generated module | lines |", "|---|---|---|---|---|"]
    for name in _ARMS:
        model = armctl.arm_model(name)
        path = derive.generated_path(name)
        n = path.read_text(encoding="utf-8").count("\n")
        lines.append(f"| {name} | {len(model.dofs)} | {len(model.parameters)} | "
                     f"`armctl/_generated/{path.name}` | {n} |")
    return "\n".join(lines)


BLOCKS = {
    "new-arm.modes": new_arm_modes,
    "new-arm.equilibria": new_arm_equilibria,
    "architecture.generated": architecture_generated,
}
