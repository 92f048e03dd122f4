"""Tests of armctl.patients: seeded, chunk-independent random patients."""

import numpy as np
import pytest

from armctl import ArmParameters, sample_patients
from armctl.patients import patient_factors, stack_parameters

#: The thesis arm's scaled parameters: the factors of its patients, in order.
SCALED_PARAMETERS = ArmParameters.thesis().model.scaled_parameters


@pytest.fixture(scope="module")
def p():
    return ArmParameters.thesis()


def test_chunking_does_not_change_patients(p):
    whole = sample_patients(p, n=10, seed=7)
    parts = [sample_patients(p, n=3, seed=7, start=0), sample_patients(p, n=5, seed=7, start=3),
             sample_patients(p, n=2, seed=7, start=8)]
    assert np.array_equal(whole.factors, np.vstack([s.factors for s in parts]))
    assert np.array_equal(whole.z0, np.concatenate([s.z0 for s in parts]))
    assert whole.patients == [q for s in parts for q in s.patients]
    assert whole.indices.tolist() == list(range(10))


def test_patient_i_is_the_ith_spawned_child(p):
    # Independent construction through SeedSequence.spawn.
    d, n = 0.06, 5
    children = np.random.SeedSequence(3).spawn(n)
    s = sample_patients(p, n=n, seed=3, dispersion=d, z0_range=(0.05, 0.25))
    for i, child in enumerate(children):
        rng = np.random.default_rng(child)
        f = rng.uniform(1 - d, 1 + d, len(SCALED_PARAMETERS))
        z = rng.uniform(0.05, 0.25)
        assert np.array_equal(s.factors[i], f)
        assert s.z0[i] == z


def test_scaling_applies_to_design_parameters_lengths_and_inertia(p):
    s = sample_patients(p, n=4, seed=1)
    base = p.to_dict()
    for q, f in zip(s.patients, s.factors, strict=True):
        for name, fac in zip(SCALED_PARAMETERS, f, strict=True):
            assert getattr(q, name) == pytest.approx(base[name] * fac, rel=1e-15)
        assert q.theta_nom == p.theta_nom and q.g == p.g
    assert len(SCALED_PARAMETERS) == 18 and {"L", "Lg", "J"} <= set(SCALED_PARAMETERS)


def test_uniform_distribution_moments(p):
    d = 0.06
    s = sample_patients(p, n=2000, seed=0, dispersion=d)
    f = s.factors.ravel()
    assert f.min() >= 1 - d and f.max() <= 1 + d
    # U(1-d, 1+d): mean 1, std d/sqrt(3); 36 000 draws -> 5-sigma bounds.
    sd = d / np.sqrt(3)
    assert abs(f.mean() - 1) < 5 * sd / np.sqrt(f.size)
    assert f.std() == pytest.approx(sd, rel=0.02)
    assert s.z0.min() >= 0.05 and s.z0.max() <= 0.25
    assert s.z0.mean() == pytest.approx(0.15, abs=5 * 0.2 / np.sqrt(12) / np.sqrt(2000))


def test_normal_distribution_is_truncated_at_three_sigma(p):
    d = 0.05
    s = sample_patients(p, n=2000, seed=0, dispersion=d, distribution="normal")
    x = (s.factors.ravel() - 1) / d
    assert np.abs(x).max() <= 3.0
    # Standard normal truncated at ±3 has std 0.98658...
    assert x.std() == pytest.approx(0.98658, rel=0.02)
    assert abs(x.mean()) < 5 / np.sqrt(x.size)


def test_different_seeds_differ(p):
    a = sample_patients(p, n=3, seed=0)
    b = sample_patients(p, n=3, seed=1)
    assert not np.array_equal(a.factors, b.factors)


def test_zero_dispersion_gives_the_nominal_arm(p):
    s = sample_patients(p, n=3, dispersion=0.0)
    assert all(q == p for q in s.patients)


def test_stack_parameters(p):
    s = sample_patients(p, n=5, seed=2)
    prm = stack_parameters(s.patients)
    assert set(prm) == set(p.to_dict())
    assert prm["k1"].shape == (5,)
    assert np.array_equal(prm["k1"], [q.k1 for q in s.patients])
    with pytest.raises(ValueError, match="empty"):
        stack_parameters([])


@pytest.mark.parametrize("kw, match", [
    (dict(dispersion=1.0), "dispersion"),
    (dict(dispersion=0.4, distribution="normal"), "dispersion"),
    (dict(dispersion=-0.1), "dispersion"),
    (dict(distribution="lognormal"), "distribution"),
    (dict(n=-1), "n must be"),
    (dict(seed=-3), "seed"),
    (dict(z0_range=(0.3, 0.1)), "z0_range"),
    (dict(z0_range=0.1), "z0_range"),
    (dict(start=-1), "start"),
])
def test_bad_input(p, kw, match):
    with pytest.raises(ValueError, match=match):
        sample_patients(p, **kw)


def test_patient_factors_rejects_negative_indices():
    with pytest.raises(ValueError, match="indices"):
        patient_factors(0, [-1])


def test_parameter_arrays_equal_the_objects_bit_for_bit(p):
    from armctl.patients import patient_parameters, unstack_parameters
    s = sample_patients(p, n=6, seed=4)
    base = p.to_dict()
    objects = [p.replace(**{k: base[k] * f for k, f in zip(SCALED_PARAMETERS, row,
                                                             strict=True)})
               for row in s.factors]
    assert s.patients == objects
    assert unstack_parameters(patient_parameters(p, s.factors)) == objects


def test_parameter_arrays_are_validated(p):
    from armctl.patients import patient_parameters
    bad = np.ones((3, len(SCALED_PARAMETERS)))
    bad[1, 4] = -1.0
    with pytest.raises(ValueError, match=rf"patient row 1: {SCALED_PARAMETERS[4]} = "):
        patient_parameters(p, bad)
    with pytest.raises(ValueError, match=r"factors must have shape \(n, 18\)"):
        patient_parameters(p, np.ones((3, 4)))
