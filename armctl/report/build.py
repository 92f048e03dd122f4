"""Building the report: validation, scheduling, provenance, rendering, the directory swap.

:func:`build_report` is a short sequence of the steps below; the sections
themselves are records in :mod:`armctl.report.sections`.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import math
import os
import platform
import queue
import signal
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__, thesis
from .._io import atomic_dir, check_output_path, forked_child_signals, jsonable, signals_deferred
from .._validate import check_int, check_params, check_vector, finite_float
from ..params import ArmParameters
from . import sections as _sections
from .html import not_met_text, render, report_context
from .sections import ReportContext, flag

__all__ = ["Report", "build_report"]

_REPORT_FORMAT = 1
#: Failures that mark a section "not available" (an older install, a missing extra).
_UNAVAILABLE = (ImportError, AttributeError, NotImplementedError)
#: Numerical failures (a simulation that diverged, no equilibrium, a singular
#: matrix): the section is written as failed with its reason and flagged; the
#: build goes on. ValueError is among them because every argument of the
#: report is validated before any section runs: a ValueError raised inside a
#: section says these parameters do not admit that analysis (e.g. a global
#: sensitivity whose sampled arms are unstable), not that the call was wrong.
_FAILED = (RuntimeError, ArithmeticError, np.linalg.LinAlgError, ValueError)


@dataclass
class Report:
    """What :func:`build_report` wrote.

    Attributes
    ----------
    out : pathlib.Path
        The report directory.
    html, json : pathlib.Path
        ``report.html`` and ``results.json``.
    figures : dict of str to pathlib.Path
        PNG files by figure name.
    results : dict
        The content of ``results.json``.
    elapsed : float
        Wall-clock time of the build [s].
    """

    out: Path
    html: Path
    json: Path
    figures: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict, repr=False)
    elapsed: float = float("nan")

    def unavailable(self) -> list[str]:
        """Sections whose computation failed (their reason is in results.json);
        sections left out with ``sections=`` are not listed."""
        return [s.name for s in _sections.REGISTRY
                if isinstance(self.results.get(s.name), dict)
                and self.results[s.name].get("available") is False
                and self.results[s.name].get("computed", True)]

    def not_met(self) -> list[dict]:
        """The summary's numbers that fail a requirement: ``{"section", "key", "label",
        "value", "unit"}`` each, in page order (the requirements are not met; the arm may
        still be stable, so these do not change :attr:`status`)."""
        return list(self.results.get("summary", {}).get("not_met", []))

    def flags(self) -> list[tuple[str, dict]]:
        """``(section, {"status", "message"})`` of every flag, in page order."""
        return [(name, f) for name, fl in self.results.get("summary", {}).get("flags", {})
                .items() for f in fl]

    @property
    def status(self) -> str:
        """"unstable" when a flag says the responses are not those of a stable, settled
        arm; "incomplete" when a section is not available; else "ok"."""
        if any(f["status"] != "failed" for _, f in self.flags()):
            return "unstable"
        return "incomplete" if self.unavailable() else "ok"

    def _rows(self):
        rows = []
        flagged = {}
        for name, f in self.flags():
            flagged.setdefault(name, []).append(f"{f['status']}: {f['message']}")
        for name in (s.name for s in _sections.REGISTRY):
            data = self.results.get(name)
            if not isinstance(data, dict):
                continue
            if data.get("available") is False:
                state = "not computed" if data.get("computed") is False else "NOT AVAILABLE"
            else:
                state = "ok"
            if name in flagged:
                state = "FLAGGED: " + "; ".join(flagged[name])
            rows.append([name, state])
        return rows

    def __str__(self):
        lines = [f"armctl report in {self.out} ({self.elapsed:.1f} s): {self.html.name}, "
                 f"{self.json.name}, {len(self.figures)} figures, status {self.status}"]
        missing = self.unavailable()
        if missing:
            lines.append("not available: " + ", ".join(missing))
        for name, f in self.flags():
            lines.append(f"FLAG {name}: {f['status']}: {f['message']}")
        lines += [f"NOT MET {n['section']}: {not_met_text(n)}" for n in self.not_met()]
        return "\n".join(lines)

    def _repr_html_(self):
        from .._display import html_table

        return html_table(["section", "state"], self._rows(),
                          caption=f"armctl report in {self.out} ({self.elapsed:.1f} s), "
                                  f"status {self.status}")


# ---------------------------------------------------------------------------
# 1. validation
# ---------------------------------------------------------------------------

#: What an armctl report directory holds besides its figures (``figures/<name>.png``).
_REPORT_FILES = ("report.html", "results.json")


def _foreign_entries(path: Path) -> list[str]:
    """Entries of the directory ``path`` that armctl did not write (relative paths).

    armctl's own are ``report.html``, ``results.json`` and ``figures/`` with
    the figures that ``results.json`` lists under ``"files"``. A directory
    without an armctl ``results.json`` is foreign as a whole.
    """
    if not path.exists():
        return []
    entries = sorted(path.iterdir())
    if not entries:
        return []
    try:
        data = json.loads((path / "results.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        data = None
    if not (isinstance(data, dict) and "armctl_report" in data):
        return [e.name for e in entries]
    own = set(data.get("files") or ())
    foreign = []
    for e in entries:
        if e.name == "figures" and e.is_dir() and not e.is_symlink():
            for g in sorted(e.iterdir()):
                rel = f"figures/{g.name}"
                if rel not in own or g.is_symlink() or not g.is_file():
                    foreign.append(rel)
        elif e.name not in _REPORT_FILES or e.is_symlink() or not e.is_file():
            foreign.append(e.name + ("/" if e.is_dir() else ""))
    return foreign


def _check_own_dir(out: Path) -> None:
    """ValueError if replacing ``out`` would delete anything armctl did not write."""
    foreign = _foreign_entries(out)
    if not foreign:
        return
    shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5
                                      else "")
    raise ValueError(f"out={str(out)!r} holds files armctl did not write ({shown}); the "
                     "report directory is replaced as a whole and armctl never deletes what "
                     "it did not create: move them, or choose another --out")


def _validate(p, out, patients, seed, params_file, z0, z0_nominal, knots, sections):
    """Check every argument before computing; returns (p, out, ctx, wanted, file hash)."""
    patients = check_int("patients", patients, 1)
    seed = check_int("seed", seed, 0)
    computable = [s.name for s in _sections.REGISTRY if s.compute is not None]
    wanted = computable if sections is None else list(sections)
    for s in wanted:
        if s not in computable:
            raise ValueError(f"unknown section {s!r}; choose from {computable}")
    z0 = tuple(check_vector("z0", z0, unit="m").tolist())
    z0_nominal = finite_float("z0_nominal", z0_nominal, "m")
    knots = tuple(check_vector("knots", knots, unit="s").tolist())
    if not z0:
        raise ValueError("z0 must hold at least one excitation [m], got ()")
    if len(knots) < 2 or any(b <= a for a, b in zip(knots, knots[1:], strict=False)):
        raise ValueError(f"knots must be at least two increasing finite times [s], "
                         f"got {knots!r}")
    try:
        import jinja2  # noqa: F401 - fail before the computations, not after
    except ImportError as exc:
        raise RuntimeError("armctl report needs Jinja2: pip install 'armctl[report]'") from exc
    out = check_output_path(out, "out", directory=True)
    _check_own_dir(out)
    file_hash = None
    if params_file is not None:
        file_hash = hashlib.sha256(Path(params_file).read_bytes()).hexdigest()
        if p is None:
            p = ArmParameters.load(params_file)
        source = f"{params_file}"
    p = ArmParameters.thesis() if p is None else check_params(p, "p")
    if params_file is None:
        source = (("Table 5.2 (built-in)" if p.model.name == "thesis" else
                   f"the {p.model.name} arm's defaults (built-in)")
                  if p == p.model.defaults() else "parameters given to build_report")
    ctx = ReportContext(z0=z0, z0_nominal=z0_nominal, knots=knots, patients=patients,
                        seed=seed, parameter_source=source)
    return p, out, ctx, wanted, file_hash


# ---------------------------------------------------------------------------
# 2. scheduling: the sections, here and in a background process
# ---------------------------------------------------------------------------

def _png(fig, dpi) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    plt.close(fig)
    return buf.getvalue()


def _run_section(name, p, ctx, dpi):
    """Compute one section: (JSON-ready data, {figure: PNG bytes}, elapsed [s]).

    Warnings the analyses raise (e.g. ``UnstableSystemWarning``) are kept in
    the section's ``data["warnings"]`` instead of going to stderr.
    """
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        data, figs = _sections.section(name).compute(p, ctx)
        pngs = {fname: _png(fig, dpi) for fname, fig in figs.items()}
    for w in caught:  # re-issue what is not ours to keep (deprecations, ...)
        if not issubclass(w.category, UserWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    seen = list(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught
                              if issubclass(w.category, UserWarning)))
    if seen and isinstance(data, dict):
        data["warnings"] = seen
    return jsonable(data), pngs, time.perf_counter() - t0


def _outcome(name, p, ctx, dpi):
    """``("ok", (data, pngs, elapsed))`` or ``(kind, "Type: message")`` of one section."""
    try:
        return "ok", _run_section(name, p, ctx, dpi)
    except _UNAVAILABLE as exc:
        return "unavailable", f"{type(exc).__name__}: {exc}"
    except _FAILED as exc:
        return "failed", f"{type(exc).__name__}: {exc}"


def _die_with_parent(parent: int) -> None:
    """Make this (child) process exit when ``parent`` dies, even by SIGKILL.

    Linux: ``prctl(PR_SET_PDEATHSIG, SIGKILL)``; elsewhere a thread that polls
    the parent id twice a second.
    """
    done = False
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            done = libc.prctl(1, int(signal.SIGKILL), 0, 0, 0) == 0  # PR_SET_PDEATHSIG
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)
    if not done:  # pragma: no cover - non-Linux
        import threading

        def watch():
            while True:
                if os.getppid() != parent:
                    os._exit(1)
                time.sleep(0.5)

        threading.Thread(target=watch, daemon=True).start()


class _Queue:
    """Groups of sections, taken from the front by the second process and from the back
    by this one until none is left (a shared pair of indices under a lock)."""

    def __init__(self, groups, mp_ctx=None):
        self.groups = groups
        self._ends = mp_ctx.Array("i", [0, len(groups)]) if mp_ctx else [0, len(groups)]

    def take(self, front: bool):
        """The next group from the front or the back, or None when every group is taken."""
        lock = self._ends.get_lock() if hasattr(self._ends, "get_lock") else \
            contextlib.nullcontext()
        with lock:
            lo, hi = self._ends[0], self._ends[1]
            if lo >= hi:
                return None
            if front:
                self._ends[0] = lo + 1
                return self.groups[lo]
            self._ends[1] = hi - 1
            return self.groups[hi - 1]


def _child_main(conn, queue, first, p, ctx, dpi, parent):
    """Body of the second process: compute ``first``, then take groups from the front of
    ``queue`` and compute them.

    Sends ``(name, None)`` when a section starts and ``(name, outcome)`` when it
    is done; ``(None, outcome)`` if the process itself fails.
    """
    # Ctrl-C reaches the whole process group: the parent handles it and stops us.
    forked_child_signals()
    _die_with_parent(parent)
    import matplotlib

    matplotlib.use("Agg")
    try:
        group = first
        while group is not None:
            for name in group:
                conn.send((name, None))
                conn.send((name, _outcome(name, p, ctx, dpi)))
            group = queue.take(front=True)
    except BaseException as exc:  # noqa: BLE001 - report any failure to the parent
        with contextlib.suppress(Exception):
            conn.send((None, ("failed", f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()
        os._exit(0)


class _Second:
    """A forked second process that computes sections beside this one and dies with it.

    Its messages are read by a thread into :attr:`inbox` as they come, so that
    the child never waits for this process to finish a section of its own.
    Stopped (SIGKILL) when the parent leaves the ``with`` block by an exception,
    Ctrl-C or SIGTERM included. Not a multiprocessing "daemon": a section may
    start worker processes of its own (a large Monte Carlo).
    """

    def __init__(self, groups, p, ctx, dpi, say, fork=True):
        import multiprocessing as mp
        import threading

        self.proc, self.inbox, self.queue = None, queue.Queue(), _Queue(groups)
        self.ended = False
        # fork, and only from a single-threaded process: a forked child inherits
        # no lock held by another thread, and unlike spawn it does not re-run
        # the caller's unguarded script. Elsewhere everything runs here.
        if not fork or len(groups) < 2:
            return
        if "fork" not in mp.get_all_start_methods() or threading.active_count() > 1:
            say("      (one process: fork unavailable or other threads running)")
            return
        _preload()
        try:
            ctx_mp = mp.get_context("fork")
            self.queue = _Queue(groups, ctx_mp)
            first = self.queue.take(front=True)   # the child's, however fast this one is
            conn, child = ctx_mp.Pipe(duplex=False)
            self.proc = ctx_mp.Process(target=_child_main, name="armctl-report",
                                       args=(child, self.queue, first, p, ctx, dpi,
                                             os.getpid()))
            with signals_deferred():  # a Ctrl-C now is the parent's, after the fork
                self.proc.start()
            child.close()
        except (OSError, ValueError) as exc:
            say(f"      no second process ({exc}); running everything here")
            self.proc, self.queue = None, _Queue(groups)
            return
        threading.Thread(target=self._read, args=(conn,), daemon=True).start()

    def _read(self, conn):
        with conn:
            while True:
                try:
                    self.inbox.put(conn.recv())
                except (EOFError, OSError):
                    self.inbox.put(None)
                    return

    def messages(self, wait: bool):
        """The child's messages received so far; with ``wait``, all until it ends."""
        while self.proc is not None and not self.ended:
            try:
                msg = self.inbox.get(block=wait)
            except queue.Empty:
                return
            if msg is None:
                self.ended = True
                self.proc.join()
                return
            yield msg

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc is not None:
            if exc[0] is not None and self.proc.is_alive():
                self.proc.kill()
            self.proc.join(timeout=10)
            if self.proc.is_alive():  # pragma: no cover - a child that hangs
                self.proc.kill()
                self.proc.join()
        return False


def _preload() -> None:
    """Import what every section needs before the fork: the second process inherits it."""
    import control  # noqa: F401
    import matplotlib.pyplot  # noqa: F401


def _groups(computable, wanted) -> list[tuple[str, ...]]:
    """The wanted sections in groups computed by one process, in the order they are taken.

    Sections that read a common result (:attr:`Section.shares`) form one group,
    so that it is computed once. The groups holding a ``background`` section
    (the slowest) come first: the second process starts with them, this one
    with the last group.
    """
    groups: list[tuple[set, list]] = []
    for s in computable:
        if s.name not in wanted:
            continue
        joined = [g for g in groups if g[0] & set(s.shares)]
        shares, names = set(s.shares), []
        for g in joined:
            groups.remove(g)
            shares |= g[0]
            names += g[1]
        groups.append((shares, names + [s.name]))
    slow = {s.name for s in computable if s.background}
    groups.sort(key=lambda g: not slow & set(g[1]))        # stable: page order otherwise
    return [tuple(names) for _, names in groups]


def _schedule(p, ctx, wanted, dpi, parallel, say):
    """Compute the wanted sections; returns (results, figures, timings).

    With ``parallel``, a second process takes groups of sections from the front
    of the queue and this one from the back, until every section is computed.
    """
    computable = [s for s in _sections.REGISTRY if s.compute is not None]
    order = [s.name for s in computable]
    n_steps = len(order) + 1
    titles = {s.name: s.title for s in computable}
    results, figures, timings = {}, {}, {}

    def record(name, outcome):
        kind, payload = outcome
        if kind != "ok":
            results[name] = {"available": False, "reason": f"not available: {payload}"}
            if kind == "failed":
                results[name]["flags"] = [flag("failed", payload)]
            say(f"      {titles[name]}: NOT AVAILABLE ({payload})")
            return
        data, pngs, elapsed = payload
        results[name] = data
        for fname, png in pngs.items():
            figures[fname] = (name, png)
        timings[name] = elapsed
        say(f"      {titles[name]}: done in {elapsed:.1f} s")

    def handle(msg):
        name, outcome = msg
        if name is None:
            nonlocal child_error
            child_error = outcome
        elif outcome is None:
            say(f"[{order.index(name) + 1}/{n_steps}] {titles[name]}: started in a "
                "background process")
        else:
            record(name, outcome)

    child_error = None
    for name in order:
        if name not in wanted:
            results[name] = {"available": False, "computed": False,
                             "reason": "not computed (not among the selected sections)"}
    groups = _groups(computable, wanted)
    with _Second(groups, p, ctx, dpi, say, fork=parallel) as second:
        while (group := second.queue.take(front=second.proc is None)) is not None:
            for name in group:
                for msg in second.messages(wait=False):
                    handle(msg)
                say(f"[{order.index(name) + 1}/{n_steps}] {titles[name]} ...")
                record(name, _outcome(name, p, ctx, dpi))
        for msg in second.messages(wait=True):
            handle(msg)
        code = second.proc.exitcode if second.proc is not None else None
    for name in wanted:
        if name not in results:   # taken by the second process, never sent
            record(name, child_error or ("failed", f"the background process ended (exit "
                                                   f"{code}) before sending this section"))
    return ({k: results[k] for k in order}, figures,
            {k: timings[k] for k in order if k in timings})


# ---------------------------------------------------------------------------
# 3. the summary: stability, flags, headline numbers
# ---------------------------------------------------------------------------

def _stability(p) -> dict:
    """Poles of the thesis's linear model (eq. 3.50) and of the nonlinear one's Jacobian.

    ``max_real_pole`` is the linear model's largest real part [1/s]; "stable"
    is False when either model has a pole in the right half-plane
    (:func:`armctl.linear.is_unstable`), None when the nonlinear model has no
    equilibrium.
    """
    from ..linear import is_unstable
    from ..tracking import arm_poles

    models = {}
    for model in ("linear", "nonlinear"):
        try:
            poles = arm_poles(p, model)
        except _FAILED as exc:
            models[model] = {"max_real_pole": None, "stable": None,
                             "reason": f"{type(exc).__name__}: {exc}"}
        else:
            models[model] = {"max_real_pole": float(np.max(poles.real)),
                             "stable": not is_unstable(poles)}
    stable = [m["stable"] for m in models.values()]
    return {"model": "thesis linear model, eq. (3.50)",
            "max_real_pole": models["linear"]["max_real_pole"],
            "stable": False if False in stable else (None if None in stable else True),
            "models": models}


def _stability_flags(stab) -> list:
    out = []
    for model, m in stab["models"].items():
        what = ("the linear model (eq. 3.50)" if model == "linear" else
                "the nonlinear model (eq. 3.43) linearized at its equilibrium")
        if m["stable"] is False:
            out.append(flag("unstable", f"{what} has a pole with real part "
                                        f"{m['max_real_pole']:+.4g} 1/s: the arm is "
                                        "unstable, responses grow without bound"))
        elif m["stable"] is None:
            out.append(flag("no-equilibrium", f"{what}: {m['reason']}"))
    return out


def _ok(data) -> bool:
    return isinstance(data, dict) and data.get("available", True) is not False


def _summary(p, results) -> dict:
    """Headline numbers, the stability of the arm and every section's flags."""
    out = {}
    stab = _stability(p)
    out["stability"] = stab
    flags, not_met = {}, []
    if _stability_flags(stab):
        flags["summary"] = _stability_flags(stab)
    worst = max((m["max_real_pole"] for m in stab["models"].values()
                 if m["max_real_pole"] is not None), default=math.nan)
    for sec in _sections.REGISTRY:
        data = results.get(sec.name)
        if sec.compute is None or not isinstance(data, dict):
            continue
        fl = list(data.get("flags", []))
        if sec.needs_stable and stab["stable"] is False and _ok(data):
            fl.insert(0, flag("unstable", "computed for an unstable arm (largest pole real "
                                          f"part {worst:+.4g} 1/s): these numbers describe "
                                          "growing responses"))
            data["flags"] = fl
        if fl:
            flags[sec.name] = fl
        if _ok(data):
            for h in sec.headlines:
                out[h.key] = h.value(data)
                if h.failed is not None and h.failed(out[h.key]):
                    not_met.append({"section": sec.name, "key": h.key, "label": h.label,
                                    "value": out[h.key], "unit": h.unit})
    out["flags"], out["not_met"] = flags, not_met
    out["status"] = ("unstable" if any(f["status"] != "failed" for fl in flags.values()
                                       for f in fl) else "ok")
    return jsonable(out)


# ---------------------------------------------------------------------------
# 4. provenance
# ---------------------------------------------------------------------------

def _versions() -> dict:
    import control
    import matplotlib
    import scipy

    out = {"armctl": __version__, "python-control": control.__version__,
           "numpy": np.__version__, "scipy": scipy.__version__,
           "matplotlib": matplotlib.__version__, "python": platform.python_version()}
    with contextlib.suppress(ImportError):
        import jinja2

        out["jinja2"] = jinja2.__version__
    return out


def _provenance(p, ctx, file_hash) -> dict:
    params_canonical = json.dumps(p.to_dict(), sort_keys=True).encode()
    return {
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "parameter_source": ctx.parameter_source,
        "parameter_file_sha256": file_hash,
        "parameters_sha256": hashlib.sha256(params_canonical).hexdigest(),
        "seed": ctx.seed, "patients": ctx.patients,
        "platform": platform.platform(), "cpu_count": os.cpu_count(),
        "command": " ".join(sys.argv) if sys.argv else "",
        "versions": _versions(),
    }


# ---------------------------------------------------------------------------
# 5. writing: render, then swap the directory in
# ---------------------------------------------------------------------------

def _write(out: Path, results: dict, figures: dict) -> None:
    html = render(report_context(results, figures))
    files = list(_REPORT_FILES) + [f"figures/{f}.png" for f in figures]
    doc = json.dumps(dict(results, files=files), indent=1, allow_nan=False,
                     ensure_ascii=False)
    _check_own_dir(out)   # again: a file added during the build is not deleted either
    with atomic_dir(out, "out") as tmp:
        (tmp / "figures").mkdir()
        for fname, (_, png) in figures.items():
            (tmp / "figures" / f"{fname}.png").write_bytes(png)
        (tmp / "results.json").write_text(doc + "\n", encoding="utf-8")
        (tmp / "report.html").write_text(html, encoding="utf-8")


def build_report(p: ArmParameters | None = None, out="armctl-report", *, patients: int = 1000,
                 seed: int = 0, params_file=None, z0: Sequence[float] = thesis.TABLE_5_3_Z0,
                 z0_nominal: float = thesis.NOMINAL_Z0,
                 knots: Sequence[float] = thesis.THESIS_KNOTS,
                 sections: Sequence[str] | None = None, dpi: int = 90, parallel: bool = True,
                 progress: Callable[[str], None] | None = None) -> Report:
    """Run every analysis on ``p`` and write the report to ``out``.

    Parameters
    ----------
    p : ArmParameters, optional
        Arm parameters; default: ``params_file`` if given, else Table 5.2.
    out : path-like, default "armctl-report"
        Report directory; its parent must exist. Replaced as a whole (a
        previous armctl report there is overwritten; any other non-empty
        directory is refused).
    patients : int, default 1000
        Monte Carlo patients (thesis: 1000).
    seed : int, default 0
        Monte Carlo root seed.
    params_file : path-like, optional
        TOML parameter file (:meth:`ArmParameters.load`); its SHA-256 goes
        into the provenance.
    z0 : sequence of float, default ``thesis.TABLE_5_3_Z0`` (0.05, 0.15, 0.25)
        Excitations of Table 5.3 and of the feedforward section [m].
    z0_nominal : float, default ``thesis.NOMINAL_Z0`` (0.15)
        Excitation of the tracking and linear-versus-nonlinear sections [m].
    knots : sequence of float, default ``thesis.THESIS_KNOTS``
        Knot times of the references [s]; the last is the simulation horizon.
    sections : sequence of str, optional
        Compute only these of :data:`armctl.report.SECTIONS` (not "summary" and
        "provenance", which are always written; the rest are marked "not
        computed"); all by default.
    dpi : int, default 90
        Resolution of the PNG figures.
    parallel : bool, default True
        Compute the sections in two processes: a second (forked) one, which
        exits when this one dies, takes them from the front of the queue (the
        Monte Carlo and what reads it first), this one from the back; one
        process where fork is unavailable or the caller runs other threads.
        The results do not depend on it.
    progress : callable, optional
        Called with one line of text per step (the CLI prints it on stderr).

    Returns
    -------
    Report
        ``Report.status`` is "unstable" when a section is flagged (an unstable
        arm, an unsettled response, diverged patients), "incomplete" when a
        section is not available.

    Raises
    ------
    ValueError
        For ``patients < 1``, a bad seed, an unknown section, bad ``z0`` or
        ``knots``, or an ``out`` that exists and is not an armctl report
        directory.
    OSError
        For an ``out`` whose parent directory does not exist or is not
        writable (checked before computing).

    Notes
    -----
    A section whose module fails to import is written as ``{"available":
    false, "reason": ...}``; one whose computation fails numerically (a
    diverging simulation, no equilibrium) also gets a "failed" flag; the
    build goes on. At every instant ``out`` holds the complete previous report
    or the complete new one (:func:`armctl._io.atomic_dir`).
    """
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    p, out, ctx, wanted, file_hash = _validate(p, out, patients, seed, params_file, z0,
                                               z0_nominal, knots, sections)
    results = {"armctl_report": _REPORT_FORMAT}
    sec_results, figures, timings = _schedule(p, ctx, wanted, dpi, parallel, say)
    results.update(sec_results)
    results["summary"] = _summary(p, results)
    results["provenance"] = _provenance(p, ctx, file_hash)
    results["arm"] = p.model.name
    results["units"] = {"dofs": dict(p.model.dof_units), "parameters": dict(p.UNITS)}
    results["timings_s"] = timings
    n_steps = len(sec_results) + 1
    say(f"[{n_steps}/{n_steps}] writing {out} ...")
    results["elapsed_s"] = time.perf_counter() - t_start
    _write(out, results, figures)
    elapsed = time.perf_counter() - t_start
    say(f"wrote {out / 'report.html'} in {elapsed:.1f} s")
    return Report(out=out, html=out / "report.html", json=out / "results.json",
                  figures={f: out / "figures" / f"{f}.png" for f in figures},
                  results=results, elapsed=elapsed)
