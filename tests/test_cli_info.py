import json

import numpy as np
import pytest

from armctl import ArmParameters, equilibrium, nonlinear_equilibrium
from armctl.cli import main


def test_info_text(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "k1 = 27516.89068" in out and "[N/m]" in out
    assert "1050.008 Hz" in out  # the fast elbow pole, see docs/model.md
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
