"""Generated numbers of docs/new-arm.md and docs/architecture.md: the registered arm models.

arm6 beside the thesis's arm at their defaults (Table 5.2; k6, c6 = Table 5.2's k5, c5):
modal tables of eq. (3.50), the static equilibria, the feedforward torque and the
linear arm's tracking; the generated modules' sizes.
"""

from __future__ import annotations

import math

import numpy as np

import armctl
from armctl import derive, thesis

_ARMS = ("thesis", "arm6")


def _modes(name):
    p = armctl.arm_model(name).defaults()
    return [(f"{m.natural_frequency:.3f}",
             f"{m.damping_ratio:.4f}" if m.oscillatory else "1 (real)",
             f"{m.dominant_dof} ({m.participation[m.dominant_dof]:.3f})")
            for m in armctl.modal_table(p)]


def new_arm_modes():
    """The modes of eq. (3.50) of the two arms side by side, in order of frequency."""
    a, b = _modes("thesis"), _modes("arm6")
    lines = ["| mode | thesis f [Hz] | ζ | dominant DOF (energy share) | arm6 f [Hz] | ζ | "
             "dominant DOF (energy share) |", "|---|---|---|---|---|---|---|"]
    for k in range(max(len(a), len(b))):
        cells = [c for modes in (a, b) for c in (modes[k] if k < len(modes) else ("",) * 3)]
        lines.append(f"| {k + 1} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def new_arm_feedforward():
    """Peak feedforward torque (eqs. 4.18/4.19) and the linear arm's tracking, z0 = 15 cm."""
    lines = ["| arm | design | peak \\|T\\| [N·m] | at [s] | max \\|error\\| after 0.35 s, "
             "linear arm |", "|---|---|---|---|---|"]
    t = np.linspace(0.0, 1.0, 1001)
    for name in _ARMS:
        p = armctl.arm_model(name).defaults()
        for design in ("linear", "nonlinear"):
            refs = armctl.reference_trajectories(p, z0=thesis.NOMINAL_Z0, model=design)
            ff = armctl.feedforward_torque(p, refs, t, model=design)
            err = ""
            if design == "linear":
                res = armctl.track(p, z0=thesis.NOMINAL_Z0)
                e = res.max_error(0.35)
                err = ", ".join(f"{d} {1e3 * v:.3g} mm" if p.model.dof_units[d] == "m"
                                else f"{d} {math.degrees(v):.3g}°"
                                for d, v in zip(res.dofs, e, strict=True))
            lines.append(f"| {name} | {design} | {ff.peak:.4g} | {ff.peak_time:.3g} | {err} |")
    return "\n".join(lines)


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


def new_arm_steps():
    """Table 5.3's metrics (linear model, the thesis's definition) of both arms at z0 = 15 cm."""
    z0 = thesis.NOMINAL_Z0
    tables = {name: armctl.step_table(armctl.arm_model(name).defaults(), z0=(z0,))
              for name in _ARMS}
    lines = ["| DOF | thesis ts [s] | thesis OS [%] | arm6 ts [s] | arm6 OS [%] |",
             "|---|---|---|---|---|"]
    for dof in armctl.arm_model("arm6").dofs:
        cells = []
        for name in _ARMS:
            m = tables[name].get(z0, dof) if dof in tables[name].dofs else None
            cells += ["—", "—"] if m is None else [f"{m.settling_time:.4f}",
                                                  f"{m.overshoot:.2f}"]
        lines.append(f"| {dof} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: Patients of the Monte Carlo and controller blocks (the first of the 1000 of seed 0).
N_DOC = 100


def _deg_or_mm(unit, v):
    return f"{1e3 * v:.3g} mm" if unit == "m" else f"{math.degrees(v):.3g}°"


def new_arm_montecarlo():
    """The ±6 % Monte Carlo of both arms: statuses, p99 |final error| per DOF, peak torque."""
    lines = ["| arm | ok / n | " + " | ".join(f"p99 \\|{d}\\|" for d in
                                           armctl.arm_model("arm6").dofs)
             + " | peak \\|T\\| [N·m] |", "|---" * 9 + "|"]
    for name in _ARMS:
        p = armctl.arm_model(name).defaults()
        mc = armctl.monte_carlo(p, n=N_DOC, seed=0)
        ok = mc.status == "ok"
        cells = []
        for d in armctl.arm_model("arm6").dofs:
            if d not in p.model.dofs:
                cells.append("—")
                continue
            e = np.abs(mc.final_errors[ok, p.model.dofs.index(d)])
            cells.append(_deg_or_mm(p.model.dof_units[d], float(np.percentile(e, 99))))
        lines.append(f"| {name} | {int(ok.sum())} / {mc.n} | " + " | ".join(cells)
                     + f" | {np.nanmax(mc.peak_torque):.3g} |")
    return "\n".join(lines)


def new_arm_controllers():
    """p99 |final θ error| per law, ideal and sampled-data, of both arms (same patients)."""
    lines = ["| arm | law | p99 \\|final θ error\\| | stable | GM | PM [deg] |",
             "|---|---|---|---|---|---|"]
    for name in _ARMS:
        p = armctl.arm_model(name).defaults()
        cmp = armctl.compare_controllers(p, n=N_DOC, seed=0)
        for r in cmp.rows:
            gm = "—" if math.isnan(r.gain_margin) else f"{r.gain_margin:.3g}"
            pm = "—" if math.isnan(r.phase_margin) else f"{r.phase_margin:.3g}"
            lines.append(f"| {name} | {r.name} (ideal) | "
                         f"{math.degrees(r.final_errors['theta']['p99']):.3g}° | "
                         f"{r.stable}/{r.n} | {gm} | {pm} |")
        for r in cmp.sampled.rows:
            gm = "—" if r["gain_margin_db"] is None else f"{r['gain_margin_db']:.3g} dB"
            pm = "—" if r["phase_margin_deg"] is None else f"{r['phase_margin_deg']:.3g}"
            lines.append(f"| {name} | {r['controller']} (sampled, 1 kHz) | "
                         f"{math.degrees(r['p99_final_theta_error_rad']):.3g}° | "
                         f"{r['stable']} | {gm} | {pm} |")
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
    "new-arm.feedforward": new_arm_feedforward,
    "new-arm.equilibria": new_arm_equilibria,
    "new-arm.steps": new_arm_steps,
    "new-arm.montecarlo": new_arm_montecarlo,
    "new-arm.controllers": new_arm_controllers,
    "architecture.generated": architecture_generated,
}
