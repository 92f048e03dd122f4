"""Bad inputs of the Monte Carlo: monte_carlo, its saved files, references, torques, the CLI."""

from __future__ import annotations

import functools
import json

import numpy as np

from armctl import (
    ArmParameters,
    Engine,
    ExponentialReference,
    FitError,
    MonteCarloResult,
    feedforward_torque,
    monte_carlo,
    process_pool,
    reference_batch,
    reference_trajectories,
    sample_patients,
)
from armctl.closedloop import SensorNoise
from armctl.montecarlo import simulate_patients
from armctl.requirements import FinalError, SettlingTime

from . import Bad, BadCli

_P = ArmParameters.thesis()
_T = np.linspace(0.0, 1.0, 101)


def _mc(**kw):
    args = dict(n=2, t_final=0.01)
    args.update(kw)
    return monte_carlo(_P, **args)


@functools.lru_cache(maxsize=1)
def _saved_arrays():
    """Arrays of a valid 5-patient file (cheap: 11 samples)."""
    import tempfile
    from pathlib import Path
    path = Path(tempfile.mkdtemp()) / "ok.npz"
    monte_carlo(_P, n=5, t_final=0.01).save(path)
    with np.load(path) as data:
        return {k: data[k] for k in data}


def _write(tmp, name, **changes):
    arrays = dict(_saved_arrays())
    for k, v in changes.items():
        if v is None:
            arrays.pop(k)
        else:
            arrays[k] = v
    path = tmp / name
    np.savez(path, **arrays)
    return path


def _load_modified(name, **changes):
    return lambda tmp: MonteCarloResult.load(_write(tmp, name, **changes))


def _load_bytes(name, make):
    def call(tmp):
        path = tmp / name
        path.write_bytes(make())
        return MonteCarloResult.load(path)
    return call


def _valid_bytes():
    import io
    buf = io.BytesIO()
    np.savez(buf, **_saved_arrays())
    return buf.getvalue()


def _corrupted():
    b = bytearray(_valid_bytes())
    mid = len(b) // 2
    b[mid:mid + 64] = bytes(64)
    return bytes(b)


def _npy():
    import io
    buf = io.BytesIO()
    np.save(buf, np.zeros(3))
    return buf.getvalue()


def _header(**changes):
    h = json.loads(str(_saved_arrays()["header"]))
    h.update(changes)
    return np.array(json.dumps(h))


def _settings(**changes):
    h = json.loads(str(_saved_arrays()["header"]))
    h["settings"].update(changes)
    return np.array(json.dumps(h))


def _factors(value):
    f = _saved_arrays()["factors"].copy()
    f[1, 2] = value
    return f


def _timepts_decreasing():
    t = _saved_arrays()["timepts"].copy()
    t[3], t[4] = t[4], t[3]
    return t


def _out_nodir(tmp):
    return ["montecarlo", "--patients", "2", "--workers", "1", "--quiet",
            "--out", str(tmp / "nodir" / "mc.npz")]


def _refs3():
    return reference_batch(np.zeros((3, 5)) + 0.01, np.zeros(5))


CASES = [
    # -- monte_carlo arguments ------------------------------------------------------------
    Bad("mc-p-dict", lambda: monte_carlo(_P.to_dict(), n=2), TypeError,
        r"p must be ArmParameters, got dict"),
    Bad("mc-n-zero", lambda: _mc(n=0), ValueError, r"n must be an integer >= 1, got 0"),
    Bad("mc-n-float", lambda: _mc(n=2.5), ValueError, r"n must be an integer >= 1, got 2.5"),
    Bad("mc-model", lambda: _mc(model="hybrid"), ValueError,
        r"model must be one of \('linear', 'nonlinear'\), got 'hybrid'"),
    Bad("mc-feedforward", lambda: _mc(feedforward="pid"), ValueError,
        r"feedforward must be one of .*'pid'"),
    Bad("mc-dispersion-string", lambda: _mc(dispersion="big"), ValueError,
        r"dispersion must be a number .*'big'"),
    Bad("mc-dispersion-too-large", lambda: _mc(dispersion=1.5), ValueError,
        r"dispersion must be in \[0, 1\).*1.5"),
    Bad("mc-dispersion-normal", lambda: _mc(dispersion=0.5, distribution="normal"), ValueError,
        r"dispersion must be in \[0, 0.3333\)"),
    Bad("mc-distribution", lambda: _mc(distribution="lognormal"), ValueError,
        r"distribution must be one of .*'lognormal'"),
    Bad("mc-z0-range-reversed", lambda: _mc(z0_range=(0.3, 0.1)), ValueError,
        r"z0_range must be finite with low <= high"),
    Bad("mc-z0-range-scalar", lambda: _mc(z0_range=0.1), ValueError,
        r"z0_range must be a pair"),
    Bad("mc-seed-negative", lambda: _mc(seed=-1), ValueError, r"seed must be an integer >= 0"),
    Bad("mc-t-final-string", lambda: _mc(t_final="1"), ValueError,
        r"t_final must be a positive finite number \[s\], got '1'"),
    Bad("mc-dt-negative", lambda: _mc(dt=-1e-3), ValueError,
        r"dt must be a positive finite number \[s\]"),
    Bad("mc-dt-not-a-divisor", lambda: _mc(t_final=1.0, dt=0.3), ValueError,
        r"t_final / dt must be a positive integer, got t_final=1.0 s, dt=0.3 s"),
    Bad("mc-engine-type", lambda: _mc(engine="numba"), TypeError,
        r"engine must be an armctl.Engine or None, got str"),
    Bad("engine-chunk-size-zero", lambda: Engine(chunk_size=0), ValueError,
        r"chunk_size must be an integer >= 1, got 0"),
    Bad("engine-threads-float", lambda: Engine(threads=2.0), ValueError,
        r"threads must be an integer >= 1, got 2.0"),
    Bad("engine-backend", lambda: Engine(backend="cuda"), ValueError,
        r"backend must be one of .*'numba'.*got 'cuda'"),
    Bad("engine-executor", lambda: Engine(executor=5), TypeError,
        r"executor must be a concurrent.futures.Executor or None, got int"),
    Bad("engine-quiet", lambda: Engine(quiet="yes"), ValueError,
        r"quiet must be True or False, got 'yes'"),
    Bad("process-pool-workers-zero", lambda: process_pool(0), ValueError,
        r"workers must be an integer >= 1, got 0"),
    Bad("mc-settling-threshold", lambda: _mc(settling_threshold=1.5), ValueError,
        r"settling_threshold must be in \(0, 1\), got 1.5"),
    Bad("mc-torque-limit", lambda: _mc(torque_limit=-60), ValueError,
        r"torque_limit must be a positive finite number \[N·m\], got -60"),
    Bad("mc-bounds-short", lambda: _mc(bounds=(1.0, 1.0)), ValueError,
        r"bounds must be 5 positive numbers"),
    Bad("mc-history-sample", lambda: _mc(history_sample=-1), ValueError,
        r"history_sample must be an integer >= 0"),
    Bad("mc-histories-string", lambda: _mc(histories="no"), ValueError,
        r"histories must be True or False"),
    # -- sampling, references, torque, the simulation step -------------------------------
    Bad("sample-patients-n", lambda: sample_patients(_P, n=-1), ValueError,
        r"n must be an integer >= 0, got -1"),
    Bad("fit-rate-underflow", lambda: ExponentialReference.fit(0.06, -0.06, 1e6), FitError,
        r"rate=1000000.0 1/s\): exp\(−r n t\) underflows"),
    Bad("reference-batch-shape", lambda: reference_batch(np.zeros((3, 4)), np.zeros(4)),
        ValueError, r"initial and final must have shape \(n, 5\), got \(3, 4\)"),
    Bad("batch-precision", lambda: _refs3().states(_T, precision="quad"), ValueError,
        r"precision must be one of \('extended', 'double'\), got 'quad'"),
    Bad("reference-times-nan", lambda: _refs3().evaluate([0.0, float("nan")]), ValueError,
        r"t must be finite \[s\], got \[0.0, nan\]"),
    Bad("reference-sample-decreasing", lambda: _refs3().sample([0.2, 0.1]), ValueError,
        r"timepts must be strictly increasing \[s\]"),
    Bad("feedforward-torque-limit", lambda: feedforward_torque(
        _P, reference_trajectories(_P), _T, torque_limit="high"), ValueError,
        r"torque_limit must be a positive number \[N·m\], got 'high'"),
    Bad("feedforward-stacked-length", lambda: feedforward_torque(
        {k: np.full(2, v) for k, v in _P.to_dict().items()}, _refs3(), _T), ValueError,
        r"stacked parameters p describe 2 arms but refs hold 3"),
    Bad("feedforward-stacked-unknown", lambda: feedforward_torque(
        dict(_P.to_dict(), bogus=1.0), _refs3(), _T), ValueError,
        r"stacked parameters p: unknown \['bogus'\]"),
    Bad("simulate-patients-torque-length", lambda: simulate_patients(
        {k: np.full(3, v) for k, v in _P.to_dict().items()}, np.zeros((3, 5)), _T,
        np.zeros((3, 50))), ValueError,
        r"torque must have shape \(3, 101\) \(patients, timepts\), got \(3, 50\)"),
    # -- MonteCarloResult.load ------------------------------------------------------------
    Bad("load-missing", lambda tmp: MonteCarloResult.load(tmp / "none.npz"), FileNotFoundError,
        r"none\.npz", needs_tmp=True),
    Bad("load-empty", _load_bytes("empty.npz", lambda: b""), ValueError,
        r"empty\.npz: not an armctl Monte Carlo file", needs_tmp=True),
    Bad("load-text", _load_bytes("text.npz", lambda: b"z0 = 0.15\n"), ValueError,
        r"text\.npz: not an armctl Monte Carlo file", needs_tmp=True),
    Bad("load-npy", _load_bytes("array.npy", _npy), ValueError,
        r"array\.npy: not an armctl Monte Carlo file \(a bare \.npy array", needs_tmp=True),
    Bad("load-truncated", _load_bytes("cut.npz", lambda: _valid_bytes()[:2000]), ValueError,
        r"cut\.npz: (not an armctl|corrupted) Monte Carlo file", needs_tmp=True),
    Bad("load-corrupted", _load_bytes("bad.npz", _corrupted), ValueError,
        r"bad\.npz: (not an armctl|corrupted) Monte Carlo file", needs_tmp=True),
    Bad("load-foreign-npz", lambda tmp: MonteCarloResult.load(
        np.savez(tmp / "other.npz", x=np.zeros(3)) or tmp / "other.npz"), ValueError,
        r"other\.npz: not an armctl Monte Carlo file \(no header\)", needs_tmp=True),
    Bad("load-header-json", _load_modified("hdr.npz", header=np.array("{not json")),
        ValueError, r"hdr\.npz: field 'header' is not valid JSON", needs_tmp=True),
    Bad("load-format", _load_modified("fmt.npz", header=_header(format=99)), ValueError,
        r"fmt\.npz: unsupported Monte Carlo file format 99", needs_tmp=True),
    Bad("load-z0-length", _load_modified("z0.npz", z0=np.zeros(2)), ValueError,
        r"z0\.npz: field 'z0' must be a float array of shape \(5,\) for 5 patients",
        needs_tmp=True),
    Bad("load-missing-field", _load_modified("nofe.npz", final_errors=None), ValueError,
        r"nofe\.npz: missing field\(s\) \['final_errors'\]", needs_tmp=True),
    Bad("load-unknown-status", _load_modified("st.npz", status=np.array(["ok"] * 4 + ["?"])),
        ValueError, r"st\.npz: field 'status' holds unknown statuses \['\?'\]", needs_tmp=True),
    Bad("load-history-shape", _load_modified("h.npz", simulated=np.zeros((5, 5, 3))),
        ValueError, r"h\.npz: field 'simulated' must have shape \(5, 5, 11\)", needs_tmp=True),
    # tampered files: values a run cannot have are refused, naming the file and the field
    Bad("load-negative-factor", _load_modified("nf.npz", factors=_factors(-0.9)), ValueError,
        r"nf\.npz: field 'factors' must be positive", needs_tmp=True),
    Bad("load-decreasing-times", _load_modified("dt.npz", timepts=_timepts_decreasing()),
        ValueError, r"dt\.npz: field 'timepts' is not a run's time grid \(timepts must be "
        r"strictly increasing", needs_tmp=True),
    Bad("load-nan-dispersion", _load_modified("nd.npz", header=_settings(dispersion=None)),
        ValueError, r"nd\.npz: field 'header.settings' is not valid: dispersion must be a "
                    r"number", needs_tmp=True),
    Bad("load-nan-dispersion-string", _load_modified(
        "nd2.npz", header=np.array(str(_settings())).item().replace(
            '"dispersion": 0.06', '"dispersion": NaN')), ValueError,
        r"nd2\.npz: field 'header.settings' is not valid: dispersion must be in", needs_tmp=True),
    Bad("load-negative-seed", _load_modified("ns.npz", header=_settings(seed=-3)), ValueError,
        r"ns\.npz: field 'header.settings' is not valid: seed must be an integer >= 0, got -3",
        needs_tmp=True),
    Bad("mc-stride-longer-than-horizon", lambda: _mc(stride=50), ValueError,
        r"stride=50 output intervals per step is longer than the horizon \(10 intervals"),
    # -- options a Monte Carlo result cannot honour are refused, not ignored ---------------
    Bad("mc-final-error-z0", lambda: _mc().pass_rate([FinalError("theta", 1e-3, z0=0.15)]),
        ValueError, r"FinalError\(z0=\[0\.15\]\): on a Monte Carlo run each patient has its "
                    r"own excitation"),
    Bad("mc-tracking-settling-definition", lambda: _mc().pass_rate(
        [SettlingTime(0.25, scenario="tracking", definition="matlab")]), ValueError,
        r"SettlingTime\(definition='matlab'\): a Monte Carlo run's tracking settling times"),
    Bad("mc-noise-sample-time-tiny", lambda: _mc(controller="lqr", noise=SensorNoise(
        {"theta": 1e-5}, sample_time=1e-300)), ValueError,
        r"noise sample_time \(1e-300 s\) must be a multiple of the integrator step"),
    # -- armctl montecarlo ----------------------------------------------------------------
    BadCli("cli-mc-out-nodir", _out_nodir, 1, r"--out .*nodir.*does not exist"),
    BadCli("cli-mc-patients-zero", ["montecarlo", "--patients", "0", "--quiet"], 1,
           r"n must be an integer >= 1, got 0"),
    BadCli("cli-mc-workers-zero", ["montecarlo", "--patients", "2", "--workers", "0"], 1,
           r"--workers must be >= 1, got 0"),
    BadCli("cli-mc-workers-and-scheduler", ["montecarlo", "--patients", "2", "--workers", "2",
                                            "--scheduler", "tcp://127.0.0.1:1"], 1,
           r"--workers .* or --scheduler .*not both"),
    BadCli("cli-mc-dispersion-word", ["montecarlo", "--dispersion", "big"], 2,
           r"--dispersion: invalid float value: 'big'"),
    BadCli("cli-mc-dt", ["montecarlo", "--patients", "2", "--dt", "0.3", "--quiet"], 1,
           r"t_final / dt must be a positive integer"),
]
