"""Tests of armctl.sensitivity: Sobol indices against analytic and finite-difference values."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

from armctl import ArmParameters, equilibrium
from armctl.cli import main
from armctl.model import DOFS
from armctl.patients import SCALED_PARAMETERS
from armctl.sensitivity import ishigami, ishigami_indices, sensitivity

BACKENDS = ["numpy"] + (["salib"] if importlib.util.find_spec("SALib") else [])


def _ishigami_on_cube(U):
    return {"ishigami": (ishigami(-np.pi + 2 * np.pi * np.asarray(U)), "-")}


_ishigami_on_cube.dimension = 3


@pytest.mark.parametrize("backend", BACKENDS)
def test_sobol_on_ishigami_against_analytic_indices(backend):
    # Ishigami (a = 7, b = 0.1): S1 = (0.3139, 0.4424, 0), ST = (0.5576, 0.4424, 0.2437)
    r = sensitivity(function=_ishigami_on_cube, n=4096, backend=backend, seed=1)
    s1, st = ishigami_indices()
    d = r.indices["ishigami"]
    np.testing.assert_allclose(s1, [0.3139, 0.4424, 0.0], atol=1e-4)   # the closed form
    np.testing.assert_allclose(d["S1"], s1, atol=0.03)
    np.testing.assert_allclose(d["ST"], st, atol=0.03)
    # and the intervals cover the truth (within twice their half-width)
    assert np.all(np.abs(d["S1"] - s1) <= 2 * d["S1_conf"] + 1e-3)
    assert np.all(np.abs(d["ST"] - st) <= 2 * d["ST_conf"] + 1e-3)
    assert r.converged and r.evaluations == 4096 * 5


def test_static_equilibrium_indices_are_shares_of_squared_scaled_derivatives():
    # Nearly linear over ±6 %: S1_i ≈ (∂q/∂ln x_i)² / Σ_j (∂q/∂ln x_j)² (every factor has the
    # same variance), derivatives by central differences of armctl.equilibrium here.
    p = ArmParameters.thesis()
    base = p.to_dict()
    h = 1e-4
    grad = np.empty((len(SCALED_PARAMETERS), 5))
    for j, name in enumerate(SCALED_PARAMETERS):
        up = ArmParameters.from_dict({**base, name: base[name] * (1 + h)})
        dn = ArmParameters.from_dict({**base, name: base[name] * (1 - h)})
        grad[j] = (equilibrium(up) - equilibrium(dn)) / (2 * h)
    shares = grad**2 / np.sum(grad**2, axis=0)
    r = sensitivity(p, outputs="equilibrium", n=1024, seed=2)
    for i, dof in enumerate(DOFS):
        s1 = r.indices[f"equilibrium {dof}"]["S1"]
        np.testing.assert_allclose(s1, shares[:, i], atol=0.05)
        top = int(np.argmax(shares[:, i]))
        assert r.ranked(f"equilibrium {dof}")[0][0] == SCALED_PARAMETERS[top]
        # additive model: first-order and total indices nearly equal, S1 sums to ~1
        assert abs(np.sum(s1) - 1.0) < 0.1


def test_step_metrics_result_shape_convergence_and_outputs():
    r = sensitivity(outputs=("step",), n=64, seed=0)
    assert r.evaluations == 64 * 20
    names = [f"settling time {d}" for d in DOFS] + [f"overshoot {d}" for d in DOFS]
    assert list(r.outputs) == names
    assert r.units["overshoot z1"] == "%" and r.units["settling time z1"] == "s"
    for o in r.indices:
        assert r.indices[o]["ST"].shape == (18,)
    # the convergence check is reported either way
    assert isinstance(r.converged, bool)
    assert r.converged == (not r.disagreements)
    doc = json.loads(r.to_json())
    assert doc["method"] == "sobol" and len(doc["parameters"]) == 18
    text = str(r)
    assert "ST" in text and "± S1" in text and r._repr_html_().startswith("<table>")


def test_morris_ranks_the_equilibrium_like_sobol():
    pytest.importorskip("SALib")
    m = sensitivity(outputs="equilibrium", method="morris", n=20)
    s = sensitivity(outputs="equilibrium", n=256)
    for dof in ("z1", "theta"):
        assert m.ranked(f"equilibrium {dof}")[0][0] == s.ranked(f"equilibrium {dof}")[0][0]
    assert m.converged is None


def test_plot_is_a_ranked_bar_chart():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    r = sensitivity(outputs="equilibrium", n=32)
    axes = r.plot(k=4)
    assert len(axes) >= 5
    labels = [t.get_text() for t in axes[4].get_yticklabels()]
    assert labels == [name for name, *_ in r.ranked("equilibrium theta", 4)]
    plt.close("all")


def test_cli_sensitivity(capsys, tmp_path):
    assert main(["sensitivity", "--outputs", "equilibrium", "--n", "32",
                 "--out", str(tmp_path / "s.json")]) == 0
    text = capsys.readouterr().out
    assert "equilibrium theta" in text and "N = 32" in text
    assert json.loads((tmp_path / "s.json").read_text())["n"] == 32


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_result_including_intervals(backend):
    # SALib ignores seed=0 for its bootstrap; armctl must still be reproducible with it
    a = sensitivity(outputs="equilibrium", n=32, seed=0, backend=backend)
    b = sensitivity(outputs="equilibrium", n=32, seed=0, backend=backend)
    for o in a.indices:
        for k in ("S1", "S1_conf", "ST", "ST_conf"):
            np.testing.assert_array_equal(a.indices[o][k], b.indices[o][k])
