"""docs/testing.md's user test file runs under pytest: it passes, and a failing copy fails
with the failing rows of the requirement table in pytest's output."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "testing.md"


def _user_file() -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), re.DOTALL)
    return next(b for b in blocks if "def test_" in b)


def _pytest(path: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-o", "addopts=", str(path)], capture_output=True, text=True,
                          cwd=path, timeout=300)


def test_users_test_file_passes_and_a_wrong_one_fails(tmp_path):
    # one pytest run over the doc's file (3 tests that must pass) and a copy of its
    # assertion without pytest.raises (must fail, printing the failing rows)
    good = tmp_path / "test_my_arm.py"
    good.write_text(_user_file(), encoding="utf-8")
    bad = tmp_path / "test_table_5_2.py"
    bad.write_text("import armctl\nfrom armctl.testing import assert_meets\n\n"
                   "def test_table_5_2():\n"
                   "    assert_meets(armctl.ArmParameters.thesis(), "
                   "armctl.THESIS_DESIGN_REQUIREMENTS)\n", encoding="utf-8")
    run = _pytest(tmp_path)
    assert run.returncode == 1, run.stdout + run.stderr
    assert "1 failed, 3 passed" in run.stdout, run.stdout
    assert "FAILED test_table_5_2.py::test_table_5_2" in run.stdout
    assert "AssertionError: design fails 3 of 33 requirement rows" in run.stdout
    assert re.search(r"overshoot +y1 +0\.15 +142\.9 +15 +-127\.9 +% +FAIL", run.stdout)
