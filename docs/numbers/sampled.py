"""Generated blocks of docs/sampled.md: the sampled-data designs, their loops and the sweep.

The designs' margins, the patients' stability and the comparison run on the Monte
Carlo's 1000 patients (``N_DOC``); each of the 16 cells of the sweep on ``N_SWEEP``.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

import armctl
from armctl.sampled import (
    SAMPLED_DESIGNS,
    compare_sampled,
    hardware_sweep,
    patient_stability,
    sampled_design,
)

#: Patients of the documented simulations (the Monte Carlo's, seed 0).
N_DOC = 1000
#: Patients of each cell of the documented sweep.
N_SWEEP = 100


@cache
def _p():
    return armctl.ArmParameters.thesis()


@cache
def _designs():
    return {name: sampled_design(_p(), name) for name in SAMPLED_DESIGNS}


def designs() -> str:
    pats = armctl.sample_patients(_p())
    rows = ["| design | states | GM [dB] | PM [deg] | crossover [rad/s] | disk margin [-] "
            "| disk GM [dB] | disk PM [deg] | nominal max abs(eig) | stable patients |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for c in _designs().values():
        m = c.margins()
        s = patient_stability(c, pats)
        rows.append(f"| {c.name} | {len(c.states)} | {m['gain_margin_db']:.3g} | "
                    f"{m['phase_margin_deg']:.3g} | {m['gain_crossover_rad_s']:.3g} | "
                    f"{m['disk_margin']:.3g} | {m['disk_gain_margin_db']:.3g} | "
                    f"{m['disk_phase_margin_deg']:.3g} | {c.spectral_radius():.5f} | "
                    f"{int(s.stable.sum())}/{s.stable.size} "
                    f"(worst {s.spectral_radius.max():.5f}) |")
    c = _designs()["lqg"]
    return ("\n".join(rows) + f"\n\nAll at Ts = {1e3 * c.sample_time:g} ms, delay "
            f"{c.delay} sample, {c.plant.sensors}; {c.plant.actuator}. Stable patients: the "
            f"{len(pats)} ±{100 * armctl.thesis.MONTE_CARLO.dispersion:g} % patients of "
            f"`armctl.sample_patients` (seed 0), each on its own linearization.\n")


def delays() -> str:
    rows = ["| delay [samples] | GM [dB] | PM [deg] | crossover [rad/s] | disk margin [-] |",
            "|---|---|---|---|---|"]
    for d in (0, 1, 2, 4):
        m = sampled_design(_p(), "lqg", delay=d).margins()
        rows.append(f"| {d} | {m['gain_margin_db']:.3g} | {m['phase_margin_deg']:.3g} | "
                    f"{m['gain_crossover_rad_s']:.3g} | {m['disk_margin']:.3g} |")
    return "\n".join(rows) + "\n\nThe LQG re-made for each delay at 1 kHz.\n"


def simulation() -> str:
    cmp = compare_sampled(_p(), armctl.sample_patients(_p(), N_DOC))
    lqg = next(r for r in cmp.rows if r["controller"] == "LQG")
    return (cmp.table() + f"\n\n{N_DOC} patients (seed 0), released from their z0 at "
            f"t = 0, 1 s; {cmp.hardware}. With exact readings the LQG's p99 final error is "
            f"{math.degrees(lqg['p99_final_theta_error_exact_rad']):.2g}°: the encoder, not "
            f"the law, sets the error.\n")


def sweep() -> str:
    s = hardware_sweep(_p(), armctl.sample_patients(_p(), N_SWEEP))
    i, j = s.rates.index(1000.0), s.bits.index(17)
    e, t = np.degrees(s.p99_theta_error), s.sensor_torque_rms
    return (s.table() + f"\n\n{N_SWEEP} patients (seed 0) per cell, the LQG re-made for each. "
            f"At 1 kHz, 12 → 20 bits lowers the p99 final error from {e[i, 0]:.2g}° to "
            f"{e[i, -1]:.2g}° and the sensor torque from {t[i, 0]:.2g} to {t[i, -1]:.2g} N·m "
            f"RMS; with the 17-bit encoder, 250 → 2000 Hz takes the error from "
            f"{e[0, j]:.2g}° to {e[-1, j]:.2g}° and the sensor torque from {t[0, j]:.2g} to "
            f"{t[-1, j]:.2g} N·m: the encoder buys more than the rate.\n")


BLOCKS = {"sampled.designs": designs, "sampled.delays": delays, "sampled.simulation": simulation,
          "sampled.sweep": sweep}
