"""Many sampled-loop runs at once, each with its own vehicle, gains, hardware and noise.

:func:`simulate_sampled_batch` is the engine of Monte Carlo campaigns and of the
torque-limited basin maps: every scenario of the batch is one trajectory of the sampled
loop (:mod:`pdav.integrate.sampled`, semantics in ``docs/implementation.md``) with its own
parameters, recorded at the shared sample instants ``t_k = k T``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import xarray as xr

from pdav.errors import ParameterError
from pdav.model.params import Scenario
from pdav.so3_array import orthogonality_error

__all__ = ["SampledBatch", "simulate_sampled_batch"]


@dataclass(frozen=True)
class SampledBatch:
    """B runs of the sampled loop recorded at the sample instants (SI units).

    Attributes:
        t: (n+1,) s, ``t_k = k T``.
        Psi: (B, n+1) eq:psi of the true state. e_omega: (B, n+1, 3) rad/s, eq:eo.
        omega: (B, n+1, 3) rad/s, the true body rate. q: (B, n+1, 3) pointing axis ``R e3``.
        u: (B, n, 3) N m, the commands ``u_k``. torque: (B, n, 3) N m, the torque on the
        body at ``t_k`` (after delay and actuator). torque_peak: (B, n, 3) N m, the largest
        ``|torque|`` per axis over each period ``[t_k, t_{k+1}]``.
        orthogonality: (B,) ``max |R^T R - I|_F`` at the end of each run.
        steps_per_sample: RKMK4 steps per period. wall_time: s, compilation excluded.
        steps: (B,) RKMK4 steps each run took (fewer where it stopped being finite).
    """

    t: np.ndarray
    Psi: np.ndarray
    e_omega: np.ndarray
    omega: np.ndarray
    q: np.ndarray
    u: np.ndarray
    torque: np.ndarray
    torque_peak: np.ndarray
    orthogonality: np.ndarray
    steps_per_sample: int
    wall_time: float
    steps: np.ndarray

    @property
    def diverged(self) -> np.ndarray:
        """(B,) whether a run stopped being finite or reached ``Psi >= 1`` (90 deg off)."""
        finite = np.all(np.isfinite(self.Psi), axis=1)
        return ~finite | (np.nanmax(self.Psi, axis=1) >= 1.0)

    def to_xarray(self) -> xr.Dataset:
        n = self.u.shape[1]
        ax = ["x", "y", "z"]
        return xr.Dataset(
            {
                "Psi": (("run", "t"), self.Psi, {"long_name": "pointing error eq:psi", "units": "1"}),
                "e_omega": (("run", "t", "axis"), self.e_omega, {"units": "rad/s"}),
                "omega": (("run", "t", "axis"), self.omega, {"units": "rad/s"}),
                "q": (("run", "t", "axis"), self.q, {"long_name": "pointing axis R e3"}),
                "u": (("run", "t_cmd", "axis"), self.u, {"units": "N m"}),
                "torque": (("run", "t_cmd", "axis"), self.torque, {"units": "N m"}),
                "torque_peak": (("run", "t_cmd", "axis"), self.torque_peak, {"units": "N m"}),
            },
            coords={"t": self.t, "t_cmd": self.t[:n], "axis": ax},
            attrs={"steps_per_sample": self.steps_per_sample},
        )


def _common(scenarios: Sequence[Scenario], duration: float | None) -> tuple[float, float]:
    if len(scenarios) == 0:
        raise ParameterError("scenarios", [], "give at least one scenario")
    if any(sc.implementation is None for sc in scenarios):
        raise ParameterError(
            "[implementation]",
            None,
            "every scenario of a sampled batch needs a sample_rate (add the section)",
        )
    rates = {sc.sampled_implementation.sample_rate for sc in scenarios}
    if len(rates) != 1:
        raise ParameterError(
            "implementation sample_rate", sorted(rates), "must be the same for every scenario of one batch"
        )
    fs = rates.pop()
    T_total = scenarios[0].reference.duration if duration is None else float(duration)
    if not (math.isfinite(T_total) and T_total > 0.0):
        raise ParameterError("duration", duration, "must be positive and finite (s)")
    return fs, T_total


def simulate_sampled_batch(
    scenarios: Sequence[Scenario],
    *,
    duration: float | None = None,
    steps_per_sample: int | None = None,
    progress: Callable[[int], None] | None = None,
    workers: int | None = None,
) -> SampledBatch:
    """Run the sampled loop of every scenario over ``duration`` s (default: the first
    scenario's reference duration).

    Every scenario needs an ``[implementation]`` with the same ``sample_rate``; anything
    else (plant, controller model, gains, reference, initial state, delay, actuator,
    sensors and their seed) may differ from run to run. ``steps_per_sample`` RKMK4 steps
    per period (default: from the first scenario's integrator step, at least 4).
    ``progress(k)`` is called with the number of runs finished. The runs are the compiled
    kernel of :mod:`pdav.integrate.sampled_kernels`, one loop per run with its state in
    registers, on ``workers`` threads (default: the CPUs this process may use).
    """
    from pdav.integrate.sampled_kernels import pack_run, run_packed
    from pdav.integrate.sampled_loop import default_steps_per_sample

    fs, T_total = _common(scenarios, duration)
    m = default_steps_per_sample(scenarios[0]) if steps_per_sample is None else int(steps_per_sample)
    if m < 1:
        raise ParameterError("steps_per_sample", steps_per_sample, "must be a positive integer")
    n = int(math.ceil(T_total * fs - 1e-9))
    rows = [pack_run(sc, n, m) for sc in scenarios]
    tic = time.perf_counter()
    R, w, psi, e_w, u, tau, tpk, _, done = run_packed(rows, n, workers=workers, progress=progress)
    wall = time.perf_counter() - tic
    b = len(rows)
    orth = orthogonality_error(R[:, -1].reshape(b, 3, 3))
    return SampledBatch(
        t=np.arange(n + 1) * scenarios[0].sampled_implementation.period,
        Psi=psi,
        e_omega=e_w,
        omega=w,
        q=R[:, :, 2::3],
        u=u,
        torque=tau,
        torque_peak=tpk,
        orthogonality=orth,
        steps_per_sample=m,
        wall_time=wall,
        steps=np.asarray(done, dtype=np.int64) * m,
    )
