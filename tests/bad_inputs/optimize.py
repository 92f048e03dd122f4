"""Bad inputs of armctl.optimize and ``armctl optimize``."""

import numpy as np

from armctl import ArmParameters
from armctl.optimize import batch_step_metrics, evaluate_design, optimize_parameters, random_start
from tests.bad_inputs import Bad, BadCli

P = ArmParameters.thesis()

CASES = [
    Bad("optimize-random-start-negative-seed", lambda: random_start(-1), ValueError,
        r"seed.*-1"),
    Bad("optimize-random-start-bad-spread", lambda: random_start(1, spread=1.5), ValueError,
        r"spread.*1\.5"),
    Bad("optimize-random-start-base-not-params", lambda: random_start(1, base={"k1": 1}),
        TypeError, r"base must be ArmParameters"),
    Bad("optimize-callback-not-callable", lambda: optimize_parameters(callback=5), TypeError,
        r"callback must be callable.*5"),
    Bad("optimize-method", lambda: optimize_parameters(method="nelder-mead"), ValueError,
        r"method.*nelder-mead"),
    Bad("optimize-maxiter-float", lambda: optimize_parameters(maxiter=2.5), ValueError,
        r"maxiter.*2\.5"),
    Bad("optimize-z0-zero", lambda: optimize_parameters(z0=0.0), ValueError, r"z0"),
    Bad("optimize-z0-text", lambda: optimize_parameters(z0="far"), ValueError, r"z0.*far"),
    Bad("optimize-bounds-reversed", lambda: optimize_parameters(bounds={"k1": (2.0, 1.0)}),
        ValueError, r"bounds\['k1'\]"),
    Bad("optimize-bounds-unknown", lambda: optimize_parameters(bounds={"mass": (0.5, 0.6)}),
        ValueError, r"unknown parameter.*mass"),
    Bad("optimize-bounds-not-pairs", lambda: optimize_parameters(bounds={"k1": 5.0}),
        ValueError, r"bounds"),
    Bad("optimize-targets-unknown", lambda: optimize_parameters(targets={"rise_time": 0.1}),
        ValueError, r"targets.*rise_time"),
    Bad("optimize-robust-zero", lambda: optimize_parameters(robust=0), ValueError,
        r"robust\['n'\]"),
    Bad("optimize-robust-unknown-key", lambda: optimize_parameters(robust={"patients": 5}),
        ValueError, r"robust.*patients"),
    Bad("optimize-timepts-too-short", lambda: evaluate_design(P, timepts=[0.0, 0.02, 0.05]),
        ValueError, r"timepts"),
    Bad("optimize-batch-not-params", lambda: batch_step_metrics([P, "x"]), TypeError,
        r"params\[1\]"),
    BadCli("cli-optimize-out-missing-dir", ["optimize", "--out", "nodir/o.toml"], 1,
           r"--out.*nodir"),
    BadCli("cli-optimize-requirements-missing-file",
           ["optimize", "--requirements", "nofile.toml"], 1, r"nofile\.toml"),
    BadCli("cli-optimize-negative-seed", ["optimize", "--seed", "-2"], 1, r"--seed.*-2"),
    BadCli("cli-optimize-robust-zero", ["optimize", "--robust", "0"], 1, r"--robust"),
]

_STACKED = {k: [v, v] for k, v in P.to_dict().items()}
CASES += [
    Bad("stepbatch-stacked-unknown", lambda: batch_step_metrics({**_STACKED, "mass": 1.0}),
        ValueError, r"unknown parameter.*mass"),
    Bad("stepbatch-stacked-missing", lambda: batch_step_metrics(
        {k: v for k, v in _STACKED.items() if k != "k4"}), ValueError, r"k4"),
    Bad("stepbatch-stacked-negative", lambda: batch_step_metrics({**_STACKED, "c2": [1.0, -3.0]}),
        ValueError, r"c2.*-3\.0"),
    Bad("stepbatch-stacked-nan", lambda: batch_step_metrics({**_STACKED, "J": [np.nan, 1.0]}),
        ValueError, r"J.*nan"),
    Bad("stepbatch-stacked-2d", lambda: batch_step_metrics({**_STACKED, "L": np.ones((2, 2))}),
        ValueError, r"batch shape"),
    Bad("stepbatch-arm-mismatch", lambda: batch_step_metrics([P], arm="arm6"), ValueError,
        r"arm6.*thesis|thesis.*arm6"),
]
