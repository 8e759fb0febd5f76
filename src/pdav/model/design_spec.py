"""The ``[design]`` section: what robustness ``pdav design`` asks of the gains (issue 24).

The hardware comes from ``[implementation]`` (sample rate, delay) and ``[actuator]`` (lag,
torque limit); this section says what the loop must tolerate beyond it, each uncertainty
family over its whole interval, one family at a time (docs/design_gains.md).
"""

from __future__ import annotations

from dataclasses import dataclass

from pdav.errors import ParameterError
from pdav.model.params import _nonnegative

__all__ = ["DesignSpec"]


@dataclass(frozen=True)
class DesignSpec:
    """Robustness the designed gains must have.

    Attributes:
        gain_margin_db: the loop stays stable with the applied torque scaled by any ``k`` in
            ``[10^(-gm/20), 10^(gm/20)]`` (dB, default 6).
        delay_margin_s: extra delay on top of ``[implementation] delay`` it must tolerate
            (s, default 0).
        inertia_uncertainty: the plant's pivot inertia may be ``s J`` for any ``s`` in
            ``[1 - u, 1 + u]`` while the controller keeps ``J`` (default 0.2; below 1).
    """

    gain_margin_db: float = 6.0
    delay_margin_s: float = 0.0
    inertia_uncertainty: float = 0.2

    def __post_init__(self) -> None:
        gm = _nonnegative("gain_margin_db", self.gain_margin_db)
        if gm > 40.0:
            raise ParameterError("gain_margin_db", gm, "must be at most 40 dB (a torque scale of 100)")
        object.__setattr__(self, "gain_margin_db", gm)
        dm = _nonnegative("delay_margin_s", self.delay_margin_s)
        if dm > 1.0:
            raise ParameterError("delay_margin_s", dm, "must be at most 1 s")
        object.__setattr__(self, "delay_margin_s", dm)
        u = _nonnegative("inertia_uncertainty", self.inertia_uncertainty)
        if not u < 1.0:
            raise ParameterError("inertia_uncertainty", u, "must be below 1 (the inertia s J stays positive)")
        object.__setattr__(self, "inertia_uncertainty", u)

    @property
    def gain_interval(self) -> tuple[float, float]:
        """``(k_min, k_max)``, the torque scales the loop must tolerate."""
        k = 10.0 ** (self.gain_margin_db / 20.0)
        return 1.0 / k, k

    @property
    def inertia_interval(self) -> tuple[float, float]:
        return 1.0 - self.inertia_uncertainty, 1.0 + self.inertia_uncertainty

    def to_dict(self) -> dict[str, float]:
        return {
            "gain_margin_db": self.gain_margin_db,
            "delay_margin_s": self.delay_margin_s,
            "inertia_uncertainty": self.inertia_uncertainty,
        }
