"""Validated, frozen parameter sets: plant, gains, reference, integrator, scenario.

Every dataclass checks its fields on construction and raises :class:`ParameterError`
naming the field, the value and the rule it broke. The numerical kernels do not take
these objects directly; they take the plain arrays of :mod:`pdav.model.arrays`, so the
validated objects never meet a JAX tracer.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from pdav.errors import ParameterError

if TYPE_CHECKING:  # implementation.py imports this module's validators
    from pdav.model.design_spec import DesignSpec
    from pdav.model.implementation import Actuator, Implementation, Sensors

__all__ = [
    "Plant",
    "PlantParameter",
    "plant_parameters",
    "Gains",
    "Segment",
    "Reference",
    "Integrator",
    "Initial",
    "Scenario",
    "PAPER_INERTIA",
    "InertiaAbout",
    "INERTIA_ABOUT",
    "parallel_axis",
    "IntegratorName",
    "INTEGRATOR_NAMES",
    "integrator_name",
    "check_run_size",
    "check_spin_step",
    "scenario_dict",
    "HARDWARE_SECTIONS",
    "OPTIONAL_SECTIONS",
    "check_hardware_sections",
]

#: eq:Ji, the CAD inertia of the out-runner shell and propeller (kg m^2).
PAPER_INERTIA: tuple[tuple[float, ...], ...] = (
    (3.612e-5, 0.762e-5, 0.0),
    (0.762e-5, 8.709e-5, 0.0),
    (0.0, 0.0, 6.076e-5),
)

#: Where ``[plant] inertia`` is taken: about the pivot (what eq:eom needs) or about the
#: centre of mass (what a CAD tool reports, as for eq:Ji).
InertiaAbout = Literal["pivot", "centre_of_mass"]
INERTIA_ABOUT: tuple[str, ...] = ("pivot", "centre_of_mass")

ReferenceKind = Literal["paper", "consistent"]

#: pdav's one integrator vocabulary: ``rkmk4`` the fixed-step Lie-group Runge-Kutta-Munthe-
#: Kaas method of order 4, ``lgvi`` the forced Lie group variational integrator, ``adaptive``
#: the Dopri8 reference (diffrax). Each analysis accepts the subset it implements.
IntegratorName = Literal["rkmk4", "lgvi", "adaptive"]
INTEGRATOR_NAMES: tuple[str, ...] = ("rkmk4", "lgvi", "adaptive")
#: older spellings still accepted (``rk4`` was the manifold command's name for RKMK4)
INTEGRATOR_ALIASES: dict[str, str] = {"rk4": "rkmk4"}
#: what a scenario's [integrator] method may be (whole runs need the Lie-group RKMK4 or the reference)
IntegratorMethod = Literal["rkmk4", "adaptive"]


def integrator_name(name: str, allowed: tuple[str, ...] = INTEGRATOR_NAMES, what: str = "integrator") -> str:
    """The canonical :data:`IntegratorName` of ``name`` (old spellings mapped), checked
    against ``allowed``; raises :class:`ParameterError` naming the choices otherwise."""
    canon = INTEGRATOR_ALIASES.get(name, name) if isinstance(name, str) else name
    if canon not in allowed:
        raise ParameterError(what, name, "must be one of " + ", ".join(repr(a) for a in allowed))
    return canon


# -- what double precision and this machine can compute (issue 11) ----------------------
#: Largest magnitude of a force, torque, mass, length or acceleration (SI). The closed
#: loop multiplies such values by the inverse inertia and by gains up to ~1e7; past 1e12
#: those products leave the range where float64 keeps the model's small terms.
MAX_MAGNITUDE = 1e12
#: Range of the principal moments of inertia (kg m^2): 1/J times torques of the paper's
#: gains must stay finite and above underflow (1e-300 gives 1e300 before any torque).
INERTIA_RANGE = (1e-12, 1e12)
#: Largest segment angle (deg; 100 turns): sin/cos of larger angles lose digits and no
#: step resolves such a segment.
MAX_ANGLE_DEG = 36_000.0
#: Largest spin (rad/s) and the smallest non-zero one: below it squares underflow and
#: the spin cannot be told from 0.
MAX_SPIN, MIN_SPIN = 1e7, 1e-9
#: Longest duration of a segment or hold (s; about four months).
MAX_DURATION = 1e7
#: seeds are stored with the results (NetCDF attributes, JSON) as 64-bit signed integers
MAX_SEED = 2**63 - 1
#: Most fixed steps of one run, and the fewest over a manoeuvre: fewer than 10 steps do
#: not resolve it (a 1 s step over a 0.05 s manoeuvre is one step with zero torque).
MAX_STEPS, MIN_STEPS = 1e10, 10
#: Bytes a simulation keeps per output sample (measured: SimulationResult.to_xarray, 304 B).
BYTES_PER_SAMPLE = 320
#: A fixed step that turns the body more than this per step (rad) does not resolve the spin.
MAX_TURN_PER_STEP = 0.1


def memory_limit_bytes() -> int:
    """A quarter of this machine's physical memory (what one run may keep)."""
    import os

    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 4
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 4 * 2**30


def _bounded(name: str, value: float, limit: float, unit: str = "") -> float:
    if abs(value) > limit:
        rule = f"magnitude above the limit {limit:g}{unit} (not computable in float64)"
        raise ParameterError(name, value, rule)
    return value


def _finite(name: str, value: object) -> float:
    # a number, not its text or a truth value: float("1e6") and float(True) would pass
    if isinstance(value, (str, bytes, bool, np.bool_)) or isinstance(value, complex):
        raise ParameterError(name, value, "must be a real number")
    try:
        v = float(value)  # type: ignore[arg-type]  # anything float() takes; the rest is refused below
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a real number") from None
    except OverflowError:  # an integer beyond the largest float (a TOML 1e400 written out)
        raise ParameterError(name, value, "must be finite (it exceeds the largest float, 1.8e308)") from None
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be finite")
    return v


def _positive(name: str, value: object) -> float:
    v = _finite(name, value)
    if v <= 0.0:
        raise ParameterError(name, value, "must be positive")
    return v


def _nonnegative(name: str, value: object) -> float:
    v = _finite(name, value)
    if v < 0.0:
        raise ParameterError(name, value, "must be zero or positive")
    return v


def _vector(name: str, value: object, *, nonzero: bool = False) -> tuple[float, float, float]:
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:
        raise ParameterError(name, value, "every component must be finite (below 1.8e308)") from None
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a list of 3 real numbers") from None
    if arr.shape != (3,):
        raise ParameterError(name, value, "must be a list of 3 real numbers")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(name, value, "every component must be finite")
    if nonzero:  # a direction: its length must be positive and finite to normalize it
        with np.errstate(over="ignore"):
            length = np.linalg.norm(arr)
        if not length > 0.0:
            raise ParameterError(name, value, "must be a nonzero vector")
        if not (math.isfinite(length) and np.all(np.isfinite(arr / length))):
            # [1e308, 1e308, 0]: the length overflows, the unit vector would be (0, 0, 0)
            raise ParameterError(name, value, "cannot be normalized (its length overflows); scale it down")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


def _check_inertia(name: str, value: object) -> tuple[tuple[float, ...], ...]:
    try:
        j = np.asarray(value, dtype=float)
    except OverflowError:
        raise ParameterError(name, value, "every entry must be finite (below 1.8e308)") from None
    except (TypeError, ValueError):
        raise ParameterError(name, value, "must be a 3x3 list of numbers") from None
    if j.shape != (3, 3):
        raise ParameterError(name, value, "must be a 3x3 list of numbers")
    if not np.all(np.isfinite(j)):
        raise ParameterError(name, value, "every entry must be finite")
    scale = float(np.max(np.abs(j)))
    if not np.allclose(j, j.T, rtol=0.0, atol=1e-12 * max(scale, 1e-300)):
        raise ParameterError(name, value, "must be symmetric")
    moments = np.linalg.eigvalsh(j)
    if not moments[0] > 0.0:
        raise ParameterError(name, value, "must be positive definite")
    a, b, c = moments
    lo, hi = INERTIA_RANGE
    if a < lo or c > hi:
        raise ParameterError(
            name,
            f"principal moments {a:.3g} to {c:.3g}",
            f"must lie within [{lo:g}, {hi:g}] kg m^2 (computable in float64)",
        )
    if c > a + b + 1e-12 * c:
        raise ParameterError(
            name,
            value,
            f"principal moments {moments.tolist()} violate the triangle inequality "
            "(each must not exceed the sum of the other two)",
        )
    return tuple(tuple(float(x) for x in row) for row in j)


def _check_nonnegative(name: str, value: object) -> float:
    return _bounded(name, _nonnegative(name, value), MAX_MAGNITUDE)


def _check_real(name: str, value: object) -> float:
    return _bounded(name, _finite(name, value), MAX_MAGNITUDE)


def _check_vector(name: str, value: object) -> tuple[float, float, float]:
    v = _vector(name, value)
    _bounded(name, float(np.max(np.abs(v))), MAX_MAGNITUDE)
    return v


def _check_dissipative(name: str, value: object) -> tuple[float, float, float]:
    v = _check_vector(name, value)
    if min(v) < 0.0:
        # a negative coefficient feeds energy into the spin: no bearing does that
        raise ParameterError(name, value, "every coefficient must be zero or positive (friction dissipates)")
    return v


@dataclass(frozen=True)
class PlantParameter:
    """The declaration of one plant parameter, read by everything derived from it.

    The :class:`Plant` dataclass validates with ``check``; :mod:`pdav.model.layout` gives
    each parameter (and each ``derived`` slot) its offset in the flat array the kernels
    read, :func:`pdav.model.arrays.plant_arrays` packs them, the report's parameter table
    prints ``label`` and ``unit``, and Monte Carlo may disperse it as ``plant.<name>``
    when ``dispersible``.

    Attributes:
        label: the report's text, with the paper's symbol.
        unit: SI unit of every component.
        shape: ``()``, ``(3,)`` or ``(3, 3)``.
        check: ``check(name, value)`` returns the normalized value (floats, tuples) or
            raises :class:`ParameterError`.
        dispersible: Monte Carlo may disperse it directly (the inertia is dispersed
            through its principal moments and axes instead).
        derived: more flat slots computed from the value, ``(slot name, function)``, each
            of the parameter's shape (the inertia's inverse).
        flat: what the flat layout holds for it, computed from the whole plant (default: the
            field's value). The inertia's slot holds the pivot inertia :attr:`Plant.J`
            whichever point the scenario gives it about.
    """

    label: str
    unit: str
    shape: tuple[int, ...]
    check: Callable[[str, object], object]
    dispersible: bool = True
    derived: tuple[tuple[str, Callable[[np.ndarray], np.ndarray]], ...] = ()
    flat: Callable[[Plant], object] | None = None

    def value(self, name: str, plant: Plant) -> np.ndarray:
        """The flat value of parameter ``name`` of ``plant`` (float64, the parameter's shape)."""
        v = getattr(plant, name) if self.flat is None else self.flat(plant)
        return np.asarray(v, dtype=float)

    @property
    def size(self) -> int:
        return math.prod(self.shape)


def _parameter(default: Any, **declaration: Any) -> Any:
    """A :class:`Plant` field with its :class:`PlantParameter` declaration."""
    return field(default=default, metadata={"plant": PlantParameter(**declaration)})


@dataclass(frozen=True)
class Plant:
    """The rigid body on its pivot (eq:eom).

    Each field is declared once, with its unit, shape, validation and dispersion
    (:class:`PlantParameter`, :func:`plant_parameters`): a parameter added here reaches the
    scenario file, the flat layout of the kernels, the report and Monte Carlo with no
    other edit; the term that uses it is written in :mod:`pdav.model.equations`.

    Attributes:
        inertia: the inertia in body axes (kg m^2), about the point ``inertia_about`` names;
            symmetric positive definite with principal moments obeying the triangle inequality.
        mass: ``m`` (kg). arm: pivot-to-centre-of-mass distance ``d`` along ``e3`` (m).
        gravity: ``g`` (m/s^2). propeller_torque: drag torque ``M_p`` in body axes (N m).
        thrust: propeller thrust ``F_p`` in body axes (N); it acts at ``d e3``, so only
            its components across ``e3`` give a torque about the pivot.
        friction: viscous bearing friction ``c`` (N m s/rad), body axes: the torque
            ``-diag(c) omega`` (not in the paper; zero by default).
        inertia_about: ``"pivot"`` (the paper's eq:eom) or ``"centre_of_mass"`` (a CAD
            tool's value). Every consumer reads the pivot inertia :attr:`J`; the body must
            be one that can exist: its centre-of-mass inertia :attr:`J_com` is positive
            definite and obeys the triangle inequality.
    """

    inertia: tuple[tuple[float, ...], ...] = _parameter(
        PAPER_INERTIA, label="inertia J (eq:Ji)", unit="kg m^2", shape=(3, 3), check=_check_inertia,
        dispersible=False, derived=(("inertia_inv", np.linalg.inv),), flat=lambda p: p.J,
    )  # fmt: skip
    mass: float = _parameter(0.05, label="mass m", unit="kg", shape=(), check=_check_nonnegative)
    # 1 cm: with eq:Ji about the pivot, m d^2 must stay below 3.123e-5 kg m^2 for the body to
    # exist (docs/design.md item 14a); 5e-6 leaves room for a mismatched model or a dispersed
    # draw to be a body too. The paper gives neither m nor d.
    arm: float = _parameter(
        0.01, label="arm d (pivot to centre of mass along e3)", unit="m", shape=(), check=_check_real
    )
    gravity: float = _parameter(
        9.81, label="gravity g", unit="m/s^2", shape=(), check=_check_real, dispersible=False
    )
    propeller_torque: tuple[float, float, float] = _parameter(
        (0.0, 0.0, 0.0), label="propeller torque M_p (body)", unit="N m", shape=(3,), check=_check_vector
    )
    thrust: tuple[float, float, float] = _parameter(
        (0.0, 0.0, 0.0), label="thrust F_p (body)", unit="N", shape=(3,), check=_check_vector
    )
    friction: tuple[float, float, float] = _parameter(
        (0.0, 0.0, 0.0), label="bearing friction c (body, torque -diag(c) omega)", unit="N m s/rad",
        shape=(3,), check=_check_dissipative,
    )  # fmt: skip

    # not a number of the flat layout: where ``inertia`` is taken
    inertia_about: InertiaAbout = "pivot"

    def __post_init__(self) -> None:
        for name, spec in plant_parameters().items():
            object.__setattr__(self, name, spec.check(name, getattr(self, name)))
        if self.inertia_about not in INERTIA_ABOUT:
            rule = 'must be "pivot" or "centre_of_mass" (the point the inertia is taken about)'
            raise ParameterError("inertia_about", self.inertia_about, rule)
        _check_body(self)

    @property
    def J(self) -> np.ndarray:  # the paper's symbol
        """The inertia about the pivot (kg m^2, body axes): eq:eom's ``J``, read by every
        consumer (integrators, linearization, margins, sampling, exports)."""
        j = np.asarray(self.inertia, dtype=float)
        return j if self.inertia_about == "pivot" else j + parallel_axis(self.mass, self.arm)

    @property
    def J_com(self) -> np.ndarray:
        """The inertia about the centre of mass (kg m^2, body axes): what MJCF's ``<inertial>``
        and a CAD tool hold."""
        j = np.asarray(self.inertia, dtype=float)
        return j if self.inertia_about == "centre_of_mass" else j - parallel_axis(self.mass, self.arm)


def parallel_axis(mass: float, arm: float) -> np.ndarray:
    """``m (d^2 I - d d^T)`` for ``d = arm e3`` (kg m^2): the pivot inertia less the
    centre-of-mass one (the parallel-axis theorem)."""
    return mass * arm**2 * np.diag([1.0, 1.0, 0.0])


def _check_body(p: Plant) -> None:
    """Refuse a plant no real body has: its centre-of-mass inertia must be positive definite
    with principal moments obeying the triangle inequality (the pivot inertia then is too:
    the parallel-axis term is itself a real inertia, of a point mass)."""
    if p.inertia_about == "centre_of_mass":
        return  # inertia is J_com, checked as a real inertia by its own declaration
    j = np.asarray(p.inertia, dtype=float)
    if _is_body(j - parallel_axis(p.mass, p.arm)):
        return
    moments = np.linalg.eigvalsh(p.J_com)
    broken = "is not positive definite" if not moments[0] > 0.0 else "breaks the triangle inequality"
    # kept short: the command line prints one line of at most 200 characters
    raise ParameterError(
        "m d^2",
        float(f"{p.mass * p.arm**2:.6g}"),  # shown as 0.000125, not its last bits
        f"over {_largest_md2(j):.4g} kg m^2, the most this pivot J allows (J_com {broken}); "
        f'lower m or d, or inertia_about = "centre_of_mass"',
    )


def _is_body(j_com: np.ndarray) -> bool:
    a, b, c = np.linalg.eigvalsh(j_com)
    return bool(a > 0.0 and c <= a + b + 1e-12 * c)  # the tolerance of _check_inertia


def _largest_md2(j: np.ndarray) -> float:
    """The largest ``t`` with ``J - t diag(1, 1, 0)`` a real body's inertia (kg m^2), by
    bisection: the in-plane moments fall with ``t`` while the axial one stays (J13 = J23 =
    0), so the set of such ``t`` is an interval from 0."""
    lo, hi = 0.0, float(np.trace(j))
    if not _is_body(j):
        return 0.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _is_body(j - mid * np.diag([1.0, 1.0, 0.0])) else (lo, mid)
    return lo


def plant_parameters() -> dict[str, PlantParameter]:
    """The declarations of :class:`Plant`'s fields, in their order (the flat layout's)."""
    return {f.name: f.metadata["plant"] for f in fields(Plant) if "plant" in f.metadata}


@dataclass(frozen=True)
class Gains:
    """PDAV gains of eq:u, the paper's values by default (eq:gains)."""

    Lambda: float = 25e6  # the paper's symbol
    eta: float = 12e3
    gamma: float = 500.0

    def __post_init__(self) -> None:
        for name in ("Lambda", "eta", "gamma"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))


@dataclass(frozen=True)
class Segment:
    """One rest-to-rest minimum-snap rotation of ``q_d`` about an inertial axis."""

    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    angle_deg: float = 90.0
    duration: float = 2.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "axis", _vector("segment axis", self.axis, nonzero=True))
        angle = _finite("segment angle_deg", self.angle_deg)
        angle = _bounded("segment angle_deg", angle, MAX_ANGLE_DEG, " deg")
        object.__setattr__(self, "angle_deg", angle)
        duration = _positive("segment duration", self.duration)
        object.__setattr__(self, "duration", _bounded("segment duration", duration, MAX_DURATION, " s"))

    @property
    def unit_axis(self) -> np.ndarray:
        a = np.asarray(self.axis)
        return a / np.linalg.norm(a)


PAPER_SEGMENTS = (
    Segment(axis=(1.0, 0.0, 0.0), angle_deg=90.0, duration=2.0),
    Segment(axis=(0.0, 0.0, 1.0), angle_deg=90.0, duration=2.0),
)


@dataclass(frozen=True)
class Reference:
    """The PDAV reference: minimum-snap pointing segments, a final hold and a spin.

    ``kind = "paper"``: ``R_d`` is the pointing rotation alone, ``omega_d = spin e3`` and
    ``omega_d_dot = 0`` (the paper's literal text). ``kind = "consistent"``: ``R_d`` also
    spins about its own ``e3`` so that ``omega_d`` is its true body rate (docs/design.md item 3).
    Units: spin in rad/s, hold in s.
    """

    kind: ReferenceKind = "paper"
    spin: float = 1000.0
    hold: float = 0.5
    segments: tuple[Segment, ...] = PAPER_SEGMENTS

    def __post_init__(self) -> None:
        if self.kind not in ("paper", "consistent"):
            raise ParameterError("reference kind", self.kind, "must be 'paper' or 'consistent'")
        spin = _bounded("spin", _finite("spin", self.spin), MAX_SPIN, " rad/s")
        if 0.0 < abs(spin) < MIN_SPIN:
            raise ParameterError("spin", spin, f"non-zero but below {MIN_SPIN:g} rad/s: give 0 for no spin")
        object.__setattr__(self, "spin", spin)
        hold = _bounded("hold", _nonnegative("hold", self.hold), MAX_DURATION, " s")
        object.__setattr__(self, "hold", hold)
        if isinstance(self.segments, (str, bytes)) or not hasattr(self.segments, "__iter__"):
            raise ParameterError("segments", self.segments, "must be a sequence of Segment (none: ())")
        segs = tuple(self.segments)
        for s in segs:
            if not isinstance(s, Segment):
                raise ParameterError("segments", s, "each segment must be a Segment")
        object.__setattr__(self, "segments", segs)

    @property
    def duration(self) -> float:
        """Total time of the manoeuvre: all segments and the final hold (s)."""
        return sum(s.duration for s in self.segments) + self.hold

    def with_segment_duration(self, duration: float) -> Reference:
        """The same reference with every segment lasting ``duration`` seconds."""
        return replace(self, segments=tuple(replace(s, duration=duration) for s in self.segments))


@dataclass(frozen=True)
class Integrator:
    """Integration settings: method, fixed step (s), output sample rate (Hz).

    ``rkmk4`` is the fixed-step Lie-group Runge-Kutta-Munthe-Kaas method of order 4;
    ``adaptive`` the Dopri8 reference (diffrax, ``rtol``/``atol`` below). The sample
    interval must be a whole number of steps.
    """

    method: IntegratorMethod = "rkmk4"
    step: float = 5e-6
    sample_rate: float = 10_000.0
    rtol: float = 1e-11
    atol: float = 1e-13

    def __post_init__(self) -> None:
        if self.method not in ("rkmk4", "adaptive"):
            raise ParameterError("integrator method", self.method, "must be 'rkmk4' or 'adaptive'")
        object.__setattr__(self, "step", _positive("integrator step", self.step))
        object.__setattr__(self, "sample_rate", _positive("sample_rate", self.sample_rate))
        object.__setattr__(self, "rtol", _positive("rtol", self.rtol))
        object.__setattr__(self, "atol", _positive("atol", self.atol))
        ratio = 1.0 / (self.sample_rate * self.step)
        if ratio < 1.0 - 1e-9:
            raise ParameterError(
                "sample_rate",
                self.sample_rate,
                f"must not exceed 1/step = {1.0 / self.step:g} Hz",
            )
        if abs(ratio - round(ratio)) > 1e-6 * ratio:
            raise ParameterError(
                "sample_rate",
                self.sample_rate,
                f"1/(sample_rate*step) = {ratio:g} must be a whole number of steps",
            )

    @property
    def steps_per_sample(self) -> int:
        return int(round(1.0 / (self.sample_rate * self.step)))


@dataclass(frozen=True)
class Initial:
    """Initial state: attitude as a rotation vector (rad) and body rate (rad/s).

    ``omega = None`` means ``spin e3`` with the reference's spin (the paper's start).
    """

    rotation_vector: tuple[float, float, float] = (0.0, 0.0, 0.0)
    omega: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation_vector", _vector("initial rotation_vector", self.rotation_vector))
        if self.omega is not None:
            object.__setattr__(self, "omega", _vector("initial omega", self.omega))


@dataclass(frozen=True)
class Scenario:
    """Everything one closed-loop run needs. ``controller_model = None`` means the plant."""

    plant: Plant = field(default_factory=Plant)
    gains: Gains = field(default_factory=Gains)
    reference: Reference = field(default_factory=Reference)
    integrator: Integrator = field(default_factory=Integrator)
    initial: Initial = field(default_factory=Initial)
    controller_model: Plant | None = None
    # issue 14 (pdav.model.implementation): None = the ideal continuous loop
    implementation: Implementation | None = None
    actuator: Actuator | None = None
    sensors: Sensors | None = None
    # issue 24 (pdav.model.design_spec): what ``pdav design`` asks of the gains; None = defaults
    design: DesignSpec | None = None

    def __post_init__(self) -> None:
        _check_sections(self)
        check_run_size(self.reference.duration, self.integrator.step, self.integrator.sample_rate)
        check_spin_step(self.reference.spin, self.integrator.step, "integrator step")

    @property
    def controller_plant(self) -> Plant:
        """The plant the controller believes in."""
        return self.plant if self.controller_model is None else self.controller_model

    @property
    def sampled_implementation(self) -> Implementation:
        """The ``[implementation]`` section, for what runs the sampled loop; a clear error
        where the scenario has none (the ideal continuous loop)."""
        if self.implementation is None:
            raise ParameterError(
                "[implementation]", None, "the sampled loop needs a sample_rate (Hz): add the section"
            )
        return self.implementation


def _check_sections(sc: Scenario) -> None:
    """Each section is its own type (a dict or None where one is needed is refused here, not
    deep inside an integrator), and the hardware sections hang together
    (:func:`check_hardware_sections`)."""
    need: dict[str, tuple[type, bool]] = {
        "plant": (Plant, False), "gains": (Gains, False), "reference": (Reference, False),
        "integrator": (Integrator, False), "initial": (Initial, False), "controller_model": (Plant, True),
    }  # fmt: skip
    for name, (cls, optional) in need.items():
        v = getattr(sc, name)
        if not (isinstance(v, cls) or (optional and v is None)):
            what = f"a {cls.__name__}" + (" or None" if optional else "")
            raise ParameterError(name, v, f"must be {what} (pdav.{cls.__name__})")
    # the hardware and design types live in modules that import this one: they are checked
    # by what they are (frozen dataclass instances), not imported here
    for name in OPTIONAL_SECTIONS:
        v = getattr(sc, name)
        if v is not None and not (is_dataclass(v) and not isinstance(v, type)):
            raise ParameterError(
                name, v, "must be that section's pdav type (e.g. pdav.model.implementation) or None"
            )
    check_hardware_sections(sc)


def check_hardware_sections(sc: Scenario) -> None:
    """Cross-section rules: ``[actuator]`` and ``[sensors]`` belong to the sampled loop (the
    gyro is read and the actuator commanded at the sample instants), so each needs
    ``[implementation]``; and its sample rate must give at least one sample within the
    manoeuvre. Raises :class:`ParameterError`."""
    impl = sc.implementation
    for name in ("actuator", "sensors"):
        if getattr(sc, name, None) is not None and impl is None:
            raise ParameterError(
                f"[{name}]", "given", "needs an [implementation] section with sample_rate (the sampled loop)"
            )
    if impl is None:
        return
    T = sc.reference.duration
    # a reference of no duration is the constant one of the flows and linearizations (no
    # sampled run of it is made): the rule is for manoeuvres
    if 0.0 < T < impl.period:
        raise ParameterError(
            "[implementation] sample_rate",
            impl.sample_rate,
            f"gives no sample within the {T:g} s manoeuvre (one every "
            f"{impl.period:.3g} s); raise it above {1.0 / T:.3g} Hz",
        )
    samples = T * impl.sample_rate  # a sampled run keeps every sample: refused before allocating
    limit = min(memory_limit_bytes() // BYTES_PER_SAMPLE, MAX_STEPS)
    if samples > limit:
        raise ParameterError(
            "[implementation] sample_rate",
            impl.sample_rate,
            f"gives {samples:.3g} samples over the {T:g} s manoeuvre; the most a run keeps on this "
            f"machine is {limit:.3g}",
        )


#: the scenario's hardware sections: absent (None) means the ideal continuous loop
HARDWARE_SECTIONS = ("implementation", "actuator", "sensors")
#: every optional section: absent (None) is left out of the scenario's dict and digest
OPTIONAL_SECTIONS = (*HARDWARE_SECTIONS, "design")


def scenario_dict(sc: Scenario) -> dict[str, Any]:
    """A JSON/TOML-ready dict of every parameter of the resolved scenario. What is absent
    (no controller model, the default initial rate, a hardware section not given) is left
    out, so that adding an optional section to pdav leaves existing scenarios' dicts, and
    the digests taken of them, as they were."""
    import dataclasses

    d = dataclasses.asdict(sc)
    if d.get("controller_model") is None:
        d.pop("controller_model", None)
    if d["initial"]["omega"] is None:
        d["initial"].pop("omega")
    for name in OPTIONAL_SECTIONS:
        if d.get(name) is None:
            d.pop(name, None)
    return d


def check_run_size(
    duration: float, step: float, sample_rate: float | None = None, what: str = "manoeuvre"
) -> None:
    """Refuse a run that cannot be computed: too many steps or kept samples for this
    machine, or too few steps to resolve the ``duration`` (s). Nothing is allocated."""
    if duration <= 0.0:
        return
    steps = duration / step
    if steps > MAX_STEPS:
        raise ParameterError(
            "integrator step",
            step,
            f"gives {steps:.3g} steps over the {duration:g} s {what}; the limit is {MAX_STEPS:.0e}",
        )
    if steps < MIN_STEPS:
        raise ParameterError(
            "integrator step",
            step,
            f"gives {steps:.3g} steps over the {duration:g} s {what}; at least {MIN_STEPS} are needed "
            f"(step <= {duration / MIN_STEPS:g} s)",
        )
    if sample_rate is None:
        return
    samples = duration * sample_rate
    if samples < 1.0:
        raise ParameterError("sample_rate", sample_rate, f"gives no sample over the {duration:g} s {what}")
    limit = memory_limit_bytes() // BYTES_PER_SAMPLE
    if samples > limit:
        raise ParameterError(
            "sample_rate",
            sample_rate,
            f"keeps {samples:.3g} samples ({samples * BYTES_PER_SAMPLE / 2**30:.3g} GiB) over the "
            f"{duration:g} s {what}; the limit on this machine is {limit:.3g} (a quarter of its memory)",
        )


def check_spin_step(spin: float, step: float, what: str = "step") -> None:
    """Warn when a fixed ``step`` (s) turns the body by more than
    :data:`MAX_TURN_PER_STEP` rad at ``spin`` (rad/s): the spin is not resolved."""
    import warnings

    turn = abs(spin) * step
    if turn > MAX_TURN_PER_STEP:
        warnings.warn(
            f"{what} {step:g} s turns the body {turn:.3g} rad per step at spin {spin:g} rad/s "
            f"(more than {MAX_TURN_PER_STEP} rad): results will be inaccurate; use a step below "
            f"{MAX_TURN_PER_STEP / abs(spin):.3g} s",
            stacklevel=3,
        )
