"""Monte Carlo campaigns: reading a campaign file and drawing its vehicles (issue 16).

A *campaign* is a scenario with ``[dispersions]`` and a ``[specification]`` (and optional
``[campaign]`` settings; the tables and the distributions are in
:mod:`pdav.model.dispersions`, the semantics in ``docs/montecarlo.md``). It may also be a
campaign file naming a scenario (``[campaign] scenario = "vehicle.toml"``); its own
scenario sections then override that file's, key by key.

:func:`draw_sample` builds the vehicle of sample ``i`` from its own generator
(:func:`pdav.model.dispersions.sample_rng`), redrawing unphysical ones (counted). Running
and statistics: :mod:`pdav.analysis.robustness.montecarlo`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pdav._version import code_digest
from pdav.errors import ParameterError, PdavError, ScenarioError
from pdav.io.scenario import parse_scenario, scenario_data, scenario_digest
from pdav.model.dispersions import (
    CAMPAIGN_SECTIONS,
    CampaignSettings,
    Dispersion,
    Specification,
    noise_seed,
    parse_campaign_settings,
    parse_dispersions,
    parse_specification,
    sample_rng,
)
from pdav.model.params import Scenario, plant_parameters

__all__ = [
    "Campaign",
    "DrawnSample",
    "MAX_REDRAWS",
    "DEFAULT_CAMPAIGN",
    "load_campaign",
    "parse_campaign",
    "is_campaign",
    "draw_sample",
]

#: consecutive unphysical draws of one sample before the campaign is refused
MAX_REDRAWS = 100
#: the embedded default campaign (``pdav montecarlo`` without ``--scenario``)
DEFAULT_CAMPAIGN = "montecarlo.toml"


@dataclass(frozen=True)
class Campaign:
    """A resolved campaign: the nominal scenario, what is dispersed, what must be met."""

    base: Scenario
    dispersions: tuple[Dispersion, ...]
    specification: Specification
    settings: CampaignSettings
    source: str = ""

    @property
    def sampled(self) -> bool:
        """Whether the samples run the sampled loop (the scenario has ``[implementation]``)."""
        return self.base.implementation is not None

    @property
    def duration(self) -> float:
        """Simulated time per sample (s)."""
        d = self.settings.duration
        return self.base.reference.duration if d is None else d

    @property
    def steps_per_sample(self) -> int | None:
        """RKMK4 steps per sample period of the sampled loop (``None``: continuous loop)."""
        if not self.sampled:
            return None
        if self.settings.steps_per_sample is not None:
            return self.settings.steps_per_sample
        from pdav.integrate.sampled_layout import default_steps_per_sample

        return int(default_steps_per_sample(self.base))

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the recorded dispersed values (one per component, see Dispersion.columns)."""
        return tuple(c for d in self.dispersions for c in d.columns)

    def with_settings(self, **kw: Any) -> Campaign:
        """The campaign with some ``[campaign]`` settings replaced (checked as in a file)."""
        d = dataclasses.asdict(self.settings) | kw
        try:
            settings = parse_campaign_settings({k: v for k, v in d.items() if v is not None})
        except ScenarioError as e:
            raise ScenarioError(f"{self.source}: {e}") from None
        camp = dataclasses.replace(self, settings=settings)
        _check_duration(camp)
        return camp

    def digest(self) -> str:
        """SHA-256 of everything that changes a sample's numbers; the sample count, the
        number of worst samples and the file names are left out (a longer campaign
        reuses the chunks of a shorter one); pdav's code digest is in
        (:func:`pdav._version.code_digest`)."""
        s = self.settings
        blob = json.dumps(
            {
                "base": scenario_digest(self.base),
                "dispersions": [
                    dataclasses.asdict(d) | {"kind": type(d.distribution).__name__} for d in self.dispersions
                ],
                "specification": dataclasses.asdict(self.specification),
                "seed": s.seed,
                "duration": self.duration,
                "steps_per_sample": self.steps_per_sample,
                "chunk_samples": s.chunk_samples,
                "model": s.model,
                # pdav's code and libraries: a chunk computed by other code is not reused
                "code": code_digest(),
            },
            sort_keys=True,
            default=str,
        ).encode()
        return hashlib.sha256(blob).hexdigest()


# -- reading a campaign -------------------------------------------------------------------


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Scenario sections of ``over`` on top of ``base``, key by key within each section."""
    out = {k: v for k, v in base.items() if k not in CAMPAIGN_SECTIONS}
    for k, v in over.items():
        if k in CAMPAIGN_SECTIONS:
            continue
        if isinstance(out.get(k), dict) and isinstance(v, dict):
            out[k] = {**out[k], **v}
        else:
            out[k] = v
    if "mismatch" in over and "controller_model" not in over:  # the campaign's choice wins
        out.pop("controller_model", None)
    if "controller_model" in over and "mismatch" not in over:
        out.pop("mismatch", None)
    return out


def _nominal(sc: Scenario, name: str) -> np.ndarray | None:
    """The scenario's value of a dispersible parameter (``None``: it has none)."""
    section, key = name.split(".", 1)
    if name == "plant.inertia_moments":  # of the inertia as the scenario gives it (its inertia_about)
        return np.linalg.eigvalsh(np.asarray(sc.plant.inertia, dtype=float))
    if name == "plant.inertia_tilt":
        return np.zeros(3)
    if section == "plant":
        return np.atleast_1d(np.asarray(getattr(sc.plant, key), dtype=float))
    if section == "model":
        return np.zeros(1)
    if section == "gains":
        return np.atleast_1d(float(getattr(sc.gains, key)))
    if name == "initial.rotation_vector":
        return np.asarray(sc.initial.rotation_vector, dtype=float)
    if name == "initial.omega":
        w = sc.initial.omega if sc.initial.omega is not None else (0.0, 0.0, sc.reference.spin)
        return np.asarray(w, dtype=float)
    obj = getattr(sc, section)
    if obj is None:
        from pdav.model.implementation import Sensors

        obj = Sensors() if section == "sensors" else None
    v = None if obj is None else getattr(obj, key)
    return None if v is None else np.atleast_1d(np.asarray(v, dtype=float))


def _check_dispersions(sc: Scenario, disps: tuple[Dispersion, ...]) -> None:
    for d in disps:
        section = d.parameter.split(".", 1)[0]
        where = f"[dispersions] {d.parameter!r}"
        if section in ("sensors", "actuator", "implementation") and sc.implementation is None:
            raise ScenarioError(
                f"{where} needs an [implementation] section (the sampled loop reads sensors and "
                "drives actuators at its sample instants)"
            )
        if d.apply == "value":
            continue
        v = _nominal(sc, d.parameter)
        if v is None:
            raise ScenarioError(
                f"{where} apply = {d.apply!r} needs a nominal value, and the scenario sets none; "
                f'set it in [{section}] or use apply = "value"'
            )
        if d.apply in ("relative", "factor") and not np.any(v != 0.0):
            raise ScenarioError(
                f'{where} apply = {d.apply!r} of a nominal value 0 leaves it 0; use "offset" or "value"'
            )


def parse_campaign(data: dict[str, Any], base_dir: Path | None = None, name: str = "campaign") -> Campaign:
    """Build a :class:`Campaign` from a parsed TOML document (see the module docstring).

    ``base_dir``: where ``[campaign] scenario`` is looked up; ``None`` means the file is
    embedded in pdav and so is the scenario it names.
    """
    try:
        settings = parse_campaign_settings(data.get("campaign", {}))
        if settings.scenario is not None:
            p = Path(settings.scenario)
            if base_dir is None:
                base_data, _ = scenario_data(None, embedded=settings.scenario)
            else:
                base_data, _ = scenario_data(p if p.is_absolute() else base_dir / p)
            scen = _merge(base_data, data)
        else:
            scen = {k: v for k, v in data.items() if k not in CAMPAIGN_SECTIONS}
        base = parse_scenario(scen)
        plain = "dispersions" not in data and "specification" not in data
        if plain:  # a plain scenario: pdav's spreads relative to it, held to its own run
            import warnings

            from pdav.analysis.robustness.default_campaign import (
                MARGIN,
                plain_dispersions,
                plain_specification,
            )

            dispersions = parse_dispersions(plain_dispersions(base))
            T = base.reference.duration if settings.duration is None else settings.duration
            spec = plain_specification(base, settings, T)
            warnings.warn(
                "the scenario has no [dispersions] or [specification]: drawn with pdav's default "
                f"spreads relative to this vehicle, each draw held to {MARGIN:g} times the nominal run's "
                "errors (docs/montecarlo.md)",
                stacklevel=2,
            )
        else:
            dispersions = parse_dispersions(data.get("dispersions", {}))
            if "specification" not in data:
                raise ScenarioError(
                    "no [specification]: give the limits a run must meet (docs/montecarlo.md)"
                )
            spec = parse_specification(data["specification"])
        _check_dispersions(base, dispersions)
        if not dispersions and not (base.sensors is not None and base.sensors.noisy):
            raise ScenarioError(
                "[dispersions] is empty and the sensors are noiseless: every sample would be the same run"
            )
    except ScenarioError as e:
        raise ScenarioError(f"{name}: {e}") from None
    source = f"{name} (pdav's default dispersions)" if plain else name
    camp = Campaign(base=base, dispersions=dispersions, specification=spec, settings=settings, source=source)
    try:
        _check_duration(camp)
        draw_sample(camp, 0)  # a distribution that only gives unphysical vehicles fails now
    except PdavError as e:
        raise ScenarioError(f"{name}: {e}") from None
    return camp


def _check_duration(camp: Campaign) -> None:
    T = camp.duration
    impl = camp.base.implementation  # None: the continuous loop (camp.sampled is False)
    if impl is not None and T * impl.sample_rate < 1.0 - 1e-9:
        raise ScenarioError(f"[campaign] duration = {T:g} s holds no sample period of the sampled loop")
    if camp.specification.spin_error_after >= T:
        raise ScenarioError(
            f"[specification] spin_error_after = {camp.specification.spin_error_after:g} s is not "
            f"before the end of the run ({T:g} s)"
        )


def load_campaign(path: str | Path | None = None) -> Campaign:
    """Read a campaign (or scenario) file with ``[dispersions]`` and ``[specification]``;
    ``None``: the default campaign shipped with pdav (``pdav/scenarios/montecarlo.toml``)."""
    if path is None:
        data, name = scenario_data(None, embedded=DEFAULT_CAMPAIGN)
        return parse_campaign(data, None, name)
    p = Path(path)
    data, name = scenario_data(p)
    return parse_campaign(data, p.parent, name)


def is_campaign(path: str | Path | None) -> bool:
    """Whether the scenario file at ``path`` holds a ``[dispersions]`` table (a campaign);
    ``None``, the embedded paper scenario, has none. For the report: a Monte Carlo section
    where the scenario has dispersions."""
    if path is None:
        return False
    data, _ = scenario_data(Path(path))
    return "dispersions" in data


# -- drawing --------------------------------------------------------------------------------


@dataclass(frozen=True)
class DrawnSample:
    """Sample ``index``: its scenario, the recorded dispersed values (one per column of
    :attr:`Campaign.columns`, in their units) and how many draws were rejected first."""

    index: int
    scenario: Scenario
    values: np.ndarray
    rejections: int


def _inertia(J: np.ndarray, moments: np.ndarray | None, tilt: np.ndarray | None) -> np.ndarray:
    """``Q V diag(moments) V^T Q^T``: J with new principal moments (in the order of
    ``eigh``) and principal axes turned by ``Q = exp(S(tilt))``."""
    from scipy.spatial.transform import Rotation

    m0, V = np.linalg.eigh(J)
    m = m0 if moments is None else moments
    Q = np.eye(3) if tilt is None else Rotation.from_rotvec(tilt).as_matrix()
    A = Q @ V
    out = A @ np.diag(m) @ A.T
    return 0.5 * (out + out.T)


def _build(camp: Campaign, vals: dict[str, np.ndarray], index: int) -> Scenario:
    """The scenario of one draw (raises ParameterError if the vehicle is unphysical)."""
    from pdav.model.implementation import Actuator, Sensors
    from pdav.model.mismatch import Mismatch, model_plant

    R = dataclasses.replace
    base = camp.base
    plant_kw: dict[str, Any] = {}
    if "plant.inertia_moments" in vals or "plant.inertia_tilt" in vals:
        J = _inertia(
            np.asarray(base.plant.inertia, dtype=float),
            vals.get("plant.inertia_moments"),
            vals.get("plant.inertia_tilt"),
        )
        plant_kw["inertia"] = tuple(map(tuple, J))
    for key, spec in plant_parameters().items():
        if spec.dispersible and f"plant.{key}" in vals:
            v = vals[f"plant.{key}"]
            plant_kw[key] = float(v[0]) if spec.shape == () else tuple(float(x) for x in v)
    plant = R(base.plant, **plant_kw) if plant_kw else base.plant
    model = base.controller_plant if camp.settings.model == "nominal" else plant
    mis = {
        k: float(vals[f"model.{k}"][0])
        for k in ("inertia_error", "asymmetry_error", "arm_offset")
        if f"model.{k}" in vals
    }
    if mis:
        model = model_plant(model, Mismatch(**mis))
    gains_kw = {k: float(vals[f"gains.{k}"][0]) for k in ("Lambda", "eta", "gamma") if f"gains.{k}" in vals}
    init_kw = {k: tuple(vals[f"initial.{k}"]) for k in ("rotation_vector", "omega") if f"initial.{k}" in vals}
    hw: dict[str, Any] = {}
    if "implementation.delay" in vals:
        # _check_dispersions refuses implementation.* dispersions without [implementation]
        assert base.implementation is not None
        hw["implementation"] = R(base.implementation, delay=float(vals["implementation.delay"][0]))
    act_kw: dict[str, Any] = {
        k: float(vals[f"actuator.{k}"][0]) for k in ("bandwidth_hz", "rate_limit") if f"actuator.{k}" in vals
    }
    if "actuator.torque_limit" in vals:
        act_kw["torque_limit"] = tuple(vals["actuator.torque_limit"])
    if act_kw:
        hw["actuator"] = R(base.actuator or Actuator(), **act_kw)
    sens_kw: dict[str, Any] = {
        k: (tuple(vals[f"sensors.{k}"]) if k == "gyro_bias" else float(vals[f"sensors.{k}"][0]))
        for k in ("gyro_noise_density", "gyro_bias", "attitude_noise")
        if f"sensors.{k}" in vals
    }
    sensors = base.sensors if base.sensors is not None or not sens_kw else Sensors()
    if sensors is not None:  # every sample its own noise realisation
        hw["sensors"] = R(sensors, **sens_kw, seed=noise_seed(camp.settings.seed, index))
    return R(
        base,
        plant=plant,
        controller_model=None if model == plant else model,
        gains=R(base.gains, **gains_kw) if gains_kw else base.gains,
        initial=R(base.initial, **init_kw) if init_kw else base.initial,
        **hw,
    )


def draw_sample(camp: Campaign, index: int) -> DrawnSample:
    """Draw sample ``index`` (see :mod:`pdav.model.dispersions` for the generator and the
    redraw rule); raises ScenarioError after :data:`MAX_REDRAWS` unphysical draws in a row."""
    rng = sample_rng(camp.settings.seed, index)
    nominal = {d.parameter: _nominal(camp.base, d.parameter) for d in camp.dispersions}
    last: Exception | None = None
    for attempt in range(MAX_REDRAWS + 1):
        vals = {d.parameter: d.applied(nominal[d.parameter], d.draw(rng)) for d in camp.dispersions}
        try:
            sc = _build(camp, vals, index)
        except ParameterError as e:  # an unphysical vehicle: redraw (counted)
            last = e
            continue
        rec = [vals[d.parameter][: 1 if len(d.columns) == 1 else d.size] for d in camp.dispersions]
        values = np.concatenate(rec) if rec else np.zeros(0)
        return DrawnSample(index=index, scenario=sc, values=values, rejections=attempt)
    raise ScenarioError(
        f"[dispersions] sample {index}: {MAX_REDRAWS + 1} draws in a row gave an unphysical vehicle "
        f"(last: {last}); narrow the distributions"
    )
