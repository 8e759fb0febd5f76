"""How PDAV is implemented on hardware: sampled controller, actuator and sensors (issue 14).

Three optional scenario sections; left out, the loop is today's ideal continuous one::

    [implementation]  sample_rate (Hz), delay (s)
    [actuator]        torque_limit = [x, y, z] (N m), rate_limit (N m/s), bandwidth_hz (Hz)
    [sensors]         gyro_noise_density (rad/s/sqrt(Hz)), gyro_bias = [x, y, z] (rad/s),
                      gyro_range (rad/s), attitude_noise (rad), seed (integer)

Semantics (``docs/implementation.md``): the controller samples the measured state at
``t_k = k / sample_rate``, evaluates the reference at ``t_k``, computes ``u_k`` by eq:u with
its plant model, and ``u_k`` is the actuator command on ``[t_k + delay, t_{k+1} + delay)``
(zero before the first command arrives). The actuator is a first-order lag per axis whose
rate is limited, ``z_dot = clip(2 pi bandwidth_hz (c - z), -rate_limit, rate_limit)``
(without ``bandwidth_hz``: a pure rate limiter, without both: ``z = c``), and the torque on
the body is ``clip(z, -torque_limit, torque_limit)``: lag, rate limit, saturation, in that
order. The gyro reads ``clip(omega + bias + noise, -gyro_range, gyro_range)`` per axis; the
attitude the controller sees is ``R exp(S(n))``. The noise is drawn by
:func:`noise_samples` (NumPy, from ``seed``) before any integration, so it is the same on
every backend.

Validation follows :mod:`pdav.model.params`: a :class:`ParameterError` naming the field,
the value and the rule.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pdav.errors import ParameterError
from pdav.model.params import MAX_SEED, _nonnegative, _positive, _vector

if TYPE_CHECKING:
    from pdav.model.params import Scenario

__all__ = [
    "Implementation",
    "Actuator",
    "Sensors",
    "MAX_DELAY_PERIODS",
    "max_modelled_rate",
    "MAX_STEPS_PER_SAMPLE",
    "lag_steps",
    "implementation_warnings",
    "noise_samples",
]

#: A delay longer than this many sample periods is refused: the sampled loop then carries
#: that many commands in flight, and a value so large is almost always a unit slip (ms
#: written as s). No flight computer adds more than a few periods of latency.
MAX_DELAY_PERIODS = 8


#: the most RKMK4 steps an analysis takes per sample period to resolve an actuator lag
#: (the exact one-sample map's Jacobian is traced through every step). A lag that needs more
#: is hundreds of times faster than the sample rate: an ideal actuator to the loop.
MAX_STEPS_PER_SAMPLE = 1 << 14


def lag_steps(sample_rate: float, bandwidth_hz: float, h_lag: float) -> int:
    """RKMK4 steps per period that keep ``h 2 pi bandwidth <= h_lag``; a lag that would need
    more than :data:`MAX_STEPS_PER_SAMPLE` is refused with the largest bandwidth that would
    do (issue 27, item 8: 1e12 Hz ran for minutes)."""
    n = math.ceil(2.0 * math.pi * bandwidth_hz / (sample_rate * h_lag))
    if n > MAX_STEPS_PER_SAMPLE:
        top = MAX_STEPS_PER_SAMPLE * h_lag * sample_rate / (2.0 * math.pi)
        raise ParameterError(
            "actuator bandwidth_hz",
            bandwidth_hz,
            f"needs {n:.2g} steps per {sample_rate:.6g} Hz sample; a lag this fast is an ideal "
            f"actuator: remove bandwidth_hz (at most {top:.3g} Hz here)",
        )
    return n


def max_modelled_rate(delay: float) -> float:
    """The highest sample rate (Hz) at which ``delay`` (s) is still at most
    :data:`MAX_DELAY_PERIODS` periods (inf without a delay). An analysis that varies the
    rate with the delay held in seconds stays below it rather than shorten the delay (a
    boundary found with a shortened delay would belong to other hardware; issue 27, item 2).
    """
    return math.inf if delay <= 0.0 else MAX_DELAY_PERIODS / delay * (1.0 - 1e-9)


@dataclass(frozen=True)
class Implementation:
    """The sampled controller: zero-order hold at ``sample_rate`` (Hz), ``delay`` (s, >= 0)."""

    sample_rate: float
    delay: float = 0.0

    def __post_init__(self) -> None:
        fs = _positive("implementation sample_rate", self.sample_rate)
        d = _nonnegative("implementation delay", self.delay)
        if d * fs > MAX_DELAY_PERIODS:
            raise ParameterError(
                "implementation delay",
                self.delay,
                f"is {d * fs:.4g} sample periods; at most {MAX_DELAY_PERIODS} are allowed "
                f"(delay <= {MAX_DELAY_PERIODS / fs:.6g} s at {fs:g} Hz; is it in seconds?)",
            )
        object.__setattr__(self, "sample_rate", fs)
        object.__setattr__(self, "delay", d)

    @property
    def period(self) -> float:
        """The sample period ``T = 1 / sample_rate`` (s)."""
        return 1.0 / self.sample_rate

    @property
    def delay_periods(self) -> tuple[int, float]:
        """``(n, f)`` with ``delay = n T + f``, ``0 <= f < T`` (s); ``f`` below ``1e-9 T`` is 0."""
        T = self.period
        ratio = self.delay / T
        n = math.floor(ratio + 1e-9)
        f = (ratio - n) * T
        return n, (0.0 if f < 1e-9 * T else f)


def _limit(name: str, value: object) -> float | None:
    return None if value is None else _positive(name, value)


@dataclass(frozen=True)
class Actuator:
    """Torque actuator per body axis; ``None`` means no limit (ideal in that respect).

    Attributes:
        torque_limit: saturation ``|tau_i| <= torque_limit_i`` (N m), three positive values.
        rate_limit: ``|dz_i/dt| <= rate_limit`` (N m/s) on the lag's output.
        bandwidth_hz: corner frequency of the first-order lag (Hz), ``tau_c = 1/(2 pi f)``.
    """

    torque_limit: tuple[float, float, float] | None = None
    rate_limit: float | None = None
    bandwidth_hz: float | None = None

    def __post_init__(self) -> None:
        if self.torque_limit is not None:
            lim = _vector("actuator torque_limit", self.torque_limit)
            if min(lim) <= 0.0:
                raise ParameterError(
                    "actuator torque_limit", self.torque_limit, "every component must be positive"
                )
            object.__setattr__(self, "torque_limit", lim)
        object.__setattr__(self, "rate_limit", _limit("actuator rate_limit", self.rate_limit))
        object.__setattr__(self, "bandwidth_hz", _limit("actuator bandwidth_hz", self.bandwidth_hz))

    @property
    def has_memory(self) -> bool:
        """Whether the actuator has a state (a lag or a rate limit)."""
        return self.bandwidth_hz is not None or self.rate_limit is not None


@dataclass(frozen=True)
class Sensors:
    """Gyro and attitude measurement; the defaults are a perfect sensor.

    Attributes:
        gyro_noise_density: white rate noise ``N`` (rad/s/sqrt(Hz)); per sample its standard
            deviation is ``N sqrt(sample_rate)`` per axis (the continuous-to-discrete rule
            ``sigma_d = sigma_c / sqrt(T)`` of IMU models).
        gyro_bias: constant offset per body axis (rad/s).
        gyro_range: full scale (rad/s); the reading is clipped to ``[-range, range]`` per axis.
        attitude_noise: standard deviation per axis (rad) of the rotation vector ``n`` of the
            attitude error, ``R_meas = R exp(S(n))``, drawn anew at every sample.
        seed: seed of the noise generator (NumPy ``default_rng``), a non-negative integer.
    """

    gyro_noise_density: float = 0.0
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_range: float | None = None
    attitude_noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "gyro_noise_density", _nonnegative("sensors gyro_noise_density", self.gyro_noise_density)
        )
        object.__setattr__(self, "gyro_bias", _vector("sensors gyro_bias", self.gyro_bias))
        object.__setattr__(self, "gyro_range", _limit("sensors gyro_range", self.gyro_range))
        object.__setattr__(
            self, "attitude_noise", _nonnegative("sensors attitude_noise", self.attitude_noise)
        )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= MAX_SEED:
            raise ParameterError("sensors seed", seed, "must be an integer from 0 to 2**63 - 1")
        object.__setattr__(self, "seed", int(seed))

    @property
    def noisy(self) -> bool:
        return self.gyro_noise_density > 0.0 or self.attitude_noise > 0.0


def implementation_warnings(sc: Scenario) -> list[str]:
    """Loud warnings about a scenario's hardware, one line each (empty list: nothing to say).

    A gyro range below the spin (or below any component of the initial body rate)
    saturates the gyro: the controller then sees a rate that is not the body's, and the
    spinning equilibrium of the paper does not exist for it.
    """
    out: list[str] = []
    sensors = getattr(sc, "sensors", None)
    if sensors is None or sensors.gyro_range is None:
        return out
    rng = sensors.gyro_range
    spin = abs(sc.reference.spin)
    w0 = sc.initial.omega if sc.initial.omega is not None else (0.0, 0.0, sc.reference.spin)
    peak = max([spin] + [abs(x) for x in w0])
    if peak >= rng:
        out.append(
            f"WARNING: gyro_range = {rng:g} rad/s ({math.degrees(rng):.0f} deg/s) is below the body rate "
            f"{peak:g} rad/s ({math.degrees(peak):.0f} deg/s): the gyro saturates and the controller "
            "sees a clipped rate; choose a gyro with a larger full scale"
        )
    return out


def noise_samples(sensors: Sensors | None, n: int) -> np.ndarray:
    """Standard-normal draws ``(n, 6)`` for samples ``k = 0..n-1``: gyro x, y, z, attitude x, y, z.

    Drawn from ``numpy.random.default_rng(seed)`` in this order, so a run is reproducible
    and every backend gets the same numbers (zeros for a noiseless or absent sensor).
    """
    if sensors is None or not sensors.noisy:
        return np.zeros((n, 6))
    return np.random.default_rng(sensors.seed).standard_normal((n, 6))
