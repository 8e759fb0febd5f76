"""The sampled PDAV loop without JAX: its result and ``simulate_sampled``.

What a run of the sampled loop needs before any engine: the static shape of one sample
period (:mod:`pdav.integrate.sampled_layout`, re-exported here), the result type, and the entry point
:func:`simulate_sampled`, which runs the Numba kernel of
:mod:`pdav.integrate.sampled_kernels` (the default) or the JAX ``lax.scan`` of
:mod:`pdav.integrate.sampled` (imported only when asked: importing JAX costs 1-1.5 s, so
``pdav simulate`` on a scenario with hardware imports none). Semantics:
``docs/implementation.md``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from pdav.errors import ParameterError
from pdav.integrate.sampled_layout import (
    SAMPLED_ENGINES,
    HoldLayout,
    SampledEngine,
    actuator_vector,
    default_steps_per_sample,
    hold_layout,
    sensor_vector,
)
from pdav.model.implementation import Implementation
from pdav.model.params import Scenario

__all__ = [
    "HoldLayout",
    "hold_layout",
    "default_steps_per_sample",
    "SampledEngine",
    "SAMPLED_ENGINES",
    "SampledResult",
    "simulate_sampled",
    "actuator_vector",
    "sensor_vector",
]


@dataclass(frozen=True)
class SampledResult:
    """A run of the sampled loop, recorded at the sample instants ``t_k = k T``.

    Attributes:
        t: (n+1,) s. R: (n+1, 3, 3). omega: (n+1, 3) rad/s, true body rate.
        Psi: (n+1,) eq:psi of the true state. e_omega: (n+1, 3) rad/s, true eq:eo.
        u: (n, 3) N m, the command ``u_k`` computed at ``t_k``.
        torque: (n, 3) N m, the torque on the body at ``t_k`` (after actuator and delay).
        torque_peak: (n, 3) N m, the largest ``|torque|`` per axis over ``[t_k, t_{k+1}]``
        (at ``t_k``, ``t_k + f`` or ``t_{k+1}``: the actuator moves monotonically toward
        each held command).
        omega_meas: (n, 3) rad/s, the gyro reading at ``t_k``.
        steps_per_sample, wall_time (s, compilation excluded).
        controller: where eq:u came from: ``pdav`` (the model source), ``c`` or ``c32``
        (the C export compiled in double or float, :mod:`pdav.integrate.c_controller`).
    """

    scenario: Scenario
    t: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    Psi: np.ndarray
    e_omega: np.ndarray
    u: np.ndarray
    torque: np.ndarray
    torque_peak: np.ndarray
    omega_meas: np.ndarray
    steps_per_sample: int
    wall_time: float
    controller: str = "pdav"

    @property
    def diverged(self) -> bool:
        """Whether the state stopped being finite or the pointing error reached ``Psi >= 1``
        (90 degrees off)."""
        return bool(not np.all(np.isfinite(self.Psi)) or np.nanmax(self.Psi) >= 1.0)

    def to_dict(self) -> dict:
        """Summary numbers (JSON-ready)."""
        psi = self.Psi[np.isfinite(self.Psi)]
        return {
            "samples": int(self.t.size - 1),
            "sample_rate_hz": float(self.scenario.sampled_implementation.sample_rate),
            "duration_s": float(self.t[-1]),
            "steps_per_sample": self.steps_per_sample,
            "max_Psi": float(psi.max()) if psi.size else math.nan,
            "final_Psi": float(self.Psi[-1]),
            "max_abs_torque": self.torque_peak.max(axis=0) if self.torque.size else np.zeros(3),
            "diverged": self.diverged,
            "controller": self.controller,
            "wall_time_s": self.wall_time,
        }

    def to_xarray(self):
        import xarray as xr

        n = self.u.shape[0]
        ax = ["x", "y", "z"]
        return xr.Dataset(
            {
                "Psi": (("t",), self.Psi),
                "omega": (("t", "axis"), self.omega),
                "e_omega": (("t", "axis"), self.e_omega),
                "R": (("t", "row", "col"), self.R),
                "u": (("t_cmd", "axis"), self.u),
                "torque": (("t_cmd", "axis"), self.torque),
                "torque_peak": (("t_cmd", "axis"), self.torque_peak),
                "omega_meas": (("t_cmd", "axis"), self.omega_meas),
            },
            coords={"t": self.t, "t_cmd": self.t[:n], "axis": ax},
            attrs={"sample_rate_hz": float(self.scenario.sampled_implementation.sample_rate),
                   "delay_s": float(self.scenario.implementation.delay),
                   "steps_per_sample": self.steps_per_sample},
        )  # fmt: skip


def simulate_sampled(
    sc: Scenario,
    *,
    duration: float | None = None,
    steps_per_sample: int | None = None,
    sample_rate: float | None = None,
    engine: SampledEngine = "numba",
    controller: str = "pdav",
) -> SampledResult:
    """Simulate the sampled loop of ``sc`` over ``duration`` s (default: the reference).

    ``steps_per_sample`` RKMK4 steps per period (default :func:`default_steps_per_sample`);
    ``sample_rate`` (Hz) overrides the scenario's. The run starts with no command in flight
    and the actuator at rest (``z = 0``). ``engine``: ``"numba"`` (the compiled kernel of
    :mod:`pdav.integrate.sampled_kernels`, fast) or ``"jax"`` (the ``lax.scan`` of
    :mod:`pdav.integrate.sampled`, the form that :mod:`pdav.analysis.sampled.sampling`
    differentiates); the two agree to rounding. ``controller``: ``"pdav"`` (eq:u from the
    model source), ``"c"`` or ``"c32"``: the scenario's C export (``pdav export c``) compiled
    in double or float and called at every sample (software in the loop; Numba engine only).
    Raises :class:`ParameterError` without an ``[implementation]`` section.
    """
    impl = sc.implementation
    if impl is None:
        raise ParameterError(
            "[implementation]", None, "the sampled loop needs a sample_rate (add the section)"
        )
    if engine not in SAMPLED_ENGINES:
        raise ParameterError("engine", engine, f"must be one of {', '.join(SAMPLED_ENGINES)}")
    from pdav.integrate.c_controller import CONTROLLER_KINDS

    if controller not in CONTROLLER_KINDS:
        raise ParameterError("controller", controller, f"must be one of {', '.join(CONTROLLER_KINDS)}")
    if controller != "pdav" and engine != "numba":
        raise ParameterError("engine", engine, "the C controller runs in the Numba engine only")
    if sample_rate is not None:
        impl = Implementation(sample_rate=sample_rate, delay=impl.delay)
        sc = _with_implementation(sc, impl)
    T_total = sc.reference.duration if duration is None else float(duration)
    if not (math.isfinite(T_total) and T_total > 0.0):
        raise ParameterError("duration", duration, "must be positive and finite (s)")
    m = default_steps_per_sample(sc) if steps_per_sample is None else int(steps_per_sample)
    n = int(math.ceil(T_total * impl.sample_rate - 1e-9))
    if engine == "numba":
        from pdav.integrate.sampled_kernels import pack_run, run_packed

        kernels, ctrl = None, None  # ctrl: the loaded C library, alive as long as the kernels calling it
        if controller != "pdav":
            from pdav.integrate.c_controller import compile_controller, entry_row
            from pdav.integrate.sampled_kernels import sampled_kernels_with

            ctrl = compile_controller(sc)
            kernels = sampled_kernels_with(controller == "c32")
        row = pack_run(sc, n, m)
        if kernels is not None:  # the law the C export has built in, at its entry point
            assert ctrl is not None
            row.model = entry_row(ctrl, controller == "c32")
            first = pack_run(sc, 1, m)
            first.model = row.model
            # loaded (or compiled) here, on a first row, so that the wall time excludes it
            run_packed([first], 1, workers=1, kernels=kernels)
        tic = time.perf_counter()
        R, w, psi, e_w, u, tau, tpk, w_m, _ = (x[0] for x in run_packed([row], n, workers=1, kernels=kernels))
        wall = time.perf_counter() - tic
        return SampledResult(sc, np.arange(n + 1) * impl.period, R.reshape(n + 1, 3, 3), w, psi, e_w,
                             u, tau, tpk, w_m, m, wall, controller)  # fmt: skip
    from pdav.integrate.sampled import run_jax

    return SampledResult(scenario=sc, steps_per_sample=m, **run_jax(sc, n, hold_layout(impl, sc.actuator, m)))


def _with_implementation(sc: Scenario, impl: Implementation) -> Scenario:
    import dataclasses

    return dataclasses.replace(sc, implementation=impl)
