"""pdav: simulate, linearize and analyse the geometric PDAV controller.

PDAV points a fast-spinning rigid body along a desired Pointing Direction while holding a
desired Angular Velocity about it (Ramp & Papadopoulos). Importing pdav enables JAX's
float64 mode: every number in pdav is double precision.
"""

import jax

jax.config.update("jax_enable_x64", True)

from . import so3  # noqa: E402
from .actuator import actuator_demand  # noqa: E402
from .basin import convergence_map, fibonacci_sphere, psi0_statistics  # noqa: E402
from .batch import BatchResult, FlowSettings, batch_flow  # noqa: E402
from .closed_loop import LoopArrays, cld_rhs, closed_loop_rhs, loop_arrays  # noqa: E402
from .control import Errors, commanded_omega_dot, control_torque, errors  # noqa: E402
from .equilibria import Equilibrium, equilibrium  # noqa: E402
from .errors import IntegrationError, ParameterError, PdavError, ScenarioError  # noqa: E402
from .floquet import Floquet, TrueLinearization, floquet, perturb, true_linearization  # noqa: E402
from .frequency import NutationEstimate, measure, nutation_estimate  # noqa: E402
from .integrate.lgvi import lgvi_flow, lgvi_step  # noqa: E402
from .linearize import EigenStructure, autodiff_A, frozen_eigen, paper_A  # noqa: E402
from .manifold import focus_points, saddle_points  # noqa: E402
from .manifold import study as manifold_study  # noqa: E402
from .mismatch import Mismatch, apply_mismatch, predict_torque  # noqa: E402
from .params import Gains, Initial, Integrator, Plant, Reference, Scenario, Segment  # noqa: E402
from .reference import ReferenceState, reference_arrays, reference_state  # noqa: E402
from .sweep import load_sweep_spec, run_sweep  # noqa: E402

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
    "BatchResult",
    "FlowSettings",
    "batch_flow",
    "convergence_map",
    "fibonacci_sphere",
    "psi0_statistics",
    "load_sweep_spec",
    "run_sweep",
    "Equilibrium",
    "equilibrium",
    "paper_A",
    "autodiff_A",
    "EigenStructure",
    "frozen_eigen",
    "TrueLinearization",
    "true_linearization",
    "Floquet",
    "floquet",
    "perturb",
    "NutationEstimate",
    "nutation_estimate",
    "measure",
    "Mismatch",
    "apply_mismatch",
    "predict_torque",
    "actuator_demand",
    "saddle_points",
    "focus_points",
    "manifold_study",
    "lgvi_step",
    "lgvi_flow",
    "__version__",
]
