"""Table-driven bad-input suite: every case names its argument, value or file.

The cases live in ``tests/bad_inputs/<area>.py`` (one module per area of the
package); this file collects them all and runs each one.
"""

from __future__ import annotations

import importlib
import json
import pkgutil
import re

import pytest

from armctl.cli import main
from tests import bad_inputs
from tests.bad_inputs import Bad, BadCli


def _collect():
    cases = []
    for info in sorted(pkgutil.iter_modules(bad_inputs.__path__), key=lambda m: m.name):
        module = importlib.import_module(f"{bad_inputs.__name__}.{info.name}")
        cases.extend(getattr(module, "CASES", []))
    return cases


CASES = _collect()


def test_case_ids_are_unique_and_there_are_at_least_100():
    ids = [c.id for c in CASES]
    duplicated = sorted({i for i in ids if ids.count(i) > 1})
    assert not duplicated, f"duplicate bad-input ids: {duplicated}"
    assert len(CASES) >= 100, f"only {len(CASES)} bad-input cases"


@pytest.mark.parametrize("case", [c for c in CASES if isinstance(c, Bad)], ids=lambda c: c.id)
def test_api_rejects(case, tmp_path):
    with pytest.raises(case.error) as info:
        case.call(tmp_path) if case.needs_tmp else case.call()
    message = str(info.value)
    assert re.search(case.match, message), (
        f"{case.id}: message {message!r} does not match {case.match!r}")


@pytest.mark.parametrize("case", [c for c in CASES if isinstance(c, BadCli)], ids=lambda c: c.id)
def test_cli_rejects(case, tmp_path, capsys):
    argv = case.argv(tmp_path) if callable(case.argv) else list(case.argv)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse usage errors exit 2
        code = exc.code
    out, err = capsys.readouterr()
    assert code == case.exit_code, f"{case.id}: exit {code}, stderr {err!r}"
    assert re.search(case.match, err), f"{case.id}: stderr {err!r} does not match {case.match!r}"
    assert "Traceback" not in err
    if case.stdout_json and out.strip():
        json.loads(out, parse_constant=lambda c: pytest.fail(f"{case.id}: bare {c} in JSON"))
