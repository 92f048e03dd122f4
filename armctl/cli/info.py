"""``armctl info``: parameters, poles, modes and equilibria."""

from __future__ import annotations

import json

import numpy as np

from . import add_params_option, load_params

__all__ = ["register", "run", "info_dict"]


def register(sub) -> None:
    parser = sub.add_parser(
        "info", help="parameters, poles, modes and equilibria",
        description="Print the parameters with their units, the poles of the linear model "
                    "(eq. 3.50) with their natural frequencies and damping ratios, and the "
                    "static equilibria of the linear and nonlinear models under each z0.")
    add_params_option(parser)
    parser.add_argument("--z0", type=float, nargs="+", default=[0.0, 0.15], metavar="M",
                        help="base excitations for the equilibria [m] (default 0 0.15)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(func=run)


def _nonfinite_paths(x, path="") -> list[str]:
    """Where ``x`` (nested dicts/lists of floats) holds NaN or ±inf, as "a.b[2]" paths."""
    if isinstance(x, dict):
        return [q for k, v in x.items() for q in _nonfinite_paths(v, f"{path}.{k}" if path
                                                                     else str(k))]
    if isinstance(x, (list, tuple)):
        return [q for i, v in enumerate(x) for q in _nonfinite_paths(v, f"{path}[{i}]")]
    if isinstance(x, float) and not np.isfinite(x):
        return [path]
    return []


def info_dict(p, z0s=(0.0, 0.15)) -> dict:
    """Poles, modes [Hz] and equilibria of ``p`` as strict-JSON Python data.

    Non-finite numbers (e.g. the damping ratio of a pole at 0, which is
    undefined) become ``None`` and are listed under ``"nonfinite"``; a pole
    with a positive real part sets ``"stable": false``.
    """
    import control as ct

    from .._io import jsonable
    from ..linear import is_unstable, linear_system
    from ..model import equilibrium
    from ..nonlinear import nonlinear_equilibrium

    dofs = p.model.dofs
    sys = linear_system(p)
    with np.errstate(invalid="ignore", divide="ignore"):  # zeta of a pole at 0: NaN
        wn, zeta, poles = ct.damp(sys, doprint=False)
    eq = []
    for z0 in z0s:
        eq.append({"z0": z0,
                   "linear": dict(zip(dofs, equilibrium(p, z0=z0).tolist(), strict=True)),
                   "nonlinear": dict(zip(dofs, nonlinear_equilibrium(p, z0=z0).tolist(),
                                         strict=True))})
    max_real = float(np.max(np.real(poles)))
    data = {
        "arm": p.model.name,
        "parameters": p.to_dict(),
        "stable": not is_unstable(poles),
        "max_pole_real": max_real,
        "poles": [[float(pole.real), float(pole.imag)] for pole in poles],
        "natural_frequency_hz": (np.asarray(wn) / (2 * np.pi)).tolist(),
        "damping_ratio": np.asarray(zeta).tolist(),
        "equilibria": eq,
    }
    data["nonfinite"] = _nonfinite_paths(data)
    return jsonable(data)


def run(args) -> int:
    from .._validate import MODELS

    p = load_params(args)
    units = p.model.dof_units
    data = info_dict(p, args.z0)
    if args.json:
        print(json.dumps(data, indent=2, allow_nan=False))
        return 0
    print("Parameters")
    print(p.describe())
    print("\nLinear model poles [1/s], natural frequency [Hz], damping ratio [-]")
    for (re, im), f, z in zip(data["poles"], data["natural_frequency_hz"],
                              data["damping_ratio"], strict=True):
        zeta = "undefined" if z is None else f"{z:.4f}"
        print(f"  {re:12.4f} {im:+12.4f}j   {f:9.3f} Hz   zeta = {zeta}")
    if not data["stable"]:
        print(f"  ** UNSTABLE: pole with real part {data['max_pole_real']:+.4g} 1/s **")
    print("\nStatic equilibria (theta measured from theta_nom)")
    header = "  ".join(f"{d + ' [' + u + ']':>14}" for d, u in units.items())
    for e in data["equilibria"]:
        print(f"  z0 = {e['z0']:.4g} m")
        print(f"    {'model':>9}  {header}   theta [deg]")
        for model in MODELS:
            vals = "  ".join(f"{e[model][d]:14.6e}" for d in units)
            print(f"    {model:>9}  {vals}   {np.degrees(e[model]['theta']):10.4f}")
    return 0
