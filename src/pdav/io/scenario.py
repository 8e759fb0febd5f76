"""Scenario files (TOML): read, validate, write; the embedded paper scenario.

Sections and keys (any left out take the paper's values)::

    [plant]             inertia (3x3, kg m^2), mass, arm, gravity, propeller_torque, thrust,
                        friction (N m s/rad, body axes; torque -diag(c) omega)
    [controller_model]  the plant the controller believes in; same keys as [plant],
                        each defaulting to the [plant] value
    [gains]             Lambda, eta, gamma
    [reference]         kind = "paper" | "consistent", spin (rad/s), hold (s),
                        segments = [{axis = [1, 0, 0], angle_deg = 90, duration = 2.0}, ...]
    [integrator]        method = "rkmk4" | "adaptive", step (s), sample_rate (Hz), rtol, atol
    [initial]           rotation_vector (rad), omega (rad/s; default spin e3)
    [mismatch]          inertia_error, asymmetry_error, arm_offset (m): builds
                        [controller_model] from [plant] (pdav.model.mismatch.Mismatch); not
                        together with [controller_model]
    [implementation]    sample_rate (Hz, required), delay (s): the sampled controller
    [actuator]          torque_limit = [x, y, z] (N m), rate_limit (N m/s), bandwidth_hz
    [sensors]           gyro_noise_density (rad/s/sqrt(Hz)), gyro_bias = [x, y, z] (rad/s),
                        gyro_range (rad/s), attitude_noise (rad), seed (integer)
                        (the last three: pdav.model.implementation, docs/implementation.md)
    [campaign], [dispersions], [specification]
                        a Monte Carlo campaign on this scenario (pdav.model.dispersions,
                        docs/montecarlo.md); checked here, ignored by the scenario itself
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from pdav.errors import ParameterError, ScenarioError, short_path
from pdav.errors import short_repr as _r
from pdav.model.design_spec import DesignSpec
from pdav.model.implementation import Actuator, Implementation, Sensors
from pdav.model.params import (
    OPTIONAL_SECTIONS,
    Gains,
    Initial,
    Integrator,
    Plant,
    Reference,
    Scenario,
    Segment,
    scenario_dict,
)

__all__ = [
    "load_scenario",
    "parse_scenario",
    "paper_scenario",
    "scenario_to_dict",
    "scenario_digest",
    "scenario_data",
    "scenario_toml",
    "read_scenario",
    "ScenarioSource",
    "scenario_source",
    "parse_toml",
    "read_input_text",
    "MAX_INPUT_BYTES",
]

_SECTIONS: dict[str, type] = {
    "plant": Plant,
    "controller_model": Plant,
    "gains": Gains,
    "reference": Reference,
    "integrator": Integrator,
    "initial": Initial,
    "mismatch": dict,  # pdav.model.mismatch.Mismatch, imported where used
    "implementation": Implementation,
    "actuator": Actuator,
    "sensors": Sensors,
    "design": DesignSpec,
}
_OPTIONAL = OPTIONAL_SECTIONS  # absent: the ideal continuous loop, the default design spec
_SEGMENT_KEYS = {f.name for f in dataclasses.fields(Segment)}
_STRING_KEYS = {
    ("reference", "kind"),
    ("integrator", "method"),
    ("plant", "inertia_about"),
    ("controller_model", "inertia_about"),
}


def _check_type(where: str, key: str, value: Any, *, string: bool) -> None:
    if string:
        if not isinstance(value, str):
            raise ScenarioError(f"{where} {key} = {_r(value)}: must be a string")
        return

    def numeric(v: Any) -> bool:
        if isinstance(v, bool) or isinstance(v, str):
            return False
        if isinstance(v, (int, float)):
            return True
        if isinstance(v, list):
            return all(numeric(x) for x in v)
        return False

    if not numeric(value):
        raise ScenarioError(f"{where} {key} = {_r(value)}: must be a number or a list of numbers")


def _build(section: str, cls: type, table: dict[str, Any], base: dict[str, Any] | None = None):
    where = f"[{section}]"
    if not isinstance(table, dict):
        raise ScenarioError(f"{where} must be a table (a [section] with key = value lines)")
    known = {f.name for f in dataclasses.fields(cls)}
    kwargs = dict(base or {})
    for key, value in table.items():
        if key not in known:
            raise ScenarioError(f"{where} unknown key {_r(key)}; known keys: {', '.join(sorted(known))}")
        if section == "reference" and key == "segments":
            kwargs[key] = _segments(value)
            continue
        _check_type(where, key, value, string=(section, key) in _STRING_KEYS)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ParameterError as e:
        raise ScenarioError(f"{where} {e}") from None


def _segments(value: Any) -> tuple[Segment, ...]:
    if not isinstance(value, list):
        raise ScenarioError("[reference] segments must be a list of tables {axis, angle_deg, duration}")
    out = []
    for i, seg in enumerate(value):
        where = f"[reference] segments[{i}]"
        if not isinstance(seg, dict):
            raise ScenarioError(f"{where} must be a table {{axis = [...], angle_deg = ..., duration = ...}}")
        for key, v in seg.items():
            if key not in _SEGMENT_KEYS:
                raise ScenarioError(
                    f"{where} unknown key {_r(key)}; known keys: {', '.join(sorted(_SEGMENT_KEYS))}"
                )
            _check_type(where, key, v, string=False)
        try:
            out.append(Segment(**seg))
        except ParameterError as e:
            raise ScenarioError(f"{where} {e}") from None
    return tuple(out)


def parse_scenario(data: dict[str, Any]) -> Scenario:
    """Build a :class:`Scenario` from a parsed TOML document (a dict of sections)."""
    from pdav.model.dispersions import CAMPAIGN_SECTIONS, check_campaign_tables

    for name in data:
        if name not in _SECTIONS and name not in CAMPAIGN_SECTIONS:
            known = (*_SECTIONS, *CAMPAIGN_SECTIONS)
            raise ScenarioError(
                f"unknown section [{name}]; known sections: {', '.join('[' + s + ']' for s in known)}"
            )
    check_campaign_tables(data)  # a Monte Carlo campaign's tables (issue 16): checked, not used
    plant = _build("plant", Plant, data.get("plant", {}))
    model = None
    if "controller_model" in data:
        base = {f.name: getattr(plant, f.name) for f in dataclasses.fields(Plant)}
        model = _build("controller_model", Plant, data["controller_model"], base)
    if "mismatch" in data:
        from pdav.model.mismatch import Mismatch, model_plant

        if model is not None:
            raise ScenarioError("[mismatch] and [controller_model] cannot both be given; use one")
        try:
            model = model_plant(plant, _build("mismatch", Mismatch, data["mismatch"]))
        except ParameterError as e:
            raise ScenarioError(f"[mismatch] {e}") from None
    hardware = {}
    for name in _OPTIONAL:
        if name in data:
            table = data[name]
            if name == "implementation" and isinstance(table, dict) and "sample_rate" not in table:
                raise ScenarioError("[implementation] needs sample_rate (Hz) for the zero-order hold")
            hardware[name] = _build(name, _SECTIONS[name], table)
    parts = {
        "gains": _build("gains", Gains, data.get("gains", {})),
        "reference": _build("reference", Reference, data.get("reference", {})),
        "integrator": _build("integrator", Integrator, data.get("integrator", {})),
        "initial": _build("initial", Initial, data.get("initial", {})),
    }
    try:  # the cross-section rules (pdav.model.params.check_hardware_sections) apply here
        return Scenario(plant=plant, controller_model=model, **parts, **hardware)
    except ParameterError as e:
        raise ScenarioError(str(e)) from None


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read a scenario file; ``None`` gives the embedded paper scenario."""
    return read_scenario(path)[0]


def read_scenario(path: str | Path | None = None) -> tuple[Scenario, ScenarioSource]:
    """The scenario of a file and where its values came from (:class:`ScenarioSource`),
    the file read once; ``None``: the embedded paper scenario."""
    if path is not None and not isinstance(path, (str, Path)):
        raise ScenarioError(
            f"load_scenario takes a file path (str or Path) or None, not {type(path).__name__}"
        )
    data, name = scenario_data(path)
    try:
        sc = parse_scenario(data)
    except ScenarioError as e:
        raise ScenarioError(f"{name}: {e}") from None
    if path is None:
        return sc, ScenarioSource("paper.toml (embedded in pdav)")
    return sc, ScenarioSource(name, {k: frozenset(v) for k, v in data.items() if isinstance(v, dict)})


#: the largest input file pdav reads (bytes): a scenario or a sweep spec is a few kB
MAX_INPUT_BYTES = 16 * 2**20


def read_input_text(path: str | Path, what: str) -> str:
    """The text of the input file ``path`` (UTF-8, a BOM allowed, as TOML allows): only a
    regular file of at most :data:`MAX_INPUT_BYTES`, read with that bound (a device such as
    ``/dev/urandom`` or ``/dev/zero``, a FIFO or a file that grows are refused in one line
    instead of being read forever)."""
    import stat

    p = Path(path)
    name = short_path(p)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise ScenarioError(f"{what} {name} does not exist") from None
    except OSError as e:
        raise ScenarioError(f"{what} {name} cannot be read: {e.strerror or e}") from None
    if stat.S_ISDIR(st.st_mode):
        raise ScenarioError(f"{what} {name} is a folder; give the TOML file")
    if not stat.S_ISREG(st.st_mode):
        raise ScenarioError(f"{what} {name} is not a regular file (a device or a pipe); give a TOML file")
    if st.st_size > MAX_INPUT_BYTES:
        raise ScenarioError(f"{what} {name} is {st.st_size / 2**20:.0f} MiB; a TOML input is at most 16 MiB")
    try:
        with open(p, "rb") as f:
            data = f.read(MAX_INPUT_BYTES + 1)
    except OSError as e:
        raise ScenarioError(f"{what} {name} cannot be read: {e.strerror or e}") from None
    if len(data) > MAX_INPUT_BYTES:
        raise ScenarioError(f"{what} {name} grew past 16 MiB while read; a TOML input is at most that")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ScenarioError(f"{what} {name} is not a text (UTF-8 TOML) file") from None


def scenario_data(path: str | Path | None = None, embedded: str = "paper.toml") -> tuple[dict[str, Any], str]:
    """``(parsed TOML document, name for messages)`` of a scenario file, not yet validated;
    ``None``: the embedded ``pdav/scenarios/<embedded>``."""
    if path is None:
        text = resources.files("pdav").joinpath(f"scenarios/{embedded}").read_text()
        name = f"{embedded} (embedded)"
    else:
        p = Path(path)
        name = short_path(p)
        text = read_input_text(p, "scenario file")
    return parse_toml(text, name), name


def parse_toml(text: str, name: str) -> dict[str, Any]:
    """``text`` as a TOML document; a syntax error or a nesting too deep for the parser (a
    5000-deep array: ``tomllib`` recurses, issue 27 item 11) is a :class:`ScenarioError`
    naming ``name``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{name}: TOML syntax error: {e}") from None
    except RecursionError:
        raise ScenarioError(f"{name}: arrays or tables nested too deeply to read") from None


#: physical constants of the body that a [plant] section should give: taken from the paper
#: scenario where left out, they change the gravity torque (docs/design.md item 14)
PHYSICAL_KEYS = ("mass", "arm")


@dataclass(frozen=True)
class ScenarioSource:
    """Where a scenario came from, for a report's header: ``name`` (the file as given, or
    the embedded one), and ``given``, the keys each section of the file sets (``None``:
    every value is the file's own, as for the embedded paper scenario). A value the file
    leaves out is the paper scenario's default, and the report marks it (issue 25)."""

    name: str
    given: Mapping[str, frozenset[str]] | None = None

    def defaulted(self, section: str, key: str) -> bool:
        """Whether ``[section] key`` is not in the file (a default fills it)."""
        return self.given is not None and key not in self.given.get(section, frozenset())

    def defaulted_physical(self) -> tuple[str, ...]:
        """The :data:`PHYSICAL_KEYS` the file's own ``[plant]`` leaves to the paper's defaults
        (none when it has no ``[plant]``: then the body is the paper's whole)."""
        if self.given is None or "plant" not in self.given:
            return ()
        return tuple(k for k in PHYSICAL_KEYS if self.defaulted("plant", k))


def scenario_source(path: str | Path | None) -> ScenarioSource:
    """The :class:`ScenarioSource` of a scenario file (``None``: the embedded paper's)."""
    return read_scenario(path)[1]


def paper_scenario() -> Scenario:
    """The paper's tracking case (Sec. IV), as shipped in ``pdav/scenarios/paper.toml``."""
    return load_scenario(None)


#: A JSON/TOML-ready dict of every parameter (the resolved scenario); written in the model
#: layer (:func:`pdav.model.params.scenario_dict`) so that results there can carry it.
scenario_to_dict = scenario_dict


def scenario_digest(sc: Scenario) -> str:
    """A content hash of the resolved scenario (SHA-256 of its canonical JSON)."""
    blob = json.dumps(scenario_to_dict(sc), sort_keys=True).encode()
    return hashlib.sha256(blob).hexdigest()


# Written by hand: the standard library reads TOML (tomllib) but does not write it, and the
# few value kinds of a scenario file (numbers, strings, booleans, flat lists, tables) do
# not justify a dependency; a test round-trips every section through tomllib.
def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):  # integers stay integers (a sensor seed must be one)
        return str(v)
    if isinstance(v, float):
        if v != v or v in (float("inf"), float("-inf")):
            raise ScenarioError(f"{v!r} cannot be written to a scenario file")
        return repr(v)  # the shortest text that reads back to the same double
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def scenario_toml(sc: Scenario, header: str = "") -> str:
    """The resolved scenario as a scenario file, every section it has (hardware included);
    :func:`load_scenario` reads it back to an equal :class:`Scenario`. ``header``: comment
    lines put first (each prefixed with ``#``)."""
    d = scenario_to_dict(sc)
    lines = [f"# {line}" for line in header.splitlines()]
    for section in _SECTIONS:
        if section not in d:
            continue
        lines.append(f"\n[{section}]")
        for key, value in d[section].items():
            if value is None:
                continue
            if section == "reference" and key == "segments":
                segs = ",\n".join("  " + _toml_value(s) for s in value)
                lines.append(f"segments = [\n{segs},\n]" if value else "segments = []")
                continue
            lines.append(f"{key} = {_toml_value(value)}")
    return "\n".join(lines).lstrip("\n") + "\n"
