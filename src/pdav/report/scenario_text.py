"""The report's words for a scenario: its parameters with units, how it differs from the
paper's, the "Shown by" commands that reproduce a result, and equation numbers.

Which paper comparisons apply: every study declares the parameter groups its numbers
depend on (:data:`DEPENDS`); the paper's printed values are put beside pdav's only where
the scenario agrees with the paper's in all of them. The closed loop with a perfect
controller model does not depend on the plant (eq:u cancels it exactly, eq:cld), so the
linearization, the frequency estimate and the flows near the equilibria depend on the
gains, the spin and whether the controller's model is the plant; the tracking run depends
on everything.
"""

from __future__ import annotations

import dataclasses
import shlex
from collections.abc import Callable, Iterable
from functools import lru_cache
from typing import Any

from pdav.io.scenario import ScenarioSource
from pdav.model.params import Plant, Scenario, plant_parameters

__all__ = [
    "GROUPS",
    "DEPENDS",
    "differences",
    "paper_applies",
    "banner",
    "parameter_rows",
    "scenario_toml",
    "Commands",
    "eq",
    "describe_manoeuvre",
]

#: parameter groups, in the order the parameters table lists them
GROUPS = ("plant", "controller model", "gains", "spin", "manoeuvre", "integrator", "initial state")

#: the groups each quantity's value depends on
DEPENDS: dict[str, tuple[str, ...]] = {
    "tracking": GROUPS,
    "linearization": ("gains", "spin", "controller model"),
    "estimate": ("gains", "spin", "controller model"),
    "flows": ("gains", "spin", "controller model", "integrator"),
}


@lru_cache(maxsize=1)
def _paper() -> Scenario:
    from pdav.io.scenario import paper_scenario

    return paper_scenario()


def _group_values(sc: Scenario) -> dict[str, object]:
    ref = sc.reference
    return {
        "plant": sc.plant,
        "controller model": sc.controller_plant,
        "gains": sc.gains,
        "spin": ref.spin,
        "manoeuvre": (ref.kind, ref.hold, ref.segments),
        "integrator": sc.integrator,
        "initial state": (sc.initial.rotation_vector, _initial_omega(sc)),
    }


def _initial_omega(sc: Scenario) -> tuple[float, float, float]:
    return sc.initial.omega if sc.initial.omega is not None else (0.0, 0.0, float(sc.reference.spin))


def differences(sc: Scenario) -> tuple[str, ...]:
    """The groups of :data:`GROUPS` in which ``sc`` differs from the paper's scenario."""
    mine, paper = _group_values(sc), _group_values(_paper())
    out = [g for g in GROUPS if mine[g] != paper[g]]
    if "controller model" in out and sc.controller_model is None and "plant" in out:
        out.remove("controller model")  # the controller knows the plant, as in the paper
    return tuple(out)


def paper_applies(sc: Scenario, quantity: str) -> bool:
    """Whether the paper's printed values apply to ``quantity`` (a :data:`DEPENDS` key)."""
    return not set(differences(sc)) & set(DEPENDS[quantity])


def banner(sc: Scenario, quantities: Iterable[str]) -> str:
    """One sentence saying which paper comparisons are left out and why ('' if none)."""
    diff = differences(sc)
    gone = [q for q in quantities if set(diff) & set(DEPENDS[q])]
    if not gone:
        return ""
    why = sorted(set(diff) & {g for q in gone for g in DEPENDS[q]}, key=GROUPS.index)
    return (
        "The paper's printed values are not shown beside pdav's for the "
        + ", ".join(gone)
        + ": this scenario's "
        + ", ".join(why)
        + (" differs" if len(why) == 1 else " differ")
        + " from the paper's, and these numbers depend on "
        + ("it." if len(why) == 1 else "them.")
    )


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _vec(v: Iterable[float]) -> str:
    return "(" + ", ".join(_fmt(x) for x in v) + ")"


def describe_manoeuvre(sc: Scenario) -> str:
    """The reference in words, e.g. '90 deg about E1 (2 s), then ... 0.5 s hold, spin 1000 rad/s'."""
    ref = sc.reference
    names: dict[tuple[float, ...], str] = {
        (1.0, 0.0, 0.0): "E1",
        (0.0, 1.0, 0.0): "E2",
        (0.0, 0.0, 1.0): "E3",
    }
    parts = []
    for s in ref.segments:
        axis = tuple(float(x) for x in s.unit_axis)
        where = names.get(axis, "axis " + _vec(axis))
        parts.append(f"{_fmt(s.angle_deg)} deg about {where} ({_fmt(s.duration)} s)")
    seg = ", then ".join(parts) if parts else "no pointing segment"
    kind = "literal reference (R_d without spin)" if ref.kind == "paper" else "consistent reference"
    return (
        f"{seg}, then a {_fmt(ref.hold)} s hold ({_fmt(ref.duration)} s in all); "
        f"spin omega_d = {_fmt(ref.spin)} rad/s; {kind}"
    )


def parameter_rows(sc: Scenario, source: ScenarioSource | None = None) -> list[tuple[str, str, str, str]]:
    """``(group, parameter, value, unit)`` for every parameter of the resolved scenario; with
    ``source``, a value its file leaves out is marked as the default it is (issue 25: a
    scenario that set only the inertia silently got the paper's mass and arm)."""
    p, g, ref, integ = sc.plant, sc.gains, sc.reference, sc.integrator
    rows: list[tuple[str, str, str, str]] = []

    def d(section: str, key: str) -> str:
        return " (default: not in the file)" if source is not None and source.defaulted(section, key) else ""

    # a parameter's value in words, by its shape (any other shape: a matrix, row by row)
    formats: dict[tuple[int, ...], Callable[[Any], str]] = {(): _fmt, (3,): _vec}

    def plant_rows(group: str, section: str, pl: Plant) -> None:
        # one row per declared parameter (pdav.model.params.Plant): a new one appears here
        for name, spec in plant_parameters().items():
            v = getattr(pl, name)
            text = formats.get(spec.shape, lambda m: "; ".join(_vec(r) for r in m))(v)
            rows.append((group, spec.label, text + d(section, name), spec.unit))
            if name == "inertia":
                about = pl.inertia_about.replace("_", " ") + d(section, "inertia_about")
                rows.append((group, "inertia taken about", about, ""))
                if pl.inertia_about != "pivot":  # what eq:eom and every consumer use
                    pivot = "; ".join(_vec(r) for r in pl.J)
                    rows.append((group, "pivot inertia J_P = J + m d^2 diag(1, 1, 0)", pivot, spec.unit))

    plant_rows("plant", "plant", p)
    if sc.controller_model is None:
        rows.append(("controller model", "the plant the controller believes in", "the plant itself", ""))
    else:
        plant_rows("controller model", "controller_model", sc.controller_model)
    rows += [
        ("gains (eq:gains)", "Lambda", _fmt(g.Lambda) + d("gains", "Lambda"), "1/s^2"),
        ("gains (eq:gains)", "eta", _fmt(g.eta) + d("gains", "eta"), "1/s"),
        ("gains (eq:gains)", "gamma", _fmt(g.gamma) + d("gains", "gamma"), "1/s"),
        ("reference", "kind", ref.kind + d("reference", "kind"), ""),
        ("reference", "spin omega_d", _fmt(ref.spin) + d("reference", "spin"), "rad/s"),
        ("reference", "final hold", _fmt(ref.hold) + d("reference", "hold"), "s"),
    ]
    for k, s in enumerate(ref.segments, 1):
        rows.append(
            (
                "reference",
                f"segment {k}: axis, angle, duration",
                f"{_vec(s.axis)}, {_fmt(s.angle_deg)} deg, {_fmt(s.duration)} s" + d("reference", "segments"),
                "1, deg, s",
            )
        )
    rows += [
        ("integrator", "method", integ.method + d("integrator", "method"), ""),
        ("integrator", "step h", _fmt(integ.step) + d("integrator", "step"), "s"),
        ("integrator", "sample rate", _fmt(integ.sample_rate) + d("integrator", "sample_rate"), "Hz"),
    ]
    if integ.method == "adaptive":
        rows += [
            ("integrator", "rtol", _fmt(integ.rtol) + d("integrator", "rtol"), "1"),
            ("integrator", "atol", _fmt(integ.atol) + d("integrator", "atol"), "1"),
        ]
    rows += [
        (
            "initial state",
            "rotation vector of R(0)",
            _vec(sc.initial.rotation_vector) + d("initial", "rotation_vector"),
            "rad",
        ),
        (
            "initial state",
            "body rate omega(0)",
            _vec(_initial_omega(sc))
            + (d("initial", "omega") if sc.initial.omega is not None else " (spin e3)"),
            "rad/s",
        ),
    ]
    return rows + _hardware_rows(sc)


def _hardware_rows(sc: Scenario) -> list[tuple[str, str, str, str]]:
    """The optional [implementation], [actuator] and [sensors] sections (docs/implementation.md)."""
    rows: list[tuple[str, str, str, str]] = []
    if sc.implementation is not None:
        rows += [
            ("implementation", "sample rate (zero-order hold)", _fmt(sc.implementation.sample_rate), "Hz"),
            ("implementation", "delay", _fmt(sc.implementation.delay), "s"),
        ]
    act = sc.actuator
    if act is not None:
        for name, v, unit in (
            ("torque limit per axis", act.torque_limit, "N m"),
            ("rate limit", act.rate_limit, "N m/s"),
            ("lag bandwidth", act.bandwidth_hz, "Hz"),
        ):
            if v is not None:
                rows.append(("actuator", name, _vec(v) if isinstance(v, tuple) else _fmt(v), unit))
    sen = sc.sensors
    if sen is not None:
        rows += [
            ("sensors", "gyro noise density", _fmt(sen.gyro_noise_density), "rad/s/sqrt(Hz)"),
            ("sensors", "gyro bias", _vec(sen.gyro_bias), "rad/s"),
            ("sensors", "gyro range", "none" if sen.gyro_range is None else _fmt(sen.gyro_range), "rad/s"),
            ("sensors", "attitude noise per sample", _fmt(sen.attitude_noise), "rad"),
            ("sensors", "noise seed", str(sen.seed), ""),
        ]
    return rows


def scenario_toml(sc: Scenario) -> str:
    """The resolved scenario as a scenario file (:func:`pdav.io.scenario.load_scenario` reads it
    back), with a header saying where it comes from (:func:`pdav.io.scenario.scenario_toml`)."""
    from pdav.io.scenario import scenario_toml as write_toml

    return write_toml(sc, "the resolved scenario of this report (pdav reproduce wrote it)")


@dataclasses.dataclass(frozen=True)
class Commands:
    """Builds the "Shown by" command lines: ``--scenario FILE`` unless the scenario is the paper's."""

    scenario_file: str | None  # None: the embedded paper scenario

    @classmethod
    def for_scenario(cls, sc: Scenario, path: str) -> Commands:
        return cls(None if sc == _paper() else path)

    def __call__(self, command: str, *options: str) -> str:
        parts = ["pdav", command]
        if self.scenario_file is not None:
            parts += ["--scenario", self.scenario_file]
        parts += list(options)
        return " ".join(shlex.quote(p) if p and not p.startswith("--") else p for p in parts)


def eq(label: str) -> str:
    """``label`` with the paper's equation number beside it, e.g. ``eq:freqest (39)``
    (:func:`pdav.equation_numbers.cite`; docs/equations.md)."""
    from pdav.equation_numbers import cite

    return cite(label)
