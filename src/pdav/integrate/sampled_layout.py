"""The static shape of one period of the sampled loop, and its hardware as the kernels read it.

Shared by the three modules of the sampled loop (the front :mod:`pdav.integrate.sampled_loop`,
the Numba kernels of :mod:`pdav.integrate.sampled_kernels`, the JAX form of
:mod:`pdav.integrate.sampled`), so that none of them imports another for it. No JAX.
"""

from __future__ import annotations

import math
from typing import Literal, NamedTuple

import numpy as np

from pdav.errors import ParameterError
from pdav.model.implementation import Actuator, Implementation, Sensors
from pdav.model.params import Scenario

__all__ = [
    "HoldLayout",
    "hold_layout",
    "default_steps_per_sample",
    "SampledEngine",
    "SAMPLED_ENGINES",
    "actuator_vector",
    "sensor_vector",
]


class HoldLayout(NamedTuple):
    """The static shape of one sample period (hashable: a jit static argument).

    ``lag``/``rate``: whether the actuator has a lag / a rate limit; ``n_buffer``: commands
    in flight, ``ceil(delay / T)``; ``split``: whether the delay's fraction ``f`` of a
    period is nonzero (two sub-intervals); ``m1``, ``m2``: RKMK4 steps on ``[0, f)`` and on
    ``[f, T)`` (``m1 = 0`` without a split).
    """

    lag: bool
    rate: bool
    n_buffer: int
    split: bool
    m1: int
    m2: int

    @property
    def memory(self) -> bool:
        """Whether the actuator has a state ``z``."""
        return self.lag or self.rate


def hold_layout(
    impl: Implementation, act: Actuator | None, steps: int, *, lag: bool | None = None
) -> HoldLayout:
    """The :class:`HoldLayout` for ``impl`` and ``act`` with ``steps`` RKMK4 steps per period.

    The steps are shared between the two sub-intervals in proportion to their lengths (at
    least one each), so the step is about ``T / steps`` throughout.
    """
    if steps < 1:
        raise ParameterError("steps per sample", steps, "must be a positive integer")
    n, f = impl.delay_periods
    split = f > 0.0
    n_buffer = n + 1 if split else n
    has_lag = (act is not None and act.bandwidth_hz is not None) if lag is None else lag
    has_rate = act is not None and act.rate_limit is not None
    if split:
        m1 = min(steps - 1, max(1, round(steps * f / impl.period))) if steps > 1 else 1
        m2 = max(1, steps - m1)
    else:
        m1, m2 = 0, steps
    return HoldLayout(has_lag, has_rate, n_buffer, split, m1, m2)


def actuator_vector(act: Actuator | None, bandwidth_hz: float | None = None) -> np.ndarray:
    """The actuator as the kernels read it: ``(w_b, rate, limit_x, limit_y, limit_z)`` (rad/s,
    N m/s, N m; ``inf`` where the scenario sets no limit; ``None``: ideal). ``bandwidth_hz``
    overrides its lag."""
    inf = math.inf
    bw = (None if act is None else act.bandwidth_hz) if bandwidth_hz is None else bandwidth_hz
    rate = None if act is None else act.rate_limit
    limit = None if act is None else act.torque_limit
    return np.array([
        inf if bw is None else 2.0 * math.pi * bw,
        inf if rate is None else rate,
        *((inf, inf, inf) if limit is None else limit),
    ])  # fmt: skip


def sensor_vector(sens: Sensors | None, sample_rate: float) -> np.ndarray:
    """The sensors as the kernels read them: ``(bias_x, bias_y, bias_z, sigma_gyro, range,
    sigma_attitude)`` (rad/s, rad); ``sigma_gyro`` is the density times ``sqrt(sample_rate)``
    (the per-sample standard deviation); ``None``: a perfect sensor."""
    sens = Sensors() if sens is None else sens
    rng = math.inf if sens.gyro_range is None else sens.gyro_range
    sigma = sens.gyro_noise_density * math.sqrt(sample_rate)
    return np.array([*sens.gyro_bias, sigma, rng, sens.attitude_noise])


#: Engines of :func:`simulate_sampled`.
SampledEngine = Literal["numba", "jax"]
SAMPLED_ENGINES: tuple[str, ...] = ("numba", "jax")


def default_steps_per_sample(sc: Scenario) -> int:
    """RKMK4 steps per sample period: ``ceil(T / integrator.step)``, at least 4."""
    return max(4, math.ceil(sc.sampled_implementation.period / sc.integrator.step - 1e-9))
