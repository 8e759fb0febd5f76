"""A simulation as an xarray Dataset with units and attributes (written as NetCDF)."""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from pdav.integrate.simulate import SimulationResult
from pdav.io.scenario import scenario_to_dict

__all__ = ["simulation_dataset"]


def simulation_dataset(res: SimulationResult) -> xr.Dataset:
    """Time series of a run: states, references, errors, torque, Euler angles and rates."""
    from pdav._version import __version__

    with np.errstate(divide="ignore", invalid="ignore"):
        rates = res.euler_rates
    axis = ["1", "2", "3"]

    def var(data, dims, units, long_name):
        return xr.Variable(dims, np.asarray(data), {"units": units, "long_name": long_name})

    ds = xr.Dataset(
        {
            "R": var(res.R, ("time", "row", "col"), "1", "attitude, body to inertial"),
            "omega": var(res.omega, ("time", "axis"), "rad s-1", "body angular velocity"),
            "q": var(res.q, ("time", "axis"), "1", "pointing direction R e3 (inertial)"),
            "q_d": var(res.q_d, ("time", "axis"), "1", "desired pointing direction (inertial)"),
            "u": var(res.u, ("time", "axis"), "N m", "control torque (body)"),
            "Psi_percent": var(100.0 * res.Psi / 2.0, ("time",), "%", "percentage pointing error 100 Psi/2"),
            "e_omega": var(res.e_omega, ("time", "axis"), "rad s-1", "angular velocity error eq:eo (body)"),
            "euler": var(
                res.euler, ("time", "angle"), "rad", "Euler 3-1-3 angles, R = Rz(phi) Rx(theta) Rz(psi)"
            ),
            "euler_rates": var(rates, ("time", "angle"), "rad s-1", "Euler 3-1-3 rates eq:omegaeuler"),
            "step_max": var(
                res.step_max, ("time", "metric"), "mixed", "per-step maxima over each sample interval"
            ),  # fmt: skip
        },
        coords={
            "time": ("time", res.t, {"units": "s"}),
            "axis": axis,
            "row": axis,
            "col": axis,
            "angle": ["phi", "theta", "psi"],
            "metric": ["Psi", "abs_e_omega3", "abs_u1", "abs_u2", "abs_u3", "norm_u"],
        },
        attrs={
            "title": "pdav closed-loop PDAV simulation",
            "pdav_version": __version__,
            "method": res.method,
            "step_s": res.step,
            "steps": res.steps,
            "scenario_json": json.dumps(scenario_to_dict(res.scenario)),
        },
    )
    return ds
