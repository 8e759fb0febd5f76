"""Dispersions, specification and campaign settings of a Monte Carlo campaign (issue 16).

Three optional tables of a scenario file (or of a campaign file that names a scenario,
see :mod:`pdav.analysis.robustness.montecarlo`); ``docs/montecarlo.md`` has the full semantics::

    [campaign]        scenario (path), samples, seed, duration (s), steps_per_sample,
                      chunk_samples, worst, model = "nominal" | "plant"
    [dispersions]     "plant.inertia_moments" = { distribution = "normal", std = 0.02,
                                                   apply = "relative" }, ...
    [specification]   max_pointing_error_percent, max_pointing_error_deg, max_spin_error
                      (rad/s), spin_error_after (s), max_torque (N m, number or [x, y, z]),
                      max_settling_time (s), settling_threshold_percent

Distributions (``x`` is one draw; ``z`` a standard normal deviate):

- ``normal``: ``x = mean + std z`` (``mean`` default 0);
- ``uniform``: ``x`` uniform on ``[low, high)``;
- ``lognormal``: ``x = median exp(sigma z)`` (``median`` default 1), so ``ln x`` is normal
  with standard deviation ``sigma``.

How a draw changes the nominal value ``v`` (``apply``, required, so that a 2 % inertia
error can never be read as 0.02 kg m^2): ``"offset"`` ``v + x``; ``"relative"``
``v (1 + x)``; ``"factor"`` ``v x``; ``"value"`` ``x`` (the nominal is replaced). A vector
parameter draws each component independently unless ``common = true`` (one draw for all).

Drawing is reproducible whatever the chunking or scheduler: sample ``i`` of a campaign
with seed ``s`` uses ``numpy.random.default_rng(SeedSequence(s, spawn_key=(i,)))`` (the
generator ``SeedSequence(s).spawn`` gives its ``i``-th child), draws the parameters in the
order of :data:`PARAMETERS`, each vector component in order; a draw that gives an
unphysical vehicle (an inertia that is not positive definite or breaks the triangle
inequality, a negative mass or delay, a non-positive gain, bandwidth or limit: any
:class:`ParameterError` of the scenario's own validation) is *redrawn* from the same
stream, and the redraws are counted. The sensor noise seed of sample ``i`` is
``SeedSequence(s, spawn_key=(i, 1)).generate_state(1, uint64)[0]``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pdav.errors import ParameterError, ScenarioError
from pdav.errors import short_repr as _r
from pdav.model.params import MAX_SEED, plant_parameters

__all__ = [
    "Normal",
    "Uniform",
    "LogNormal",
    "Distribution",
    "Dispersion",
    "Specification",
    "CampaignSettings",
    "PARAMETERS",
    "APPLY",
    "MAX_SAMPLES",
    "CAMPAIGN_SECTIONS",
    "parse_dispersions",
    "parse_specification",
    "parse_campaign_settings",
    "check_campaign_tables",
    "sample_rng",
    "noise_seed",
]

#: the tables of a campaign; a scenario file may hold them (the scenario itself ignores them)
CAMPAIGN_SECTIONS = ("campaign", "dispersions", "specification")
APPLY = ("offset", "relative", "factor", "value")
#: most samples of one campaign (the sweep's limit on grid points)
MAX_SAMPLES = 10_000_000
ApplyName = Literal["offset", "relative", "factor", "value"]


def _num(where: str, key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{where} {key} = {_r(v)}: must be a finite number")
    return float(v)


@dataclass(frozen=True)
class Normal:
    """``x = mean + std z``, ``z`` standard normal; ``std >= 0`` (units of the parameter)."""

    std: float
    mean: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.std) and self.std >= 0.0):
            raise ParameterError("normal std", self.std, "must be zero or positive and finite")

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        return self.mean + self.std * rng.standard_normal(size)


@dataclass(frozen=True)
class Uniform:
    """``x`` uniform on ``[low, high)``; ``low <= high``."""

    low: float
    high: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ParameterError("uniform bounds", (self.low, self.high), "need finite low <= high")

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        return rng.uniform(self.low, self.high, size)


@dataclass(frozen=True)
class LogNormal:
    """``x = median exp(sigma z)``: ``ln x`` normal with mean ``ln median``, std ``sigma``."""

    sigma: float
    median: float = 1.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.sigma) and self.sigma >= 0.0):
            raise ParameterError("lognormal sigma", self.sigma, "must be zero or positive and finite")
        if not (math.isfinite(self.median) and self.median > 0.0):
            raise ParameterError("lognormal median", self.median, "must be positive and finite")

    def draw(self, rng: np.random.Generator, size: int) -> np.ndarray:
        return self.median * np.exp(self.sigma * rng.standard_normal(size))


Distribution = Normal | Uniform | LogNormal
_DISTRIBUTIONS: dict[str, tuple[type, tuple[str, ...], tuple[str, ...]]] = {
    # name -> (class, required keys, optional keys)
    "normal": (Normal, ("std",), ("mean",)),
    "uniform": (Uniform, ("low", "high"), ()),
    "lognormal": (LogNormal, ("sigma",), ("median",)),
}


@dataclass(frozen=True)
class ParameterInfo:
    """A dispersible parameter: its size (1 or 3 components), unit and what it is."""

    size: int
    unit: str
    text: str


def _plant_parameters() -> dict[str, ParameterInfo]:
    """The plant's dispersible parameters, from their one declaration (:class:`Plant`)."""
    return {
        f"plant.{name}": ParameterInfo(spec.size, spec.unit, spec.label)
        for name, spec in plant_parameters().items()
        if spec.dispersible
    }


#: What can be dispersed, in the order the draws are made. Draws follow this order among
#: the dispersed parameters only, so a new entry anywhere leaves every existing campaign's
#: draws as they were; reordering existing entries would not (the plant's come in its
#: declaration's order, after the inertia's).
PARAMETERS: dict[str, ParameterInfo] = {
    "plant.inertia_moments": ParameterInfo(3, "kg m^2", "principal moments of J (in the order of eigh)"),
    "plant.inertia_tilt": ParameterInfo(3, "rad", "rotation vector tilting J's principal axes"),
    **_plant_parameters(),
    "model.inertia_error": ParameterInfo(1, "1", "controller model J = (1 + e) J (Mismatch)"),
    "model.asymmetry_error": ParameterInfo(1, "1", "controller model in-plane asymmetry error (Mismatch)"),
    "model.arm_offset": ParameterInfo(1, "m", "controller model centre-of-mass error (Mismatch)"),
    "gains.Lambda": ParameterInfo(1, "1/s^2", "gain Lambda of eq:u"),
    "gains.eta": ParameterInfo(1, "1/s", "gain eta of eq:u"),
    "gains.gamma": ParameterInfo(1, "1/s", "gain gamma of eq:u"),
    "initial.rotation_vector": ParameterInfo(3, "rad", "initial attitude (rotation vector)"),
    "initial.omega": ParameterInfo(3, "rad/s", "initial body rate"),
    "sensors.gyro_noise_density": ParameterInfo(1, "rad/s/sqrt(Hz)", "gyro white-noise density"),
    "sensors.gyro_bias": ParameterInfo(3, "rad/s", "gyro bias, body axes"),
    "sensors.attitude_noise": ParameterInfo(1, "rad", "attitude noise per sample"),
    "implementation.delay": ParameterInfo(1, "s", "computation/transport delay"),
    "actuator.bandwidth_hz": ParameterInfo(1, "Hz", "actuator lag corner frequency"),
    "actuator.rate_limit": ParameterInfo(1, "N m/s", "actuator rate limit"),
    "actuator.torque_limit": ParameterInfo(3, "N m", "actuator torque limit per axis"),
}


@dataclass(frozen=True)
class Dispersion:
    """One dispersed parameter: ``value = apply(nominal, x)`` with ``x`` drawn from
    ``distribution``; ``common``: one draw for every component of a vector."""

    parameter: str
    distribution: Distribution
    apply: ApplyName
    common: bool = False

    @property
    def size(self) -> int:
        return PARAMETERS[self.parameter].size

    @property
    def columns(self) -> tuple[str, ...]:
        """The names of the recorded values: one per component (``name[0]`` ...), one if common."""
        if self.size == 1 or self.common:
            return (self.parameter,)
        return tuple(f"{self.parameter}[{i}]" for i in range(self.size))

    def draw(self, rng: np.random.Generator) -> np.ndarray:
        """``x`` for every component (shape (size,))."""
        x = self.distribution.draw(rng, 1 if self.common else self.size)
        return np.broadcast_to(x, (self.size,)).astype(float) if self.common else x

    def applied(self, nominal: np.ndarray | None, x: np.ndarray) -> np.ndarray:
        """The dispersed value from the nominal one (``None``: the scenario has none)."""
        if self.apply == "value":
            return np.array(x, dtype=float)
        v = np.asarray(nominal, dtype=float)
        if self.apply == "offset":
            return v + x
        if self.apply == "relative":
            return v * (1.0 + x)
        return v * x


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"plant": {"mass": {...}}}`` (a TOML ``plant.mass = {...}`` key) -> ``{"plant.mass": {...}}``."""
    out: dict[str, Any] = {}
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and "distribution" not in value and name not in PARAMETERS:
            out.update(_flatten(value, name + "."))
        else:
            out[name] = value
    return out


def _dispersion(name: str, spec: object) -> Dispersion:
    where = f"[dispersions] {name!r}"
    if name not in PARAMETERS:
        section = name.split(".", 1)[0]
        same = [p.split(".", 1)[1] for p in PARAMETERS if p.startswith(section + ".")]
        sections = sorted({p.split(".", 1)[0] for p in PARAMETERS})
        where_known = f"in {section}.: {', '.join(same)}" if same else f"sections: {', '.join(sections)}"
        raise ScenarioError(f"[dispersions] unknown parameter {_r(name)}; dispersible {where_known}")
    if not isinstance(spec, dict):
        raise ScenarioError(f"{where} must be a table {{ distribution = ..., apply = ..., ... }}")
    dist = spec.get("distribution")
    if dist not in _DISTRIBUTIONS:
        raise ScenarioError(f"{where} distribution = {_r(dist)}; known: {', '.join(_DISTRIBUTIONS)}")
    cls, required, optional = _DISTRIBUTIONS[dist]
    apply = spec.get("apply")
    if apply not in APPLY:
        raise ScenarioError(
            f"{where} apply = {_r(apply)}: give one of {', '.join(APPLY)} (offset: v + x, "
            "relative: v (1 + x), factor: v x, value: x)"
        )
    common = spec.get("common", False)
    if not isinstance(common, bool):
        raise ScenarioError(f"{where} common = {_r(common)}: must be true or false")
    known = {"distribution", "apply", "common", *required, *optional}
    for key in spec:
        if key not in known:
            raise ScenarioError(f"{where} unknown key {_r(key)}; {dist} takes: {', '.join(sorted(known))}")
    for key in required:
        if key not in spec:
            raise ScenarioError(f"{where} {dist} needs {' and '.join(required)}")
    kwargs = {k: _num(where, k, spec[k]) for k in (*required, *optional) if k in spec}
    try:
        d = cls(**kwargs)
    except ParameterError as e:
        raise ScenarioError(f"{where} {e}") from None
    if PARAMETERS[name].size == 1 and common:
        raise ScenarioError(f"{where} common = true: {name} is a single number, not a vector")
    return Dispersion(parameter=name, distribution=d, apply=apply, common=common)


def parse_dispersions(table: object) -> tuple[Dispersion, ...]:
    """The ``[dispersions]`` table, checked entry by entry, in the order of :data:`PARAMETERS`."""
    if not isinstance(table, dict):
        raise ScenarioError(
            "[dispersions] must be a table of parameter = { distribution = ..., apply = ... }"
        )
    flat = _flatten(table)
    out = {name: _dispersion(name, spec) for name, spec in flat.items()}
    return tuple(out[name] for name in PARAMETERS if name in out)


@dataclass(frozen=True)
class Specification:
    """Limits a run must meet (``None``: no such criterion); SI units.

    Attributes:
        max_pointing_error_percent: limit on ``max_t Psi%``, ``Psi% = 100 Psi / 2`` (eq:psi;
            the paper's percentage, 100 % at 180 degrees).
        max_pointing_error_deg: limit on the largest angle between ``q`` and ``q_d`` (deg).
        max_spin_error: limit on ``max |e_omega3|`` (rad/s, eq:eo) over ``t >= spin_error_after``.
        max_torque: limit per body axis on the peak applied torque ``max_t |tau_i|`` (N m).
        max_settling_time: limit on the settling time (s): the first sample instant after
            which ``Psi%`` stays at or below ``settling_threshold_percent``.
    """

    max_pointing_error_percent: float | None = None
    max_pointing_error_deg: float | None = None
    max_spin_error: float | None = None
    spin_error_after: float = 0.0
    max_torque: tuple[float, float, float] | None = None
    max_settling_time: float | None = None
    settling_threshold_percent: float | None = None

    @property
    def criteria(self) -> tuple[str, ...]:
        """The names of the criteria given (the metric each limits)."""
        names = {
            "pointing_error_percent": self.max_pointing_error_percent,
            "pointing_error_deg": self.max_pointing_error_deg,
            "spin_error": self.max_spin_error,
            "torque": self.max_torque,
            "settling_time": self.max_settling_time,
        }
        return tuple(k for k, v in names.items() if v is not None)

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items() if v is not None}


def parse_specification(table: object) -> Specification:
    """The ``[specification]`` table (at least one limit)."""
    where = "[specification]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table of limits")
    known = {f.name for f in dataclasses.fields(Specification)}
    kw: dict[str, Any] = {}
    for key, v in table.items():
        if key not in known:
            raise ScenarioError(f"{where} unknown key {_r(key)}; known keys: {', '.join(sorted(known))}")
        if key == "max_torque":
            vals = v if isinstance(v, list) else [v]
            if len(vals) not in (1, 3):
                raise ScenarioError(f"{where} max_torque = {_r(v)}: a number or a list of 3 numbers (N m)")
            lim = [_num(where, key, x) for x in vals]
            if min(lim) <= 0:
                raise ScenarioError(f"{where} max_torque = {_r(v)}: every limit must be positive (N m)")
            kw[key] = tuple(lim * 3) if len(lim) == 1 else tuple(lim)
            continue
        x = _num(where, key, v)
        if key == "spin_error_after" and x < 0:
            raise ScenarioError(f"{where} spin_error_after = {_r(v)}: must be zero or positive (s)")
        if key != "spin_error_after" and x <= 0:
            raise ScenarioError(f"{where} {key} = {_r(v)}: must be positive")
        kw[key] = x
    spec = Specification(**kw)
    if (spec.max_settling_time is None) != (spec.settling_threshold_percent is None):
        raise ScenarioError(
            f"{where} max_settling_time and settling_threshold_percent go together (give both or neither)"
        )
    if not spec.criteria:
        raise ScenarioError(f"{where} gives no limit; give at least one of {', '.join(sorted(known))}")
    return spec


@dataclass(frozen=True)
class CampaignSettings:
    """The ``[campaign]`` table. ``scenario``: a scenario file the campaign builds on
    (relative to the campaign file); ``samples``, ``seed``: the draw; ``duration`` (s,
    default: the manoeuvre); ``steps_per_sample`` (RKMK4 steps per sample period of the
    sampled loop, default: from the integrator step); ``chunk_samples``: samples per
    stored chunk (the unit of resumption and of Dask tasks); ``worst``: how many worst
    samples to keep as scenario files; ``model``: what the controller believes,
    ``"nominal"`` (the scenario's model: the build differs from the design) or
    ``"plant"`` (the dispersed plant itself; ``model.*`` dispersions then err from it)."""

    scenario: str | None = None
    samples: int = 100
    seed: int = 0
    duration: float | None = None
    steps_per_sample: int | None = None
    chunk_samples: int = 16
    worst: int = 5
    model: Literal["nominal", "plant"] = "nominal"

    def __post_init__(self) -> None:
        # checked here, whatever sets it (the file, --seed, dataclasses.replace), so that a
        # campaign never runs to its end only to fail writing the seed (issue 27, item 11)
        s = self.seed
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or not 0 <= s <= MAX_SEED:
            raise ScenarioError(f"[campaign] seed = {_r(s)}: must be an integer from 0 to 2**63 - 1")


def _int(where: str, key: str, v: object, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ScenarioError(f"{where} {key} = {_r(v)}: must be an integer >= {low}")
    return v


def parse_campaign_settings(table: object) -> CampaignSettings:
    """The ``[campaign]`` table (every key optional)."""
    where = "[campaign]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table of settings")
    known = {f.name for f in dataclasses.fields(CampaignSettings)}
    kw: dict[str, Any] = {}
    for key, v in table.items():
        if key not in known:
            raise ScenarioError(f"{where} unknown key {_r(key)}; known keys: {', '.join(sorted(known))}")
        if key == "scenario":
            if not isinstance(v, str) or not v:
                raise ScenarioError(f"{where} scenario = {_r(v)}: must be a path (a string)")
            kw[key] = v
        elif key == "model":
            if v not in ("nominal", "plant"):
                raise ScenarioError(f"{where} model = {_r(v)}: must be 'nominal' or 'plant'")
            kw[key] = v
        elif key == "duration":
            x = _num(where, key, v)
            if x <= 0:
                raise ScenarioError(f"{where} duration = {_r(v)}: must be positive (s)")
            kw[key] = x
        else:
            low = {"samples": 1, "seed": 0, "steps_per_sample": 1, "chunk_samples": 1, "worst": 0}[key]
            kw[key] = _int(where, key, v, low)
            if key in ("samples", "worst", "chunk_samples") and v > MAX_SAMPLES:
                raise ScenarioError(f"{where} {key} = {v}: at most {MAX_SAMPLES:.0e}")
    return CampaignSettings(**kw)


def check_campaign_tables(data: Mapping[str, Any]) -> None:
    """Validate whichever campaign tables ``data`` (a parsed TOML document) holds;
    :func:`pdav.io.scenario.parse_scenario` calls it so that every command reading a
    scenario file refuses a bad ``[dispersions]`` with one line."""
    if "campaign" in data:
        parse_campaign_settings(data["campaign"])
    if "dispersions" in data:
        parse_dispersions(data["dispersions"])
    if "specification" in data:
        parse_specification(data["specification"])


def sample_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of sample ``index`` of a campaign with ``seed``: the ``index``-th child
    of ``SeedSequence(seed)`` (what ``SeedSequence(seed).spawn`` would give), independent
    of how samples are grouped into chunks or workers."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))


def noise_seed(seed: int, index: int) -> int:
    """The sensor noise seed of sample ``index`` (a non-negative integer for
    :class:`pdav.model.implementation.Sensors`), from its own child sequence."""
    ss = np.random.SeedSequence(seed, spawn_key=(index, 1))
    # 63 bits: a worst sample's scenario file must hold it as a TOML integer (int64)
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
