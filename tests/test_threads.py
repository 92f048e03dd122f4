"""Tests of armctl._threads: patient blocks on threads change no number."""

import multiprocessing
import threading

import numpy as np
import pytest

from armctl import ArmParameters, _threads, kernels, sample_patients
from armctl.integrators import batch_equilibrium, batch_jacobian, etdrk4_coefficients
from armctl.nonlinear import nonlinear_equilibrium
from armctl.trajectory import reference_batch


def test_map_blocks_covers_every_patient_once_in_order(monkeypatch):
    monkeypatch.setattr(_threads, "thread_count", lambda: 2)
    seen = []
    lock = threading.Lock()

    def fn(s):
        with lock:
            seen.extend(range(s.start, s.stop))
        return s.start, s.stop, threading.current_thread().name

    out = _threads.map_blocks(fn, 10, 3)
    assert [(a, b) for a, b, _ in out] == [(0, 3), (3, 6), (6, 9), (9, 10)]
    assert sorted(seen) == list(range(10))
    assert all(name.startswith("armctl-block") for _, _, name in out)
    # Default blocks: n split evenly over the threads.
    assert [(a, b) for a, b, _ in _threads.map_blocks(fn, 7)] == [(0, 4), (4, 7)]


def test_nested_map_blocks_runs_serially_inside_a_block(monkeypatch):
    monkeypatch.setattr(_threads, "thread_count", lambda: 2)

    def inner(s):
        return threading.current_thread().name

    def outer(s):
        return _threads.map_blocks(inner, 4, 1)

    for names in _threads.map_blocks(outer, 2, 1):
        # Still on the outer block's own thread: no second pool task that could deadlock.
        assert len(set(names)) == 1 and names[0].startswith("armctl-block")


def _child(queue):
    queue.put(_threads.thread_count())


def test_worker_processes_use_one_thread():
    ctx = multiprocessing.get_context("fork")
    q = ctx.Queue()
    proc = ctx.Process(target=_child, args=(q,))
    proc.start()
    proc.join(30)
    assert q.get(timeout=5) == 1


@pytest.fixture(scope="module")
def batch():
    p = ArmParameters.thesis()
    s = sample_patients(p, n=37, seed=4)
    q0 = batch_equilibrium(s.params, z0=s.z0)
    return p, s, q0


def test_coefficients_do_not_depend_on_the_threads(batch, monkeypatch):
    _, s, q0 = batch
    x = np.hstack([q0, np.zeros((len(s), 5))]).T
    A = np.ascontiguousarray(np.moveaxis(batch_jacobian(s.params, x), 2, 0))
    monkeypatch.setattr(_threads, "thread_count", lambda: 1)
    one = etdrk4_coefficients(A, 0.008, stride=8, nout=5)
    monkeypatch.setattr(_threads, "thread_count", lambda: 3)
    three = etdrk4_coefficients(A, 0.008, stride=8, nout=5)
    for a, b in zip(one, three, strict=True):
        assert np.array_equal(a, b)
    # And a patient's coefficients are those of the same patient solved alone.
    alone = etdrk4_coefficients(A[5:6], 0.008, stride=8, nout=5)
    for a, b in zip(one, alone, strict=True):
        assert np.array_equal(a[5:6], b)


def test_numpy_twins_do_not_depend_on_the_threads(batch, monkeypatch):
    p, s, q0 = batch
    refs = reference_batch(q0, nonlinear_equilibrium(p))
    t = np.linspace(0.0, 1.0, 501)
    runs = []
    for threads in (1, 2):
        monkeypatch.setattr(_threads, "thread_count", lambda threads=threads: threads)
        pos, applied, needed = kernels.reference_torques(p.to_dict(), s.params, refs, t,
                                                         backend="numpy")
        sim = pos + 1e-3 * np.sin(40 * t) * np.exp(-3 * t)
        stats = kernels.error_statistics(sim, pos, needed - applied, t, 0.02,
                                         backend="numpy")
        runs.append((pos, applied, needed, *stats.values()))
    for a, b in zip(*runs, strict=True):
        assert np.array_equal(a, b, equal_nan=True)


def test_serial_blas_sets_one_thread_and_restores_the_count():
    controls = _threads._blas_controls()
    assert controls, "numpy's and scipy's OpenBLAS were not found"
    before = [get() for _, get in controls]
    with _threads.serial_blas():
        with _threads.serial_blas():      # nested: still one thread
            assert [get() for _, get in controls] == [1] * len(controls)
        assert [get() for _, get in controls] == [1] * len(controls)
    assert [get() for _, get in controls] == before
