"""armctl.thesis against the thesis text itself.

The values in armctl/thesis.py are checked against the text of the thesis
(``seed/000_defd05842756b621.txt``, extracted from the PDF) when it is
available (``ARMCTL_THESIS_TEXT``, or ../shared/seed/ beside the repository); the consistency
checks below run everywhere.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

import pytest

from armctl import thesis
from armctl.params import DESIGN_PARAMETERS

# The text of the thesis: named by the environment, or in the shared/ folder that
# sits beside the repository (on the developers' machines and in CI).
_CANDIDATES = [os.environ.get("ARMCTL_THESIS_TEXT", ""),
               str(Path(__file__).resolve().parents[2] / "shared" / "seed"
                   / "000_defd05842756b621.txt"),
               "/work/shared/seed/000_defd05842756b621.txt"]


@pytest.fixture(scope="module")
def thesis_text():
    for c in _CANDIDATES:
        if c and Path(c).is_file():
            return Path(c).read_text(encoding="utf-8")
    pytest.skip("the thesis text is not available (set ARMCTL_THESIS_TEXT)")


def test_table_5_2_matches_the_printed_table(thesis_text):
    # Table (5.2): rows "No.  <symbol>  <value>  <unit>", symbols k_1 .. m_3.
    section = thesis_text[thesis_text.index("Table(5.2)"):]
    for name in DESIGN_PARAMETERS:
        symbol = f"{name[0]}_{name[1:]}"
        m = re.search(rf"\d+\t{re.escape(symbol)}\t([0-9.]+)\t", section)
        assert m, name
        assert thesis.TABLE_5_2[name] == float(m.group(1)), name


def test_table_5_3_matches_the_printed_table(thesis_text):
    section = thesis_text[thesis_text.index("Table (5.3) System response characteristics"):]
    rows = {"z1": "Hand displacement", "z2": "Forearm displacement",
            "z3": "Elbow displacement", "y1": "Vertical elbow displacement",
            "theta": "elbow angle"}
    for dof, label in rows.items():
        m = re.search(rf"\d\t{label}\t" + r"\t".join([r"([0-9.]+)"] * 6), section)
        assert m, dof
        values = [float(v) for v in m.groups()]
        for k, z0 in enumerate(thesis.TABLE_5_3_Z0):
            assert thesis.TABLE_5_3[z0][dof] == (values[2 * k], values[2 * k + 1]), (dof, z0)


def test_symbol_list_constants(thesis_text):
    assert re.search(r"J\tRotational inertia of the elbow joint system\t0\.0149", thesis_text)
    assert re.search(r"L\tUpper arm length\t0\.29 m", thesis_text)
    assert re.search(r"L_g\tDistance from the elbow to the upper arm\t0\.44 L", thesis_text)
    assert re.search(r"Nominal position of the upper arm\t10 deg", thesis_text)
    c = thesis.SYMBOL_CONSTANTS
    assert (c["J"], c["L"]) == (0.0149, 0.29)
    assert c["Lg"] == pytest.approx(0.44 * 0.29, rel=1e-15)
    assert c["theta_nom"] == pytest.approx(math.pi / 18, rel=1e-15)


def test_requirements_knots_rates_limit_and_monte_carlo(thesis_text):
    assert "Settling Time, t_s (s)\t< 0.1 sec" in thesis_text            # Table 3.1
    assert "Overshooting (100%), os\t< 15 %" in thesis_text
    assert thesis.REQUIREMENTS == {"settling_time": 0.1, "overshoot": 15.0}
    # Eqs. (4.3)-(4.7): rates 1.5 for z1..y1 and 0.5 for θ, eight terms, knots 0/0.35/0.65/1.
    for k, eq in enumerate(("4.3", "4.4", "4.5", "4.6", "4.7")):
        m = re.search(r"\\sum_\{n=1\}\^(\d) \w_n \\exp\(-([0-9.]+)nt\) \\quad \(" +
                      re.escape(eq) + r"\)", thesis_text)
        assert m, eq
        assert int(m.group(1)) == thesis.N_TERMS
        assert float(m.group(2)) == thesis.THESIS_RATES[k]
    assert "$(0, \\theta_0), (1, \\theta_f), (0.35, \\theta_f),$ and $(0.65, \\theta_f)" \
        in thesis_text
    assert thesis.THESIS_KNOTS == (0.0, 0.35, 0.65, 1.0)
    assert "maximum permissible value (< 60 N.m)" in thesis_text          # section 5.5
    assert thesis.TORQUE_LIMIT == 60.0
    mc = thesis.MONTE_CARLO
    assert "variations of $\\pm 6\\%$" in thesis_text and mc.dispersion == 0.06
    assert "considering 1000 patients" in thesis_text and mc.n_patients == 1000
    assert "fast decay during the first 0.25 sec" in thesis_text and mc.settling_time == 0.25
    assert "(4×10^{-3}) deg in the elbow angle" in thesis_text
    assert mc.max_theta_error_deg == 4e-3
    assert "(-1×10^{-5}) m in the vertical" in thesis_text and mc.min_y1_error == -1e-5
    assert "as small as (-0.4) N.m" in thesis_text and mc.min_torque_error == -0.4


def test_table_5_3_overshoots_grow_in_proportion_to_z0():
    # Consistency check that catches a mistyped entry without the thesis text: with
    # MATLAB's pre-R2021b convention the overshoot is relative to |yfinal| and the
    # response is linear in z0, so OS(z0) / z0 is nearly constant -- within 1.1 % for
    # z1, z2, z3 and θ in the printed table (y1, which does not reproduce, varies by
    # 21 %) -- and the settling times hardly change with z0 (within 5.1 %).
    for dof in ("z1", "z2", "z3", "theta"):
        ratios = [thesis.TABLE_5_3[z0][dof][1] / z0 for z0 in thesis.TABLE_5_3_Z0]
        assert max(ratios) / min(ratios) - 1 < 0.015, dof
    for dof in ("z1", "z2", "z3", "y1", "theta"):
        ts = [thesis.TABLE_5_3[z0][dof][0] for z0 in thesis.TABLE_5_3_Z0]
        assert max(ts) / min(ts) - 1 < 0.06, dof
    assert thesis.NOMINAL_Z0 in thesis.TABLE_5_3_Z0
    # Every entry meets the thesis's own requirements (section 5.3: "do not exceed the
    # system's constraints").
    for row in thesis.TABLE_5_3.values():
        for ts, os_ in row.values():
            assert ts < thesis.REQUIREMENTS["settling_time"]
            assert os_ < thesis.REQUIREMENTS["overshoot"]


def test_errata_have_one_numbering():
    numbers = [e.number for e in thesis.ERRATA]
    assert numbers == list(range(1, len(numbers) + 1))
    assert "cos" in thesis.erratum(1).correct and "0.5" in thesis.erratum(2).correct
    with pytest.raises(ValueError, match="no erratum number 99"):
        thesis.erratum(99)


def test_table_5_3_lookup():
    assert thesis.table_5_3(0.25, "y1") == (0.0563, 14.4696)
    with pytest.raises(ValueError, match="z0 must be one of"):
        thesis.table_5_3(0.1, "z1")
    with pytest.raises(ValueError, match="dof must be one of"):
        thesis.table_5_3(0.05, "x")
