"""Integrators on SO(3) x R^3: Lie-group Runge-Kutta (fixed step) and adaptive references."""

from pdav.integrate.adaptive import adaptive_flow
from pdav.integrate.fixed import STEPPERS, sample_flow
from pdav.integrate.lgvi import closed_loop_torque, lgvi_flow, lgvi_step, lgvi_step_torque
from pdav.integrate.lie_rk import rkmk4_step

__all__ = [
    "adaptive_flow",
    "sample_flow",
    "rkmk4_step",
    "STEPPERS",
    "lgvi_step",
    "lgvi_step_torque",
    "lgvi_flow",
    "closed_loop_torque",
]
