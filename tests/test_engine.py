"""armctl.Engine: the same results in-process, on local processes and on a Dask cluster."""

from __future__ import annotations

import json
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from armctl import (
    ArmParameters,
    Engine,
    compare_controllers,
    monte_carlo,
    process_pool,
    sensitivity,
)
from armctl._threads import thread_count
from armctl.cli import main

P = ArmParameters.thesis()
SCALED_PARAMETERS = P.model.scaled_parameters
MC = dict(n=6, seed=2, t_final=0.5, histories=True)
#: The numpy path: the same source on every worker with no kernel to compile or load there
#: (tests/test_kernels.py holds the compiled kernels to it).
NP = "numpy"
MC_FIELDS = ("z0", "factors", "status", "simulated", "reference", "torque", "torque_error",
             "final_errors", "final_torque_error", "peak_torque", "settling_time", "overshoot")


@pytest.fixture(scope="module")
def pool():
    with ProcessPoolExecutor(2) as ex:
        yield ex


@pytest.fixture(scope="module")
def dask_client():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        yield client


@pytest.fixture(scope="module")
def executors(pool, dask_client):
    return {"ProcessPoolExecutor(2)": pool, "Dask LocalCluster": dask_client.get_executor()}


# -- identical results whatever the executor ---------------------------------------------
@pytest.fixture(scope="module")
def mc_in_process():
    return monte_carlo(P, **MC, engine=Engine(backend=NP, chunk_size=2))


def test_monte_carlo_is_identical_on_every_executor(mc_in_process, executors):
    for name, ex in executors.items():
        r = monte_carlo(P, **MC, engine=Engine(backend=NP, chunk_size=2, executor=ex))
        for f in MC_FIELDS:
            assert_array_equal(getattr(r, f), getattr(mc_in_process, f), err_msg=f"{name} {f}")
        assert r.settings == mc_in_process.settings, name


def test_patients_are_seeded_one_by_one_so_chunking_does_not_change_them(mc_in_process):
    # Patient i's own generator, SeedSequence(seed).spawn(n)[i] (numpy's documented
    # equivalent of spawn_key=(i,)): 18 factors U(1 - d, 1 + d), then z0 U(0.05, 0.25) m.
    children = np.random.SeedSequence(MC["seed"]).spawn(MC["n"])
    for i, child in enumerate(children):
        rng = np.random.default_rng(child)
        assert_array_equal(mc_in_process.factors[i],
                           rng.uniform(0.94, 1.06, len(SCALED_PARAMETERS)))
        assert mc_in_process.z0[i] == rng.uniform(0.05, 0.25)
    one = monte_carlo(P, **MC, engine=Engine(backend=NP, chunk_size=1))
    assert_array_equal(one.factors, mc_in_process.factors)
    assert_array_equal(one.z0, mc_in_process.z0)


def test_compare_controllers_is_identical_on_every_executor(executors):
    kw = dict(controllers=["lqi"], n=4, seed=1, history_sample=2, sample_time=None)
    ref = compare_controllers(P, **kw, engine=Engine(backend=NP, chunk_size=2))
    for name, ex in executors.items():
        r = compare_controllers(P, **kw, engine=Engine(backend=NP, chunk_size=2, executor=ex))
        # JSON writes each float exactly (repr round-trips), so equal text is equal numbers.
        assert r.to_json() == ref.to_json(), name
        for a, b in zip(r.rows, ref.rows, strict=True):
            assert_array_equal(a.errors_sample, b.errors_sample, err_msg=name)


def test_sensitivity_is_identical_on_every_executor(executors):
    kw = dict(outputs=("equilibrium", "montecarlo"), n=16, seed=3, backend="numpy")
    ref = sensitivity(P, **kw, engine=Engine(backend=NP, chunk_size=96))
    assert ref.evaluations == 16 * (len(SCALED_PARAMETERS) + 2)     # 4 chunks of <= 96
    for name, ex in executors.items():
        r = sensitivity(P, **kw, engine=Engine(backend=NP, chunk_size=96, executor=ex))
        assert r.indices.keys() == ref.indices.keys() and r.constant == ref.constant
        for out, d in ref.indices.items():
            for key, v in d.items():
                assert_array_equal(r.indices[out][key], v, err_msg=f"{name} {out} {key}")


def test_cli_workers_and_scheduler_give_the_in_process_numbers(dask_client, capsys):
    argv = ["montecarlo", "--patients", "4", "--chunk-size", "2", "--t-final", "0.5",
            "--json", "--quiet"]
    out = {}
    for name, extra in (("in-process", ["--workers", "1"]), ("processes", ["--workers", "2"]),
                        ("dask", ["--scheduler", dask_client.cluster.scheduler_address])):
        assert main(argv + extra) == 0
        out[name] = json.loads(capsys.readouterr().out)
    for name in ("processes", "dask"):
        assert out[name]["final_errors"] == out["in-process"]["final_errors"], name
        assert out[name]["counts"] == {"ok": 4, "diverged": 0, "no-equilibrium": 0}


def test_cli_scheduler_without_dask_is_one_clear_line(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert main(["montecarlo", "--patients", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 1
    err = capsys.readouterr().err
    assert "--scheduler needs Dask distributed" in err and "armctl[dask]" in err


# -- Engine.map: order, threads, interrupts ----------------------------------------------
def _slow_square(x):
    time.sleep(0.02 * (4 - x))       # the first task finishes last
    return x * x


def _threads_here(_):
    return thread_count()


def test_map_returns_results_in_task_order_whatever_finishes_first():
    with ThreadPoolExecutor(4) as ex:
        assert Engine(executor=ex).map(_slow_square, range(4)) == [0, 1, 4, 9]
        got = []
        assert Engine(executor=ex).map(_slow_square, range(4),
                                       sink=lambda i, r: got.append((i, r))) is None
    assert sorted(got) == [(0, 0), (1, 1), (2, 4), (3, 9)]
    assert Engine().map(_slow_square, range(4)) == [0, 1, 4, 9]


def test_threads_are_honoured_in_process_and_on_an_executor(pool):
    assert Engine(threads=1).map(_threads_here, [0]) == [1]
    assert Engine(threads=3).map(_threads_here, [0]) == [3]
    assert thread_count() >= 1 and Engine().map(_threads_here, [0]) == [thread_count()]
    # on an executor each task has one thread unless told otherwise
    assert Engine(executor=pool).map(_threads_here, [0, 1]) == [1, 1]
    assert Engine(executor=pool, threads=2).map(_threads_here, [0]) == [2]
    with ThreadPoolExecutor(2) as ex:
        assert Engine(executor=ex).map(_threads_here, [0, 1]) == [1, 1]


def _sleep(x):
    time.sleep(x)
    return x


def test_an_interrupt_cancels_the_rest_and_stops_the_workers_of_a_process_pool():
    procs = []
    with process_pool(2) as ex:
        def interrupt(i, r):
            procs.extend(ex._processes.values())      # the workers, while they run
            raise KeyboardInterrupt

        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            Engine(executor=ex).map(_sleep, [0.05] + [30.0] * 6, sink=interrupt)
        assert len(procs) == 2 and time.monotonic() - t0 < 10.0
        deadline = time.monotonic() + 5.0
        while any(p.is_alive() for p in procs) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(p.is_alive() for p in procs)
    assert not [t for t in threading.enumerate() if t.name.startswith("armctl-block")]


def _fail_on_one(x):
    if x == 1:
        raise ValueError(f"chunk {x} failed")
    return x


def test_an_error_in_a_chunk_is_raised_as_it_is_and_the_pool_stays_usable():
    with process_pool(2) as ex:
        for engine in (Engine(), Engine(executor=ex)):
            with pytest.raises(ValueError, match="chunk 1 failed"):
                engine.map(_fail_on_one, [0, 1, 2])
        assert Engine(executor=ex).map(_fail_on_one, [0, 2]) == [0, 2]


def test_a_shut_down_executor_or_a_closed_dask_client_is_one_clear_error():
    ex = ProcessPoolExecutor(1)
    ex.shutdown()
    with pytest.raises(RuntimeError, match=r"Engine.executor \(ProcessPoolExecutor\) did not "
                       r"accept the tasks; is it shut down"):
        monte_carlo(P, n=2, engine=Engine(backend=NP, executor=ex))
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=":0") as cluster:
        client = distributed.Client(cluster)
        closed = client.get_executor()
        client.close()
    with pytest.raises(RuntimeError, match=r"did not accept the tasks.*ClosedClientError"):
        monte_carlo(P, n=2, engine=Engine(backend=NP, executor=closed))


def test_a_user_executor_is_left_running_after_an_interrupt(pool):
    def interrupt(i, r):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Engine(executor=pool).map(_sleep, [0.0, 0.0], sink=interrupt)
    assert Engine(executor=pool).map(_sleep, [0.0]) == [0.0]   # still usable


# -- validation ----------------------------------------------------------------------------
@pytest.mark.parametrize("kw, exc, match", [
    (dict(executor=5), TypeError, r"executor must be a concurrent.futures.Executor.*int"),
    (dict(backend="gpu"), ValueError, r"backend must be one of .*'gpu'"),
    (dict(threads=0), ValueError, r"threads must be an integer >= 1, got 0"),
    (dict(chunk_size=1.5), ValueError, r"chunk_size must be an integer >= 1, got 1.5"),
    (dict(quiet=None), ValueError, r"quiet must be True or False"),
])
def test_bad_settings_name_the_argument(kw, exc, match):
    with pytest.raises(exc, match=match):
        Engine(**kw)


def test_functions_reject_what_is_not_an_engine():
    for call in (lambda: monte_carlo(P, n=2, engine=4),
                 lambda: compare_controllers(P, ["lqi"], n=2, engine="numba"),
                 lambda: sensitivity(P, n=16, engine={"threads": 1})):
        with pytest.raises(TypeError, match="engine must be an armctl.Engine or None"):
            call()


def test_chunks_cover_every_patient_once():
    assert Engine(chunk_size=4).chunks(10) == [slice(0, 4), slice(4, 8), slice(8, 10)]
    assert Engine().chunks(5) == [slice(0, 5)]
    assert Engine().chunks(0) == [slice(0, 0)]
