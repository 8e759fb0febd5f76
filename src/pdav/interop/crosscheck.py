"""``pdav crosscheck --engine mujoco``: the scenario's closed loop in MuJoCo and in pdav.

MuJoCo integrates the plant of :mod:`pdav.interop.mjcf` (its own inertia from the
parallel-axis theorem, gravity, gyroscopic term and RK4) under eq:u evaluated at every RK4
stage by :class:`pdav.interop.mujoco.PdavController`; pdav runs :func:`pdav.simulate` on the
same scenario. At pdav's sample times both attitudes and rates are compared, and the
tracking maxima of each are computed the same way (pdav's law evaluated at each engine's
sampled states), side by side.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pdav.model.params import Scenario

__all__ = ["Crosscheck", "crosscheck", "ENGINES"]

ENGINES = ("mujoco",)

#: tracking maxima over the samples, per engine: name -> (unit, description)
TRACKING = {
    "max_pointing_error_percent": ("%", "largest Psi% = 100 Psi / 2 (eq:psi)"),
    "max_spin_error": ("rad/s", "largest |e_omega3| (eq:eo)"),
    "max_torque": ("N m", "largest |u| (eq:u)"),
}


@dataclass(frozen=True)
class Crosscheck:
    """One scenario run by pdav and by another engine.

    Attributes:
        engine: ``"mujoco"``; engine_version: its version.
        t: sample times (n,) (s). rotation_difference: largest entry of ``R_engine -
        R_pdav`` at each sample (n,); omega_difference: largest entry of the body-rate
        difference (n,) (rad/s).
        max_rotation_difference, max_omega_difference: their maxima over the samples.
        tracking: ``{"pdav": {...}, engine: {...}}``, the maxima of :data:`TRACKING`.
        orthogonality: ``|R^T R - I|`` at the end, per engine. wall_time: seconds per engine.
        step: the step both took (s); steps: how many.
    """

    engine: str
    engine_version: str
    t: np.ndarray = field(repr=False)
    rotation_difference: np.ndarray = field(repr=False)
    omega_difference: np.ndarray = field(repr=False)
    max_rotation_difference: float
    max_omega_difference: float
    tracking: dict[str, dict[str, float]]
    orthogonality: dict[str, float]
    wall_time: dict[str, float]
    step: float
    steps: int

    def to_dict(self) -> dict[str, Any]:
        return {
            "engine": self.engine,
            "engine_version": self.engine_version,
            "step": self.step,
            "steps": self.steps,
            "samples": int(len(self.t)),
            "duration": float(self.t[-1]) if len(self.t) else 0.0,
            "max_rotation_difference": self.max_rotation_difference,
            "max_omega_difference": self.max_omega_difference,
            "tracking": self.tracking,
            "tracking_units": {k: u for k, (u, _) in TRACKING.items()},
            "orthogonality": self.orthogonality,
            "wall_time": self.wall_time,
        }

    def to_xarray(self):
        import xarray as xr

        return xr.Dataset(
            {
                "rotation_difference": ("t", self.rotation_difference, {"units": "1"}),
                "omega_difference": ("t", self.omega_difference, {"units": "rad/s"}),
            },
            coords={"t": ("t", self.t, {"units": "s"})},
            attrs={"engine": self.engine, "engine_version": self.engine_version, "step_s": self.step},
        )


def _tracking(sc: Scenario, t: np.ndarray, R: np.ndarray, w: np.ndarray) -> dict[str, float]:
    from pdav.integrate.simulate import sample_diagnostics

    u, psi, e_w, _ = sample_diagnostics(sc, t, R, w)
    return {
        # Psi% = 100 Psi / 2, as tracking_summary (Psi ranges over [0, 2])
        "max_pointing_error_percent": float(100.0 * np.max(psi) / 2.0),
        "max_spin_error": float(np.max(np.abs(e_w[:, 2]))),
        "max_torque": float(np.max(np.linalg.norm(u, axis=1))),
    }


def _orthogonality(R: np.ndarray) -> float:
    return float(np.abs(R.T @ R - np.eye(3)).max())


def crosscheck(
    sc: Scenario,
    engine: str = "mujoco",
    *,
    duration: float | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> Crosscheck:
    """Run ``sc`` (over ``duration`` s, default the whole reference) in ``engine`` and in
    pdav at the scenario's step, and compare them at pdav's sample times.

    The scenario's ``[integrator]`` must be the fixed-step ``rkmk4`` (both engines take the
    same step); a sampled-data ``[implementation]`` is not run (MuJoCo's callback is the
    continuous law). ``progress(done_s, total_s)`` is called as MuJoCo advances.
    """
    from pdav.errors import ParameterError
    from pdav.integrate.simulate import simulate
    from pdav.interop.mujoco import PdavController, load_model, require_mujoco

    if engine not in ENGINES:
        raise ParameterError("engine", engine, f"must be one of {', '.join(ENGINES)}")
    if sc.integrator.method != "rkmk4":
        raise ParameterError(
            "integrator method",
            sc.integrator.method,
            "the cross-check takes one fixed step in both: use rkmk4",
        )
    mujoco = require_mujoco()
    ours = simulate(sc, duration=duration, loop="continuous")
    model, data = load_model(sc)
    controller = PdavController(sc, model)
    n = len(ours.t)
    per_sample = int(round(1.0 / (sc.integrator.sample_rate * sc.integrator.step)))
    R = np.empty((n, 3, 3))
    w = np.empty((n, 3))
    body = controller._body
    start = time.perf_counter()
    with controller.installed():
        mujoco.mj_forward(model, data)
        R[0], w[0] = data.xmat[body].reshape(3, 3), data.qvel[:3]
        for i in range(1, n):
            mujoco.mj_step(model, data, nstep=per_sample)
            R[i], w[i] = data.xmat[body].reshape(3, 3), data.qvel[:3]
            if progress is not None and (i % 100 == 0 or i == n - 1):
                progress(float(ours.t[i]), float(ours.t[-1]))
    wall = time.perf_counter() - start
    if not np.allclose(data.time, ours.t[-1], rtol=0, atol=1e-9 + 1e-12 * abs(ours.t[-1])):
        raise AssertionError(f"MuJoCo ended at t = {data.time}, pdav at {ours.t[-1]}")  # pragma: no cover
    dR = np.abs(R - ours.R).reshape(n, 9).max(axis=1)
    dw = np.abs(w - ours.omega).max(axis=1)
    return Crosscheck(
        engine=engine,
        engine_version=str(mujoco.__version__),
        t=ours.t,
        rotation_difference=dR,
        omega_difference=dw,
        max_rotation_difference=float(dR.max()),
        max_omega_difference=float(dw.max()),
        tracking={"pdav": _tracking(sc, ours.t, ours.R, ours.omega), engine: _tracking(sc, ours.t, R, w)},
        orthogonality={"pdav": _orthogonality(ours.R[-1]), engine: _orthogonality(R[-1])},
        wall_time={"pdav": float(ours.wall_time), engine: wall},
        step=float(sc.integrator.step),
        steps=int(ours.steps),
    )
