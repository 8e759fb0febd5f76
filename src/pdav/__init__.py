"""pdav: simulate, linearize and analyse the geometric PDAV controller.

PDAV points a fast-spinning rigid body along a desired Pointing Direction while holding a
desired Angular Velocity about it (Ramp & Papadopoulos). Importing pdav enables JAX's
float64 mode: every number in pdav is double precision.
"""

import jax

jax.config.update("jax_enable_x64", True)

from . import so3  # noqa: E402
from .closed_loop import LoopArrays, cld_rhs, closed_loop_rhs, loop_arrays  # noqa: E402
from .control import Errors, commanded_omega_dot, control_torque, errors  # noqa: E402
from .errors import IntegrationError, ParameterError, PdavError, ScenarioError  # noqa: E402
from .params import Gains, Initial, Integrator, Plant, Reference, Scenario, Segment  # noqa: E402
from .reference import ReferenceState, reference_arrays, reference_state  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "so3",
    "Plant",
    "Gains",
    "Segment",
    "Reference",
    "Integrator",
    "Initial",
    "Scenario",
    "LoopArrays",
    "loop_arrays",
    "closed_loop_rhs",
    "cld_rhs",
    "Errors",
    "errors",
    "commanded_omega_dot",
    "control_torque",
    "ReferenceState",
    "reference_arrays",
    "reference_state",
    "PdavError",
    "ParameterError",
    "ScenarioError",
    "IntegrationError",
    "__version__",
]
