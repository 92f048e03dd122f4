"""Every measured number in docs/ and the README is regenerated and compared.

The blocks between ``<!-- generated: NAME -->`` and ``<!-- end generated -->``
come from ``docs/numbers/*.py``; a doc that disagrees with a fresh run of
today's code fails here (run ``python docs/generate.py`` after a change).
"""

from __future__ import annotations

import runpy
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(scope="module")
def generate():
    return runpy.run_path(str(DOCS / "generate.py"), run_name="generate")


def test_generated_blocks_are_up_to_date(generate):
    bad = generate["stale"]()
    assert not bad, f"stale generated blocks in docs/: {bad} (run python docs/generate.py)"


def test_stale_block_is_detected(generate, tmp_path, monkeypatch):
    # The check itself can fail: a page whose block text differs is reported.
    page = tmp_path / "page.md"
    page.write_text("<!-- generated: x.y -->\nold\n<!-- end generated -->\n", encoding="utf-8")
    monkeypatch.setitem(generate["stale"].__globals__, "PAGES", [page])
    assert generate["stale"]({"x.y": "new\n"}) == ["x.y"]
    assert generate["stale"]({"x.y": "old\n"}) == []
