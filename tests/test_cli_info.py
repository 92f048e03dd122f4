import json

import numpy as np
import pytest

from armctl import ArmParameters, equilibrium, nonlinear_equilibrium
from armctl.cli import main


def _fastest_frequency_hz(p):
    """|λ|max / 2π of det(M λ² + C λ + K) = 0, from the eq. (3.50) matrices directly."""
    import scipy.linalg

    from armctl import damping_matrix, mass_matrix, stiffness_matrix
    M, C, K = mass_matrix(p), damping_matrix(p), stiffness_matrix(p)
    Z, I5 = np.zeros((5, 5)), np.eye(5)
    lam = scipy.linalg.eigvals(np.block([[Z, I5], [-K, -C]]), np.block([[I5, Z], [Z, M]]))
    return np.max(np.abs(lam)) / (2 * np.pi)


def test_info_text(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "k1 = 27516.89068" in out and "[N/m]" in out
    # The fast elbow pole (docs/model.md), against an independent eigen-solve; it is
    # 1050.008 Hz at Table 5.2 (regression value, for the reader).
    f = _fastest_frequency_hz(ArmParameters.thesis())
    assert f == pytest.approx(1050.008, abs=5e-4)
    assert f"{f:9.3f} Hz" in out
    assert "nonlinear" in out and "z0 = 0.15 m" in out


def test_info_json_matches_api(capsys, tmp_path):
    p = ArmParameters.thesis().replace(m3=2.0)
    path = tmp_path / "p.toml"
    p.save(path)
    assert main(["info", "--params", str(path), "--json", "--z0", "0.05"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["parameters"]["m3"] == 2.0
    eq = data["equilibria"][0]
    assert eq["z0"] == 0.05
    np.testing.assert_allclose(list(eq["linear"].values()), equilibrium(p, 0.05), rtol=1e-12)
    np.testing.assert_allclose(list(eq["nonlinear"].values()), nonlinear_equilibrium(p, 0.05),
                               rtol=1e-12)
    assert len(data["poles"]) == 10


def test_info_bad_params_file(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("m1 = 0.0\n")
    assert main(["info", "--params", str(path)]) == 1
    err = capsys.readouterr().err
    assert "bad.toml" in err


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit):
        main(["--version"])
    assert "armctl 0.1.0" in capsys.readouterr().out


def test_info_json_is_strict_with_a_flag_for_undefined_values(capsys, tmp_path):
    # Issue 10 item 8: m1 = 1e300 gave a pole at 0 whose damping ratio is NaN, printed bare.
    path = tmp_path / "heavy.toml"
    ArmParameters.thesis().replace(m1=1e300).save(path)
    assert main(["info", "--params", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out, parse_constant=lambda c: pytest.fail(f"bare {c}"))
    assert data["nonfinite"] == ["damping_ratio[0]"]
    assert data["damping_ratio"][0] is None
    assert data["stable"] is True       # the rounding-level +1e-15 pole is not "unstable"
    assert "RuntimeWarning" not in captured.err


def test_info_flags_an_unstable_arm(capsys, tmp_path):
    path = tmp_path / "u.toml"
    ArmParameters.thesis().replace(k4=50000.0, kt=100.0).save(path)
    assert main(["info", "--params", str(path)]) == 0
    assert "UNSTABLE: pole with real part +48.05 1/s" in capsys.readouterr().out


_HELP_PROBE = """
import contextlib, io, sys
from armctl.cli import COMMANDS, main
for argv in [["--help"]] + [[c, "--help"] for c in COMMANDS]:
    with contextlib.redirect_stdout(io.StringIO()) as out, contextlib.suppress(SystemExit):
        main(argv)
    assert "usage: armctl" in out.getvalue(), argv
print(" ".join(m for m in ("control", "matplotlib", "scipy") if m in sys.modules))
"""


def test_help_parses_before_the_heavy_imports():
    # `armctl --help` and every `armctl CMD --help` answer without importing
    # python-control, matplotlib or scipy (their import is what took seconds);
    # the time itself is measured by benchmarks/bench_cli.py.
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _HELP_PROBE], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip() == ""


@pytest.mark.parametrize("command", ["info", "track", "montecarlo", "step", "optimize",
                                     "sensitivity", "report", "controllers"])
def test_help_has_no_restructured_text(command, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    out = capsys.readouterr().out
    assert "``" not in out and ":func:" not in out and ":data:" not in out


def test_every_option_has_help():
    import argparse

    from armctl.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        for action in parser._actions:
            assert action.help, (name, action.option_strings)


def test_report_help_lists_every_section(capsys):
    from armctl.report.sections import REGISTRY

    with pytest.raises(SystemExit):
        main(["report", "--help"])
    out = capsys.readouterr().out
    for s in REGISTRY:
        if s.compute is not None:
            assert f"  {s.name} " in out and s.title in out


@pytest.mark.parametrize("argv, match", [
    (["track", "--plot", "fig.xyz"], "unknown figure format '.xyz'"),
    (["track", "--plot", "no-such-dir/fig.png"], "does not exist"),
    (["controllers", "--plot", "fig"], "no suffix"),
    (["track", "--save", "signals.txt"], "unknown suffix '.txt'; give a file name ending "
                                         "in .csv or .npz"),
    (["controllers", "--save", "cmp.npz"], "ending in .json"),
    (["montecarlo", "--out", "run.csv"], "ending in .npz"),
    (["optimize", "--out", "best.json"], "ending in .toml"),
    (["sensitivity", "--out", "s.txt"], "ending in .json"),
    (["montecarlo", "--out", "no-such-dir/run.npz"], "does not exist"),
])
def test_every_output_path_is_checked_before_the_run(argv, match, monkeypatch, tmp_path,
                                                     capsys):
    import armctl.cli.sensitivity
    import armctl.comparison
    import armctl.montecarlo
    import armctl.optimize
    import armctl.tracking

    def never(*a, **k):
        raise AssertionError(f"the run started before {argv[1]} was checked")

    monkeypatch.chdir(tmp_path)
    for module, name in ((armctl.tracking, "track"), (armctl.comparison, "compare_controllers"),
                         (armctl.montecarlo, "monte_carlo"),
                         (armctl.optimize, "optimize_parameters"),
                         (armctl.cli.sensitivity, "sensitivity")):
        monkeypatch.setattr(module, name, never)
    assert main(argv) == 1
    err = capsys.readouterr().err
    assert argv[1] in err and match in err


def test_track_controller_runs_on_the_nonlinear_arm(monkeypatch, capsys):
    import armctl.tracking

    seen = {}

    def fake(p, **kw):
        seen.update(kw)
        raise RuntimeError("stop here")

    monkeypatch.setattr(armctl.tracking, "track", fake)
    assert main(["track", "--controller", "lqi"]) == 1
    assert seen["model"] == "nonlinear" and seen["controller"] == "lqi"


def test_every_command_takes_arm(capsys):
    import argparse

    from armctl.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        arm = next(a for a in parser._actions if "--arm" in a.option_strings)
        assert arm.default == "thesis" and tuple(arm.choices) == ("thesis", "arm6"), name


def test_info_on_arm6(capsys):
    # The six-DOF arm: its DOFs and parameters, and the linear model's poles equal the
    # eigenvalues of [[0, I], [−M⁻¹K, −M⁻¹C]] written out here.
    import armctl
    from armctl.model import damping_matrix, mass_matrix, stiffness_matrix

    assert main(["info", "--arm", "arm6", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    p6 = armctl.arm_model("arm6").defaults()
    assert data["arm"] == "arm6"
    assert data["parameters"]["k6"] == pytest.approx(23469.70462, rel=1e-9)
    assert list(data["equilibria"][0]["linear"]) == ["z1", "z2", "z3", "y1", "theta", "yf"]
    M, C, K = mass_matrix(p6), damping_matrix(p6), stiffness_matrix(p6)
    A = np.block([[np.zeros((6, 6)), np.eye(6)],
                  [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    ours = np.array([complex(*z) for z in data["poles"]])
    np.testing.assert_allclose(np.sort_complex(ours), np.sort_complex(np.linalg.eigvals(A)),
                               rtol=1e-9)


def test_params_file_must_be_of_the_arm_model(tmp_path, capsys):
    import armctl

    f6 = tmp_path / "a6.toml"
    armctl.arm_model("arm6").defaults().replace(k6=20000.0).save(f6)
    assert main(["info", "--params", str(f6), "--json"]) == 1
    err = capsys.readouterr().err
    assert f"--params {f6}: parameters of the 'arm6' arm model, not of --arm thesis; " \
           "give --arm arm6" in err
    assert main(["info", "--arm", "arm6", "--params", str(f6), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parameters"]["k6"] == 20000.0
