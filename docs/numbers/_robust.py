"""Robust design example of docs/requirements.md: the expensive part, run by hand.

``python docs/numbers/_robust.py`` (about 1-2 min) tightens the settling-time
requirement until the nominal optimum's yield under ±6 % falls below 90 %,
then optimises the same requirements robustly (scenario approach, 20 seeded
patients) and writes both designs and the scan to ``robust_design.json``
beside this file. The generator ``requirements.py`` (block
``requirements.robust``) re-evaluates the two designs' yields on a fresh
10,000-patient sample with another seed every time the docs are checked.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import armctl
from armctl.patients import sample_patients

HERE = Path(__file__).resolve().parent
OUT = HERE / "robust_design.json"
Z0 = 0.15
SCAN = (0.1, 0.05, 0.03, 0.025, 0.02)     # settling-time bounds tried [s]
SCAN_PATIENTS, SCAN_SEED = 2000, 0
ROBUST = {"n": 20, "dispersion": 0.06, "seed": 0}


def requirements(ts_max: float) -> armctl.RequirementSet:
    return armctl.RequirementSet([armctl.SettlingTime(ts_max, z0=Z0),
                                  armctl.Overshoot(15.0, z0=Z0)],
                                 name=f"settling time < {ts_max:g} s, overshoot < 15 %")


def main() -> None:
    scan = []
    for ts in SCAN:
        reqs = requirements(ts)
        res = armctl.optimize_parameters(requirements=reqs, recheck=False)
        y = armctl.pass_rate(sample_patients(res.params, n=SCAN_PATIENTS, seed=SCAN_SEED), reqs)
        scan.append({"settling_max": ts, "feasible": res.feasible, "nit": res.nit,
                     "objective": res.objective, "yield": y.rate,
                     "params": res.params.to_dict()})
        print(f"ts < {ts:g} s: nominal optimum yield {100 * y.rate:.1f} %")
        if y.rate < 0.9:
            break
    chosen = scan[-1]
    reqs = requirements(chosen["settling_max"])
    t0 = time.perf_counter()
    robust = armctl.optimize_parameters(requirements=reqs, recheck=False, robust=ROBUST)
    print(f"robust optimum: {robust.message} ({time.perf_counter() - t0:.0f} s)")
    doc = {"z0": Z0, "scan_patients": SCAN_PATIENTS, "scan_seed": SCAN_SEED, "scan": scan,
           "requirements": reqs.to_dict(), "robust": ROBUST,
           "nominal": {"params": chosen["params"], "objective": chosen["objective"]},
           "robust_optimum": {"params": robust.params.to_dict(), "objective": robust.objective,
                              "feasible": robust.feasible, "nit": robust.nit,
                              "message": robust.message}}
    OUT.write_text(json.dumps(armctl._io.jsonable(doc), indent=1) + "\n", encoding="utf-8")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
