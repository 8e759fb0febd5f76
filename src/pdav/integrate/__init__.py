"""Integrators on SO(3) x R^3: Lie-group Runge-Kutta (fixed step) and adaptive references.

The names are imported from their modules on first use (PEP 562), so that a fixed-step
user (``pdav linearize``, the Floquet monodromy) does not pay for diffrax, which only
:func:`adaptive_flow` needs.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

_EXPORTS: dict[str, str] = {
    "adaptive_flow": "pdav.integrate.adaptive",
    "sample_flow": "pdav.integrate.fixed",
    "STEPPERS": "pdav.integrate.fixed",
    "rkmk4_step": "pdav.integrate.lie_rk",
    "lgvi_step": "pdav.integrate.lgvi",
    "lgvi_step_torque": "pdav.integrate.lgvi",
    "lgvi_flow": "pdav.integrate.lgvi",
    "closed_loop_torque": "pdav.integrate.lgvi",
}

#: static, for readers and tools; tests/test_api.py checks it against the table above
__all__ = [
    "adaptive_flow",
    "sample_flow",
    "STEPPERS",
    "rkmk4_step",
    "lgvi_step",
    "lgvi_step_torque",
    "lgvi_flow",
    "closed_loop_torque",
]


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'pdav.integrate' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:
    from pdav.integrate.adaptive import adaptive_flow
    from pdav.integrate.fixed import STEPPERS, sample_flow
    from pdav.integrate.lgvi import closed_loop_torque, lgvi_flow, lgvi_step, lgvi_step_torque
    from pdav.integrate.lie_rk import rkmk4_step
