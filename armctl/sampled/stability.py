"""Stability of every patient's sampled-data loop.

A design is made on the nominal arm; each patient is another plant. For
each one the discrete plant of :func:`armctl.sampled.plant.discretize` is
built on the patient's own linearization (at its unforced equilibrium,
:func:`armctl.sampled.plant.patient_linearizations`) and closed with the
nominal law; the patient's loop is stable when every eigenvalue of that
discrete closed loop lies inside the unit circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._display import html_table, text_repr
from .controller import SampledController, check_controller
from .plant import discretize, patient_linearizations

__all__ = ["PatientStability", "patient_plants", "patient_stability"]


@dataclass(frozen=True)
class PatientStability:
    """Spectral radius of each patient's discrete closed loop.

    Attributes
    ----------
    controller : str
    spectral_radius : numpy.ndarray, shape (n,)
        Largest |eigenvalue| [-]; below 1: stable.
    indices : numpy.ndarray, shape (n,)
        Global patient indices.
    """

    controller: str
    spectral_radius: np.ndarray
    indices: np.ndarray

    @property
    def stable(self) -> np.ndarray:
        """True where the patient's loop is stable."""
        return self.spectral_radius < 1.0

    def to_dict(self) -> dict:
        """Counts and the worst radius (JSON-ready)."""
        return {"controller": self.controller, "patients": int(self.stable.size),
                "stable": int(np.sum(self.stable)),
                "max_spectral_radius": float(np.max(self.spectral_radius)),
                "worst_patient": int(self.indices[np.argmax(self.spectral_radius)])}

    def __str__(self) -> str:
        d = self.to_dict()
        return (f"{d['controller']}: {d['stable']}/{d['patients']} patients stable on the "
                f"sampled-data loop; largest |eigenvalue| {d['max_spectral_radius']:.6f} "
                f"(patient {d['worst_patient']})")

    __repr__ = text_repr

    def _repr_html_(self) -> str:
        return html_table(["quantity", "value"], [[k, v] for k, v in self.to_dict().items()],
                          caption="patients' sampled-data loops")


def patient_plants(plant, patients) -> np.ndarray:
    """Each patient's discrete plant ``Φ`` (:func:`armctl.sampled.plant.discretize`).

    Parameters
    ----------
    plant : SampledPlant
        The hardware: sample time, delay, actuator lag.
    patients : PatientSample

    Returns
    -------
    numpy.ndarray, shape (n, nz, nz)
    """
    A, B, _ = patient_linearizations(patients.params)
    return discretize(A, B, plant.actuator.time_constant, plant.sample_time, plant.delay)[0]


def patient_stability(controller: SampledController, patients, *,
                      Phi=None) -> PatientStability:
    """Eigenvalues of every patient's discrete closed loop with ``controller``.

    Parameters
    ----------
    controller : SampledController
    patients : PatientSample
        E.g. ``armctl.sample_patients(p)``: the 1000 ±6 % patients.
    Phi : numpy.ndarray, shape (n, nz, nz), optional
        The patients' discrete plants for the controller's hardware
        (:func:`patient_plants`), when several laws share them.

    Returns
    -------
    PatientStability
    """
    check_controller(controller, patients)
    if Phi is None:
        Phi = patient_plants(controller.plant, patients)
    radius = np.abs(np.linalg.eigvals(controller.closed_loop_matrix(Phi))).max(axis=1)
    return PatientStability(controller=controller.name, spectral_radius=radius,
                            indices=np.asarray(patients.indices))
