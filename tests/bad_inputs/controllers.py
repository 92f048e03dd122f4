"""Bad inputs of the controller designs and the closed loops (armctl.controllers, closedloop)."""

from __future__ import annotations

import numpy as np

from armctl import ArmParameters
from armctl.closedloop import SensorNoise, closed_loop, simulate_closed_loop_batch
from armctl.closedloop import check_closed_loop_options as closedloop_options
from armctl.controllers import (
    lqg_controller,
    lqr_controller,
    make_controller,
    pid_controller,
    sliding_mode_controller,
)

from . import Bad

P = ArmParameters.thesis()


def _lqr():
    return lqr_controller(P, integral=False)


CASES = [
    # errors of scipy/python-control, lenient coercions: named and refused
    Bad("controllers-lqg-noise-singular", lambda: lqg_controller(P, noise={"theta": 1e6}),
        ValueError, r"noise, disturbance: the Kalman filter design failed for the standard "
                    r"deviations \{'theta': 1000000\.0, 'y1': 1e-05\}"),
    Bad("controllers-lqg-noise-typo", lambda: lqg_controller(P, noise={"Theta": 1e-3,
                                                                       "y_1": 5.0}),
        ValueError, r"noise: unknown signal 'Theta'"),
    Bad("controllers-Q-complex", lambda: lqr_controller(P, Q=np.eye(11) * (1 + 1j)),
        ValueError, r"Q must be a real 11×11 matrix, got complex entries"),
    Bad("controllers-integral-string", lambda: lqr_controller(P, integral="no"), ValueError,
        r"integral must be True or False, got 'no'"),
    Bad("controllers-limit-conflict", lambda: closedloop_options(
        P, lqr_controller(P, torque_limit=0.5), None, "nonlinear", 30.0), ValueError,
        r"torque_limit=30 N·m differs from the controller's own limit ±0.5 N·m"),
    Bad("controllers-sensornoise-tiny-sample-time", lambda: SensorNoise(
        {"theta": 1e-5}, sample_time=1e-300).signal(np.linspace(0.0, 1.0, 11)), ValueError,
        r"noise sample_time=1e-300 s is too short for 1 s of timepts"),
    Bad("controllers-unknown-name", lambda: make_controller(P, "mpc"), ValueError,
        r"controller.*'mpc'"),
    Bad("controllers-Q-not-square", lambda: lqr_controller(P, np.ones((10, 9)), integral=False),
        ValueError, r"Q must be a square 10×10"),
    Bad("controllers-Q-wrong-size-lqi", lambda: lqr_controller(P, np.eye(10), integral=True),
        ValueError, r"Q must be a square 11×11"),
    Bad("controllers-R-negative", lambda: lqr_controller(P, R=[[-1.0]], integral=False),
        ValueError, r"R must be positive definite"),
    Bad("controllers-Q-indefinite", lambda: lqr_controller(P, -np.eye(10), integral=False),
        ValueError, r"Q must be positive semidefinite"),
    Bad("controllers-noise-negative-std", lambda: lqg_controller(P, noise={"theta": -1e-5}),
        ValueError, r"noise\['theta'\]"),
    Bad("controllers-sensornoise-negative-std", lambda: SensorNoise(std={"theta": -1.0}),
        ValueError, r"noise\['theta'\]"),
    Bad("controllers-sensornoise-unknown-signal", lambda: SensorNoise(std={"elbow": 1.0}),
        ValueError, r"noise: unknown signal 'elbow'"),
    Bad("controllers-pid-unstable", lambda: pid_controller(P, kp=1.0, ki=1e9, kd=1e-3),
        ValueError, r"kp, ki, kd: the PID closed loop is unstable"),
    Bad("controllers-pid-negative-gain", lambda: pid_controller(P, kp=-1.0, ki=1.0, kd=1.0),
        ValueError, r"kp must be a positive"),
    Bad("controllers-smc-zero-layer", lambda: sliding_mode_controller(P, boundary_layer=0.0),
        ValueError, r"boundary_layer"),
    Bad("controllers-torque-limit", lambda: lqr_controller(P, torque_limit=-5.0),
        ValueError, r"torque_limit"),
    Bad("controllers-lqg-no-theta", lambda: lqg_controller(P, measured=("y1",)),
        ValueError, r"measured must include 'theta'"),
    Bad("controllers-bryson-unknown", lambda: lqr_controller(P, allowed={"elbow": 1.0}),
        ValueError, r"allowed: unknown names \['elbow'\]"),
    Bad("closedloop-not-a-controller", lambda: closed_loop(P, "lqr"), ValueError,
        r"controller must be a Controller"),
    Bad("closedloop-feedforward", lambda: closed_loop(P, _lqr(), feedforward="optimal"),
        ValueError, r"feedforward must be one of"),
    Bad("closedloop-noise-type", lambda: closed_loop(P, _lqr(), noise=0.1), ValueError,
        r"noise must be None, a SensorNoise or a dict"),
    Bad("closedloop-batch-noise-sample-time",
        lambda: simulate_closed_loop_batch(P, _lqr(), [P], np.zeros((1, 5)),
                                           np.linspace(0, 0.01, 11),
                                           noise=SensorNoise({"theta": 1e-5}, sample_time=3e-3)),
        ValueError, r"noise sample_time"),
]

from armctl.comparison import compare_controllers  # noqa: E402
from armctl.montecarlo import monte_carlo  # noqa: E402

from . import BadCli  # noqa: E402

CASES += [
    Bad("comparison-unknown-controller", lambda: compare_controllers(P, ["mpc"], n=2),
        ValueError, r"controllers: unknown controller 'mpc'"),
    Bad("comparison-bad-n", lambda: compare_controllers(P, ["lqr"], n=0), ValueError, r"\bn\b"),
    Bad("montecarlo-noise-without-controller",
        lambda: monte_carlo(P, n=2, noise={"theta": 1e-5}), ValueError,
        r"noise is sensor noise of a closed loop: pass controller="),
    Bad("montecarlo-controller-linear-model",
        lambda: monte_carlo(P, n=2, model="linear", controller="lqr"), ValueError,
        r"controller= needs model='nonlinear'"),
    Bad("montecarlo-unknown-controller", lambda: monte_carlo(P, n=2, controller="mpc"),
        ValueError, r"controller must be one of"),
    BadCli("cli-controllers-unknown", ["controllers", "--controllers", "lqr,mpc"], 1,
           r"--controllers must be a comma-separated list"),
    BadCli("cli-controllers-bad-save", ["controllers", "--patients", "2", "--save",
                                        "/nonexistent-dir/x.json"], 1, r"--save"),
]

from armctl.tracking import track  # noqa: E402

CASES += [
    Bad("track-controller-linear-model", lambda: track(P, model="linear", controller="lqr"),
        ValueError, r"controller= needs model='nonlinear'"),
    Bad("track-controller-initial", lambda: track(P, model="nonlinear", controller="pid",
                                                  initial=[0.0] * 5),
        ValueError, r"initial: with a controller"),
    BadCli("cli-track-controller-linear", ["track", "--controller", "lqr", "--model", "linear"],
           1, r"--controller lqr needs the nonlinear arm"),
    BadCli("cli-track-controller-unknown", ["track", "--controller", "mpc"], 2,
           r"--controller"),
]
