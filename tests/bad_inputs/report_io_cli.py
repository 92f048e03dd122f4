"""Bad inputs of the report, the file layer (armctl._io) and the shared CLI (report's area)."""

from __future__ import annotations

import math

from tests.bad_inputs import Bad, BadCli


def _thesis():
    from armctl import ArmParameters

    return ArmParameters.thesis()


def _build(**kw):
    from armctl.report import build_report

    return build_report(**kw)


def _refs():
    from armctl import reference_trajectories

    return reference_trajectories(_thesis(), z0=0.15)


def _torque():
    import numpy as np

    from armctl import feedforward_torque

    return feedforward_torque(_thesis(), _refs(), np.linspace(0.0, 1.0, 11))


def _write(tmp, name, data: bytes):
    path = tmp / name
    path.write_bytes(data)
    return str(path)


def _foreign_dir(tmp):
    d = tmp / "mine"
    d.mkdir()
    (d / "thesis.tex").write_text("keep me")
    return d


CASES = [
    # -- build_report arguments ------------------------------------------------
    Bad("report-patients-0", lambda t: _build(out=t / "r", patients=0), ValueError,
        r"patients must be an integer >= 1, got 0", needs_tmp=True),
    Bad("report-patients-float", lambda t: _build(out=t / "r", patients=2.5), ValueError,
        r"patients .* got 2\.5", needs_tmp=True),
    Bad("report-patients-bool", lambda t: _build(out=t / "r", patients=True), ValueError,
        r"patients .* got True", needs_tmp=True),
    Bad("report-seed-negative", lambda t: _build(out=t / "r", seed=-1), ValueError,
        r"seed must be an integer >= 0, got -1", needs_tmp=True),
    Bad("report-section-bogus", lambda t: _build(out=t / "r", sections=["bogus"]), ValueError,
        r"unknown section 'bogus'", needs_tmp=True),
    Bad("report-section-summary", lambda t: _build(out=t / "r", sections=["summary"]),
        ValueError, r"unknown section 'summary'", needs_tmp=True),
    Bad("report-z0-nan", lambda t: _build(out=t / "r", z0=[math.nan]), ValueError,
        r"z0 must be finite", needs_tmp=True),
    Bad("report-z0-empty", lambda t: _build(out=t / "r", z0=[]), ValueError,
        r"z0 must hold at least one excitation \[m\], got \(\)", needs_tmp=True),
    Bad("report-z0-text", lambda t: _build(out=t / "r", z0=["big"]), ValueError,
        r"z0 must be an array of finite numbers \[m\], got \['big'\]", needs_tmp=True),
    Bad("report-z0-nominal-inf", lambda t: _build(out=t / "r", z0_nominal=math.inf),
        ValueError, r"z0_nominal must be a finite number \[m\], got inf", needs_tmp=True),
    Bad("report-knots-decreasing", lambda t: _build(out=t / "r", knots=[0.0, 0.65, 0.35]),
        ValueError, r"knots must be at least two increasing", needs_tmp=True),
    Bad("report-knots-one", lambda t: _build(out=t / "r", knots=[1.0]), ValueError,
        r"knots must be at least two increasing .*\(1\.0,\)", needs_tmp=True),
    Bad("report-p-not-parameters", lambda t: _build(p={"k1": 1.0}, out=t / "r"), TypeError,
        r"p must be ArmParameters, got dict", needs_tmp=True),
    Bad("report-out-missing-parent", lambda t: _build(out=t / "nodir" / "rep"),
        FileNotFoundError, r"out '.*nodir/rep': directory '.*nodir' does not exist",
        needs_tmp=True),
    Bad("report-out-is-a-file", lambda t: _build(out=_write(t, "f.txt", b"x")),
        NotADirectoryError, r"f\.txt' exists and is not a directory", needs_tmp=True),
    Bad("report-out-foreign-directory", lambda t: _build(out=_foreign_dir(t)), ValueError,
        r"out='.*mine' holds files armctl did not write", needs_tmp=True),
    Bad("report-out-empty", lambda: _build(out=""), ValueError, r"out: empty path ''"),
    Bad("report-out-none", lambda: _build(out=None), TypeError,
        r"out must be a path .*NoneType"),
    Bad("report-section-lookup", lambda: __import__("armctl.report", fromlist=["x"])
        .section("bode"), ValueError, r"unknown section 'bode'"),
    Bad("report-flag-status", lambda: __import__("armctl.report", fromlist=["x"])
        .flag("wobbly", "m"), ValueError, r"status must be one of .* got 'wobbly'"),
    # -- files (armctl._io through the public saves) -----------------------------
    Bad("save-empty-path", lambda: _thesis().save(""), ValueError,
        r"'\.' \(an empty path means '\.'\) names a directory"),
    Bad("save-into-missing-directory", lambda t: _thesis().save(t / "nodir" / "p.toml"),
        FileNotFoundError, r"p\.toml': directory '.*nodir' does not exist", needs_tmp=True),
    Bad("save-onto-a-directory", lambda t: _thesis().save(t), IsADirectoryError,
        r"is a directory; give a file name", needs_tmp=True),
    Bad("save-below-a-file", lambda t: _thesis().save(_write(t, "f", b"x") + "/p.toml"),
        NotADirectoryError, r"'.*/f' is not a directory", needs_tmp=True),
    Bad("save-nul-in-path", lambda: _thesis().save("a\x00b.toml"), ValueError,
        r"contains a NUL character"),
    Bad("check-output-path-not-a-path", lambda: __import__("armctl._io", fromlist=["x"])
        .check_output_path(3.5, "--out"), TypeError, r"--out must be a path .*float 3\.5"),
    # -- plots of the result objects ---------------------------------------------
    Bad("references-plot-unknown-dof", lambda: _refs().plot(dofs=["q7"]), ValueError,
        r"dofs: unknown degree of freedom 'q7'"),
    Bad("references-plot-unknown-keyword", lambda: _refs().plot(colour="r"), TypeError,
        r"ReferenceTrajectories\.plot\(\) got an unknown keyword.*colour"),
    Bad("references-plot-axes-count", lambda: _refs().plot(axes=[None, None]), ValueError,
        r"axes: 2 axes for 5 dofs"),
    Bad("torque-plot-unknown-keyword", lambda: _torque().plot(foo=1), TypeError,
        r"FeedforwardTorque\.plot\(\) got an unknown keyword.*foo"),
    # -- the command line ----------------------------------------------------------
    BadCli("cli-report-sections-bogus", ["report", "--sections", "bogus"], 1,
           r"unknown section 'bogus'"),
    BadCli("cli-report-out-missing-dir", ["report", "--out", "nodir-xyz/rep"], 1,
           r"--out 'nodir-xyz/rep': directory 'nodir-xyz' does not exist"),
    BadCli("cli-report-out-is-a-file", lambda t: ["report", "--out", _write(t, "f", b"x")], 1,
           r"--out '.*/f' exists and is not a directory"),
    BadCli("cli-report-out-empty", ["report", "--out", ""], 1, r"--out: empty path"),
    BadCli("cli-report-patients-0", lambda t: ["report", "--out", str(t / "r"),
                                               "--patients", "0"], 1,
           r"patients must be an integer >= 1, got 0"),
    BadCli("cli-report-patients-text", ["report", "--patients", "many"], 2,
           r"argument --patients: invalid int value: 'many'"),
    BadCli("cli-report-seed-negative", lambda t: ["report", "--out", str(t / "r"),
                                                  "--seed", "-1"], 1,
           r"seed must be an integer >= 0, got -1"),
    BadCli("cli-report-params-binary",
           lambda t: ["report", "--out", str(t / "r"), "--params",
                      _write(t, "arm.bin", bytes(range(256)))], 1,
           r"--params .*arm\.bin: not a UTF-8"),
    BadCli("cli-report-params-utf16",
           lambda t: ["report", "--out", str(t / "r"), "--params",
                      _write(t, "arm16.toml", "k1 = 1.0\n".encode("utf-16"))], 1,
           r"--params .*arm16\.toml: not a UTF-8"),
    BadCli("cli-report-params-empty", lambda t: ["report", "--out", str(t / "r"),
                                                 "--params", ""], 1,
           r"--params: empty path ''"),
    BadCli("cli-report-params-missing", lambda t: ["report", "--out", str(t / "r"),
                                                   "--params", str(t / "nope.toml")], 1,
           r"--params .*nope\.toml: No such file"),
    BadCli("cli-report-params-directory", lambda t: ["report", "--out", str(t / "r"),
                                                     "--params", str(t)], 1,
           r"--params .*: is a directory, not a TOML file"),
    BadCli("cli-unknown-command", ["frobnicate"], 2, r"invalid choice: 'frobnicate'"),
]
