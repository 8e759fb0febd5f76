"""Closed-loop simulation of a PDAV manoeuvre: the integration and its sampled record.

:func:`simulate` integrates the scenario's closed loop (true plant under eq:u computed from
the controller's model) from its initial state over the whole reference, and returns a
:class:`SimulationResult` with the states at the output sample rate, the control torque
and errors at those samples, and the per-step maxima of the paper's metrics.

``rkmk4`` runs the Numba-compiled fast path (:mod:`pdav.integrate.compiled`);
``adaptive`` runs the diffrax Dopri8 reference (:mod:`pdav.integrate.adaptive`).

The ``rkmk4`` path and the sampled diagnostics import no JAX (parameters packed in NumPy by
:func:`pdav.model.arrays.pack_scenario`, geometry by :mod:`pdav.so3_array` in NumPy):
importing JAX alone takes 1-1.5 s, most of what ``pdav simulate`` took after its run.
"""

from __future__ import annotations

import functools
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pdav import so3_array
from pdav.errors import IntegrationError, ParameterError
from pdav.model.arrays import pack_scenario
from pdav.model.params import Scenario, scenario_dict

__all__ = ["SimulationResult", "simulate", "initial_state", "sample_diagnostics"]

#: ``progress(done, total)`` in simulated seconds.
Progress = Callable[[float, float], None]


@dataclass(frozen=True)
class SimulationResult:  # to_dict of its own: the scenario as the scenario file's dict
    """A sampled closed-loop run. Arrays are NumPy float64; times in s, rates in rad/s.

    Attributes:
        t: sample times (n,), starting at 0.
        R: attitudes (n, 3, 3), body to inertial. omega: body rates (n, 3).
        u: control torque at the samples (n, 3), N m.
        Psi: error function eq:psi (n,). e_omega: eq:eo (n, 3). q, q_d: (n, 3).
        step_max: per-step maxima over each sample interval (n, 6) of ``Psi``,
            ``|e_omega3|``, ``|u1|``, ``|u2|``, ``|u3|``, ``|u|`` (row 0: the initial state).
        steps: integration steps taken. step: fixed step (s; NaN for adaptive).
        wall_time: seconds spent integrating (compilation excluded).
    """

    scenario: Scenario
    t: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    u: np.ndarray
    Psi: np.ndarray
    e_omega: np.ndarray
    q: np.ndarray
    q_d: np.ndarray
    step_max: np.ndarray
    steps: int
    step: float
    wall_time: float
    method: str

    @property
    def orthogonality_error(self) -> float:
        """Max over the samples of ``||R^T R - I||_F``."""
        return float(np.max(so3_array.orthogonality_error(np.asarray(self.R))))

    @functools.cached_property  # computed once: spectra, plots and rates all read it
    def euler(self) -> np.ndarray:
        """Euler 3-1-3 angles ``(phi, theta, psi)`` (n, 3), rad."""
        return so3_array.euler313(np.asarray(self.R))

    @functools.cached_property
    def euler_rates(self) -> np.ndarray:
        """``(phi_dot, theta_dot, psi_dot)`` by eq:omegaeuler (n, 3), rad/s; NaN/inf at sin(theta)=0."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return so3_array.euler313_rates(self.euler, np.asarray(self.omega))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the scenario, the run's settings and figures, every series as lists."""
        series = ("t", "R", "omega", "u", "Psi", "e_omega", "q", "q_d", "step_max")
        return {
            "scenario": scenario_dict(self.scenario),
            "method": self.method,
            "step": self.step,
            "steps": self.steps,
            "wall_time": self.wall_time,
            "orthogonality_error": self.orthogonality_error,
            **{k: np.asarray(getattr(self, k)).tolist() for k in series},
        }

    def to_xarray(self) -> Any:
        """Time series of the run: states, references, errors, torque, Euler angles and
        rates, with units (written as NetCDF by ``pdav simulate --out``)."""
        import json

        import xarray as xr

        from pdav._version import __version__

        with np.errstate(divide="ignore", invalid="ignore"):
            rates = self.euler_rates
        axis = ["1", "2", "3"]

        def var(data, dims, units, long_name):
            return xr.Variable(dims, np.asarray(data), {"units": units, "long_name": long_name})

        ds = xr.Dataset(
            {
                "R": var(self.R, ("time", "row", "col"), "1", "attitude, body to inertial"),
                "omega": var(self.omega, ("time", "axis"), "rad s-1", "body angular velocity"),
                "q": var(self.q, ("time", "axis"), "1", "pointing direction R e3 (inertial)"),
                "q_d": var(self.q_d, ("time", "axis"), "1", "desired pointing direction (inertial)"),
                "u": var(self.u, ("time", "axis"), "N m", "control torque (body)"),
                "Psi_percent": var(
                    100.0 * self.Psi / 2.0, ("time",), "%", "percentage pointing error 100 Psi/2"
                ),
                "e_omega": var(
                    self.e_omega, ("time", "axis"), "rad s-1", "angular velocity error eq:eo (body)"
                ),
                "euler": var(
                    self.euler, ("time", "angle"), "rad", "Euler 3-1-3 angles, R = Rz(phi) Rx(theta) Rz(psi)"
                ),
                "euler_rates": var(rates, ("time", "angle"), "rad s-1", "Euler 3-1-3 rates eq:omegaeuler"),
                "step_max": var(
                    self.step_max, ("time", "metric"), "mixed", "per-step maxima over each sample interval"
                ),  # fmt: skip
            },
            coords={
                "time": ("time", self.t, {"units": "s"}),
                "axis": axis,
                "row": axis,
                "col": axis,
                "angle": ["phi", "theta", "psi"],
                "metric": ["Psi", "abs_e_omega3", "abs_u1", "abs_u2", "abs_u3", "norm_u"],
            },
            attrs={
                "title": "pdav closed-loop PDAV simulation",
                "pdav_version": __version__,
                "method": self.method,
                "step_s": self.step,
                "steps": self.steps,
                "scenario_json": json.dumps(scenario_dict(self.scenario)),
            },
        )
        return ds


def initial_state(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """``(R0, omega0)`` of the scenario; ``omega0`` defaults to ``spin e3``."""
    R0 = so3_array.expm_so3(np.asarray(sc.initial.rotation_vector, dtype=float))
    w0 = sc.initial.omega
    if w0 is None:
        w0 = (0.0, 0.0, sc.reference.spin)
    return R0, np.asarray(w0, dtype=float)


def sample_diagnostics(sc: Scenario, t: np.ndarray, R: np.ndarray, omega: np.ndarray, *, packed=None):
    """Control torque (N m), ``Psi``, ``e_omega`` (rad/s) and ``q_d`` at sampled states.

    Evaluated by the Numba build of the model source (no JAX compilation per call);
    ``packed``: the scenario's :func:`~pdav.model.arrays.pack_scenario`, if the caller has it.
    """
    from pdav.integrate.compiled import diagnostics

    packed = pack_scenario(sc) if packed is None else packed
    return diagnostics(np.asarray(t), np.asarray(R), np.asarray(omega), packed)


def _first_nonfinite(t: np.ndarray, w: np.ndarray) -> float | None:
    bad = ~np.all(np.isfinite(w), axis=-1)
    return float(t[np.argmax(bad)]) if bad.any() else None


def _run_rkmk4(sc: Scenario, packed, R0, w0, n_samples: int, progress: Progress | None):
    from pdav.integrate.compiled import run_chunk

    integ = sc.integrator
    h, sps = integ.step, integ.steps_per_sample
    # compile (or load from Numba's cache) outside the timed region
    run_chunk(0.0, 0, R0.reshape(9), w0, h, 1, 1, *packed)
    n_chunks = max(1, min(50, n_samples // 200))
    bounds = np.linspace(0, n_samples, n_chunks + 1).astype(int)
    Rs, ws, amax = [], [], []
    R, w, wall = R0.reshape(9), w0, 0.0
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        tic = time.perf_counter()
        Rc, wc, ac = run_chunk(0.0, int(a) * sps, R, w, h, int(b - a), sps, *packed)
        wall += time.perf_counter() - tic
        Rs.append(Rc)
        ws.append(wc)
        amax.append(ac)
        if len(wc) < b - a:  # the kernel stops at the first non-finite sample
            break
        R, w = Rc[-1], wc[-1]
        if progress is not None:
            progress(b * sps * h, n_samples * sps * h)
    R_all = np.concatenate(Rs).reshape(-1, 3, 3)
    return R_all, np.concatenate(ws), np.concatenate(amax), len(R_all) * sps, wall


def _run_adaptive(sc: Scenario, la, R0, w0, ts: np.ndarray, progress: Progress | None):
    from pdav.integrate.adaptive import adaptive_flow
    from pdav.model.closed_loop import closed_loop_rhs

    def field(la, t, R, w):
        return closed_loop_rhs(la, t, R, w), None

    tic = time.perf_counter()
    R, w, nsteps = adaptive_flow(field, la, 0.0, R0, w0, ts, rtol=sc.integrator.rtol, atol=sc.integrator.atol)
    wall = time.perf_counter() - tic
    if progress is not None:
        progress(float(ts[-1]), float(ts[-1]))
    return np.asarray(R), np.asarray(w), None, nsteps, wall


def simulate(
    sc: Scenario,
    *,
    duration: float | None = None,
    progress: Progress | None = None,
    loop: Literal["continuous"] | None = None,
) -> SimulationResult:
    """Integrate the continuous closed loop of ``sc`` (the paper's: eq:u applied at every
    instant) over ``duration`` (default: the whole reference).

    A scenario with ``[implementation]`` describes hardware that samples, delays and
    saturates the law; ``pdav simulate`` flies that sampled loop, and so does
    :func:`pdav.simulate_sampled`. Here the hardware sections are not used, and a
    :class:`RuntimeWarning` says so unless ``loop="continuous"`` asks for this loop
    explicitly (issue 27, item 4: a 0.3 N m torque limit was silently ignored).

    Raises :class:`IntegrationError` if the state stops being finite, naming the time.
    """
    if not isinstance(sc, Scenario):
        raise ParameterError(
            "scenario", sc, "must be a pdav Scenario (pdav.load_scenario, pdav.paper_scenario)"
        )
    if loop not in (None, "continuous"):
        raise ParameterError(
            "loop", loop, "must be 'continuous' (for the sampled loop: pdav.simulate_sampled)"
        )
    if loop is None and sc.implementation is not None:
        warnings.warn(
            "this scenario has [implementation]: pdav.simulate integrates the continuous loop and "
            "ignores the hardware sections; pdav.simulate_sampled flies the sampled loop as `pdav "
            "simulate` does (pass loop='continuous' to ask for the continuous one)",
            RuntimeWarning,
            stacklevel=2,
        )
    integ = sc.integrator
    T = sc.reference.duration if duration is None else float(duration)
    if not (math.isfinite(T) and T > 0.0):
        raise IntegrationError(f"duration = {T!r}: must be positive and finite")
    dt_sample = 1.0 / integ.sample_rate
    n_samples = int(math.ceil(T / dt_sample - 1e-9))
    t = np.arange(n_samples + 1) * dt_sample
    R0, w0 = initial_state(sc)
    packed = pack_scenario(sc)  # once: the integrator and the diagnostics share it
    if integ.method == "rkmk4":
        R, w, amax, steps, wall = _run_rkmk4(sc, packed, R0, w0, n_samples, progress)
        step = integ.step
    else:
        from pdav.model.closed_loop import loop_arrays

        R, w, amax, steps, wall = _run_adaptive(sc, loop_arrays(sc), R0, w0, t[1:], progress)
        step = float("nan")
    R = np.concatenate([R0[None], R])
    w = np.concatenate([w0[None], w])
    t = t[: len(w)]
    bad = _first_nonfinite(t, w)
    if bad is not None or not np.all(np.isfinite(R)):
        when = bad if bad is not None else float(t[-1])
        raise IntegrationError(
            f"the state stopped being finite at t = {when:.6g} s; "
            f"try a smaller integrator step (now {integ.step:g} s) or check the gains"
        )
    u, psi, e_w, q_d = sample_diagnostics(sc, t, R, w, packed=packed)
    sample_max = np.column_stack([np.abs(psi), np.abs(e_w[:, 2]), np.abs(u), np.linalg.norm(u, axis=1)])
    if amax is None:
        amax = sample_max
    else:
        amax = np.concatenate([sample_max[:1], amax[: len(t) - 1]])
    return SimulationResult(
        scenario=sc,
        t=t,
        R=R,
        omega=w,
        u=u,
        Psi=psi,
        e_omega=e_w,
        q=R[:, :, 2],
        q_d=q_d,
        step_max=amax,
        steps=int(steps),
        step=step,
        wall_time=wall,
        method=integ.method,
    )
