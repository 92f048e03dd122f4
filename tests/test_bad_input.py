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


def test_a_memory_error_is_one_line_naming_the_size_options(monkeypatch, capsys):
    """Whatever runs out of memory, ``main`` prints one line with the size options the
    command was given and exits 1 (EXIT_ERROR), never a traceback."""
    from armctl.cli import EXIT_ERROR, sensitivity

    def run(args):
        raise MemoryError("Unable to allocate 288. GiB for an array with shape "
                          "(1073741824, 36) and data type float64")

    monkeypatch.setattr(sensitivity, "run", run)
    assert main(["sensitivity", "--n", "1073741824"]) == EXIT_ERROR
    err = capsys.readouterr().err
    assert err.startswith("armctl sensitivity: error: out of memory with --n 1073741824: "
                          "Unable to allocate 288. GiB")
    assert err.count("\n") == 1 and "Traceback" not in err


def test_ctrl_c_while_the_command_imports_is_one_line_and_exit_130(tmp_path):
    """A SIGINT delivered while the command imports python-control (sent by an import
    hook when ``control`` is imported: deterministic) prints one line and exits 130
    (EXIT_SIGINT), whether the import happens before ``main`` runs or inside the
    command; the same import as a library keeps Python's handler."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = str(Path(__file__).resolve().parents[1])
    script = tmp_path / "armctl"
    script.write_text(
        "import os, signal, sys\n"
        "class Hook:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'control':\n"
        "            os.kill(os.getpid(), signal.SIGINT)\n"
        "sys.meta_path.insert(0, Hook())\n"
        f"sys.path.insert(0, {root!r})\n"
        "from armctl.cli import main\n"
        "sys.exit(main(['info']))\n")
    env = dict(os.environ, PYTHONPATH=root)
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                       env=env, timeout=120)
    assert r.returncode == 130, r.stderr
    assert r.stderr in ("armctl: interrupted\n", "armctl info: interrupted\n")
    lib = subprocess.run([sys.executable, "-c",
                          f"import sys; sys.path.insert(0, {root!r}); import signal, armctl; "
                          "print(signal.getsignal(signal.SIGINT) is signal.default_int_handler)"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert lib.stdout.strip() == "True", lib.stderr


def test_numpy_scalars_are_numbers_where_python_floats_are():
    """A ``np.float32`` dispersion was rejected by ``sensitivity`` as out of range; a
    numpy scalar is the number it holds (here 0.06 to float32 precision)."""
    import numpy as np

    from armctl import sensitivity

    a = sensitivity(n=16, outputs=("equilibrium",), dispersion=np.float32(0.06))
    b = sensitivity(n=16, outputs=("equilibrium",), dispersion=float(np.float32(0.06)))
    for out in a.indices:
        np.testing.assert_array_equal(a.indices[out]["ST"], b.indices[out]["ST"])
