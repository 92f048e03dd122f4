"""Bad inputs of armctl.requirements and armctl.testing."""

from armctl import ArmParameters, check
from armctl.requirements import (
    FinalError,
    Overshoot,
    PeakTorque,
    RequirementSet,
    SettlingTime,
    clopper_pearson,
    pass_rate,
)
from armctl.sensitivity import sensitivity
from armctl.testing import assert_yield
from tests.bad_inputs import Bad, BadCli


def _sens_small():
    return sensitivity(n=16, outputs=("equilibrium",))


def _toml(tmp, text):
    path = tmp / "req.toml"
    path.write_text(text)
    return RequirementSet.load(path)


CASES = [
    # a name is checked once, in RequirementSet(): what save() writes, load() reads
    Bad("req-name-control-character",
        lambda: RequirementSet([Overshoot(15.0)], name="a\x7fb"), ValueError,
        r"name must be printable text, got 'a\\x7fb'"),
    Bad("req-name-lone-surrogate",
        lambda: RequirementSet([Overshoot(15.0)], name="a\ud800"), ValueError,
        r"name must be printable text.*surrogate '\\ud800'"),
    Bad("req-toml-name-control-character",
        lambda tmp: _toml(tmp, 'name = "a\\u007fb"\n[[requirements]]\ntype = "Overshoot"\n'
                               'max = 15.0\n'),
        ValueError, r"req\.toml.*name must be printable text", needs_tmp=True),
    Bad("req-toml-bound-string",
        lambda tmp: _toml(tmp, '[[requirements]]\ntype = "Overshoot"\nmax = "15"\n'),
        ValueError, r"req\.toml': requirements\[0\]: Overshoot: max must be a finite "
                    r"number >= 0 \[%\], got '15'", needs_tmp=True),
    Bad("req-thesis-names-neither-set", lambda: check(ArmParameters.thesis(), "thesis"),
        ValueError, r"'thesis' is neither a built-in set \('thesis-design': eq\. \(3\.54\) "
                    r"\+ 60 N·m; 'thesis-mc': the thesis's Monte Carlo claims\)"),
    BadCli("cli-montecarlo-requirements-thesis",
           ["montecarlo", "--patients", "2", "--requirements", "thesis"], 1,
           r"--requirements: requirements: 'thesis' is neither a built-in set"),
    BadCli("cli-optimize-requirements-thesis",
           ["optimize", "--maxiter", "1", "--requirements", "thesis"], 1,
           r"--requirements: requirements: 'thesis' is neither a built-in set"),
    Bad("req-unknown-dof", lambda: SettlingTime(0.1, dofs=("z1", "elbow")), ValueError,
        r"unknown DOF.*elbow"),
    Bad("req-final-error-unknown-dof", lambda: FinalError("phi", 1e-3), ValueError,
        r"dof.*phi"),
    Bad("req-negative-settling", lambda: SettlingTime(-0.1), ValueError, r"max.*-0\.1"),
    Bad("req-negative-overshoot", lambda: Overshoot(-5.0), ValueError, r"Overshoot: max.*-5"),
    Bad("req-negative-torque", lambda: PeakTorque(-60.0), ValueError, r"PeakTorque: max"),
    Bad("req-nan-bound", lambda: Overshoot(float("nan")), ValueError, r"max.*nan"),
    Bad("req-empty-dofs", lambda: Overshoot(15.0, dofs=()), ValueError, r"dofs"),
    Bad("req-bad-definition", lambda: SettlingTime(0.1, definition="simulink"), ValueError,
        r"definition.*simulink"),
    Bad("req-bad-scenario", lambda: SettlingTime(0.1, scenario="walk"), ValueError,
        r"scenario.*walk"),
    Bad("req-bad-threshold", lambda: SettlingTime(0.1, threshold=2.0), ValueError,
        r"threshold"),
    Bad("req-zero-z0", lambda: Overshoot(15.0, z0=0.0), ValueError, r"z0"),
    Bad("req-empty-set", lambda: RequirementSet([]), ValueError, r"empty"),
    Bad("req-set-of-floats", lambda: RequirementSet([0.1, 15.0]), TypeError,
        r"requirements\[0\]"),
    Bad("req-toml-unknown-key", lambda tmp: _toml(tmp, '[[requirements]]\ntype = "Overshoot"\n'
                                                  'max = 5.0\nmaximum = 3.0\n'),
        ValueError, r"req\.toml.*maximum", needs_tmp=True),
    Bad("req-toml-unknown-top-key", lambda tmp: _toml(tmp, 'limit = 1\n[[requirements]]\n'
                                                      'type = "Overshoot"\nmax = 5.0\n'),
        ValueError, r"req\.toml.*limit", needs_tmp=True),
    Bad("req-toml-unknown-type", lambda tmp: _toml(tmp, '[[requirements]]\ntype = "RiseTime"\n'
                                                   'max = 5.0\n'),
        ValueError, r"req\.toml.*RiseTime", needs_tmp=True),
    Bad("req-toml-negative", lambda tmp: _toml(tmp, '[[requirements]]\ntype = "SettlingTime"\n'
                                               'max = -1.0\n'),
        ValueError, r"req\.toml.*max", needs_tmp=True),
    Bad("req-toml-empty", lambda tmp: _toml(tmp, 'name = "x"\n'), ValueError,
        r"req\.toml.*at least one", needs_tmp=True),
    Bad("req-toml-not-toml", lambda tmp: _toml(tmp, '[[requirements\n'), ValueError,
        r"req\.toml.*not valid TOML", needs_tmp=True),
    Bad("req-toml-missing-file", lambda tmp: RequirementSet.load(tmp / "none.toml"),
        ValueError, r"none\.toml", needs_tmp=True),
    Bad("req-check-wrong-object", lambda: check({"k1": 1.0}), TypeError, r"dict"),
    Bad("req-pass-rate-not-mc", lambda: pass_rate(ArmParameters.thesis()), TypeError,
        r"pass_rate.*ArmParameters"),
    Bad("req-clopper-pearson-k-above-n", lambda: clopper_pearson(5, 3), ValueError,
        r"k=5, n=3"),
    Bad("req-assert-yield-at-least", lambda: assert_yield(None, at_least=1.5), ValueError,
        r"at_least.*1\.5"),
    Bad("sens-top-negative", lambda: _sens_small().top(-1), ValueError,
        r"k must be an integer >= 1, got -1"),
    Bad("sens-dispersion-string", lambda: sensitivity(n=16, dispersion="0.06"), ValueError,
        r"dispersion must be a real number, got '0.06'"),
    Bad("sens-n-too-small", lambda: sensitivity(n=8), ValueError, r"n must be >= 16.*sobol"),
    Bad("sens-n-not-power-of-two", lambda: sensitivity(n=100), ValueError,
        r"n must be a power of 2.*100"),
    Bad("sens-morris-n-too-small", lambda: sensitivity(method="morris", n=2), ValueError,
        r"n must be >= 4.*morris"),
    Bad("sens-unknown-output", lambda: sensitivity(outputs=("torque",)), ValueError,
        r"unknown output.*torque"),
    Bad("sens-unknown-method", lambda: sensitivity(method="fast"), ValueError,
        r"method.*fast"),
    Bad("sens-bad-dispersion", lambda: sensitivity(dispersion=1.5), ValueError,
        r"dispersion.*1\.5"),
    Bad("sens-params-not-params", lambda: sensitivity({"k1": 1.0}), TypeError,
        r"p must be ArmParameters"),
    BadCli("cli-sensitivity-n-too-small", ["sensitivity", "--n", "4"], 1, r"n must be >= 16"),
    BadCli("cli-sensitivity-out-missing-dir", ["sensitivity", "--out", "nodir/s.json"], 1,
           r"--out.*nodir"),
    BadCli("cli-montecarlo-requirements-missing", ["montecarlo", "--patients", "4",
                                                   "--requirements", "nofile.toml"], 1,
           r"--requirements.*nofile\.toml"),
    BadCli("cli-montecarlo-requirements-unknown-key",
           lambda tmp: (tmp.joinpath("r.toml").write_text(
               '[[requirements]]\ntype = "PeakTorque"\nlimit = 60.0\n'),
               ["montecarlo", "--patients", "4", "--requirements", str(tmp / "r.toml")])[1],
           1, r"r\.toml.*limit"),
]
