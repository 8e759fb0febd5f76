"""pdav: simulate, linearize and analyse the geometric PDAV controller.

PDAV points a fast-spinning rigid body along a desired Pointing Direction while holding a
desired Angular Velocity about it (Ramp & Papadopoulos). Every number in pdav is double
precision: the first pdav module that uses JAX turns on its float64 mode (:mod:`pdav._jax`).

A first run::

    import pdav

    sc = pdav.paper_scenario()          # or pdav.load_scenario("my.toml")
    res = pdav.simulate(sc)             # a pdav.SimulationResult

The package front is lazy (PEP 562): ``import pdav`` loads no JAX, matplotlib, xarray or
Dask; each name below is imported from its module the first time it is used. The names
are those of :data:`__all__`; none of them hides a submodule (``pdav.errors`` is the module
of exceptions; the tracking errors of eq:u are :func:`error_vectors`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pdav._version import __version__
from pdav._writable import matplotlib_config_dir

matplotlib_config_dir()

#: public name -> (module, attribute in that module)
_EXPORTS: dict[str, tuple[str, str]] = {
    # the first things a user needs
    "simulate": ("pdav.integrate.simulate", "simulate"),
    "SimulationResult": ("pdav.integrate.simulate", "SimulationResult"),
    "load_scenario": ("pdav.io.scenario", "load_scenario"),
    "paper_scenario": ("pdav.io.scenario", "paper_scenario"),
    "scenario_to_dict": ("pdav.io.scenario", "scenario_to_dict"),
    # parameters
    "Plant": ("pdav.model.params", "Plant"),
    "Gains": ("pdav.model.params", "Gains"),
    "Segment": ("pdav.model.params", "Segment"),
    "Reference": ("pdav.model.params", "Reference"),
    "Integrator": ("pdav.model.params", "Integrator"),
    "Initial": ("pdav.model.params", "Initial"),
    "Scenario": ("pdav.model.params", "Scenario"),
    # the model
    "LoopArrays": ("pdav.model.closed_loop", "LoopArrays"),
    "loop_arrays": ("pdav.model.closed_loop", "loop_arrays"),
    "closed_loop_rhs": ("pdav.model.closed_loop", "closed_loop_rhs"),
    "cld_rhs": ("pdav.model.closed_loop", "cld_rhs"),
    "Errors": ("pdav.model.control", "Errors"),
    "error_vectors": ("pdav.model.control", "errors"),
    "commanded_omega_dot": ("pdav.model.control", "commanded_omega_dot"),
    "control_torque": ("pdav.model.control", "control_torque"),
    "ReferenceState": ("pdav.model.reference", "ReferenceState"),
    "reference_arrays": ("pdav.model.reference", "reference_arrays"),
    "reference_state": ("pdav.model.reference", "reference_state"),
    "Equilibrium": ("pdav.model.equilibria", "Equilibrium"),
    "equilibrium": ("pdav.model.equilibria", "equilibrium"),
    "Mismatch": ("pdav.model.mismatch", "Mismatch"),
    "apply_mismatch": ("pdav.model.mismatch", "apply_mismatch"),
    # exceptions
    "PdavError": ("pdav.errors", "PdavError"),
    "ParameterError": ("pdav.errors", "ParameterError"),
    "ScenarioError": ("pdav.errors", "ScenarioError"),
    "IntegrationError": ("pdav.errors", "IntegrationError"),
    # integrators
    "BatchResult": ("pdav.integrate.batch", "BatchResult"),
    "FlowSettings": ("pdav.integrate.batch", "FlowSettings"),
    "batch_flow": ("pdav.integrate.batch", "batch_flow"),
    "lgvi_step": ("pdav.integrate.lgvi", "lgvi_step"),
    "lgvi_flow": ("pdav.integrate.lgvi", "lgvi_flow"),
    # analyses
    "convergence_map": ("pdav.analysis.flows.basin", "convergence_map"),
    "convergence_arrays": ("pdav.analysis.flows.basin", "convergence_arrays"),
    "ConvergenceMap": ("pdav.analysis.flows.basin", "ConvergenceMap"),
    "fibonacci_sphere": ("pdav.analysis.flows.basin", "fibonacci_sphere"),
    "psi0_statistics": ("pdav.analysis.flows.basin", "psi0_statistics"),
    "load_sweep_spec": ("pdav.analysis.robustness.sweep", "load_sweep_spec"),
    "run_sweep": ("pdav.analysis.robustness.sweep", "run_sweep"),
    "monte_carlo": ("pdav.analysis.robustness.montecarlo", "run_montecarlo"),
    "load_campaign": ("pdav.analysis.robustness.montecarlo", "load_campaign"),
    "MonteCarloResult": ("pdav.analysis.robustness.montecarlo", "MonteCarloResult"),
    "paper_A": ("pdav.analysis.linear.linearize", "paper_A"),
    "autodiff_A": ("pdav.analysis.linear.linearize", "autodiff_A"),
    "EigenStructure": ("pdav.analysis.linear.linearize", "EigenStructure"),
    "frozen_eigen": ("pdav.analysis.linear.linearize", "frozen_eigen"),
    "TrueLinearization": ("pdav.analysis.linear.floquet", "TrueLinearization"),
    "true_linearization": ("pdav.analysis.linear.floquet", "true_linearization"),
    "Floquet": ("pdav.analysis.linear.floquet", "Floquet"),
    "floquet": ("pdav.analysis.linear.floquet", "floquet"),
    "perturb": ("pdav.analysis.linear.floquet", "perturb"),
    "NutationEstimate": ("pdav.analysis.linear.frequency", "NutationEstimate"),
    "nutation_estimate": ("pdav.analysis.linear.frequency", "nutation_estimate"),
    "measure": ("pdav.analysis.linear.frequency", "measure"),
    "predict_torque": ("pdav.analysis.tracking.torque_lines", "predict_torque"),
    "actuator_demand": ("pdav.analysis.tracking.actuator", "actuator_demand"),
    "saddle_points": ("pdav.analysis.flows.manifold", "saddle_points"),
    "focus_points": ("pdav.analysis.flows.manifold", "focus_points"),
    "manifold_study": ("pdav.analysis.flows.manifold", "study"),
    # python-control and the sampled loop (implementing PDAV on hardware)
    "LinearModel": ("pdav.analysis.linear.linear_model", "LinearModel"),
    "linear_model": ("pdav.analysis.linear.linear_model", "linear_model"),
    "closed_loop_system": ("pdav.analysis.linear.iosys", "closed_loop_system"),
    "Margins": ("pdav.analysis.robustness.margins", "Margins"),
    "margins": ("pdav.analysis.robustness.margins", "margins"),
    "SamplingResult": ("pdav.analysis.sampled.sampling", "SamplingResult"),
    "sampling_analysis": ("pdav.analysis.sampled.sampling", "sampling_analysis"),
    "sampling_sweep": ("pdav.analysis.sampled.sampling", "sampling_sweep"),
    "SampledResult": ("pdav.integrate.sampled_loop", "SampledResult"),
    "simulate_sampled": ("pdav.integrate.sampled_loop", "simulate_sampled"),
    # the controller on the flight computer: C export and software in the loop (issue 23)
    "ControllerC": ("pdav.model.c_controller", "ControllerC"),
    "controller_c": ("pdav.model.c_controller", "controller_c"),
    "ControllerInLoop": ("pdav.analysis.sampled.controller_in_loop", "ControllerInLoop"),
    # gains for the user's hardware (issue 24); MuJoCo as an independent engine (issue 22)
    "GainDesign": ("pdav.analysis.robustness.design", "GainDesign"),
    "design": ("pdav.analysis.robustness.design", "design"),
    "DesignSpec": ("pdav.model.design_spec", "DesignSpec"),
    "Crosscheck": ("pdav.interop.crosscheck", "Crosscheck"),
    "crosscheck": ("pdav.interop.crosscheck", "crosscheck"),
    "controller_in_loop": ("pdav.analysis.sampled.controller_in_loop", "controller_in_loop"),
}

#: Submodules and subpackages reachable as attributes (``pdav.so3``, ``pdav.errors``, ...).
_SUBMODULES = (
    "so3",
    "errors",
    "equation_numbers",
    "model",
    "integrate",
    "io",
    "analysis",
    "plots",
    "report",
    "cli",
)

#: static, for readers and tools; tests/test_api.py checks it against the table above
__all__ = [
    "__version__",
    "so3",
    "simulate",
    "SimulationResult",
    "load_scenario",
    "paper_scenario",
    "scenario_to_dict",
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
    "error_vectors",
    "commanded_omega_dot",
    "control_torque",
    "ReferenceState",
    "reference_arrays",
    "reference_state",
    "Equilibrium",
    "equilibrium",
    "Mismatch",
    "apply_mismatch",
    "PdavError",
    "ParameterError",
    "ScenarioError",
    "IntegrationError",
    "BatchResult",
    "FlowSettings",
    "batch_flow",
    "lgvi_step",
    "lgvi_flow",
    "convergence_map",
    "convergence_arrays",
    "ConvergenceMap",
    "fibonacci_sphere",
    "psi0_statistics",
    "load_sweep_spec",
    "run_sweep",
    "monte_carlo",
    "load_campaign",
    "MonteCarloResult",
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
    "predict_torque",
    "actuator_demand",
    "saddle_points",
    "focus_points",
    "manifold_study",
    "LinearModel",
    "linear_model",
    "closed_loop_system",
    "Margins",
    "margins",
    "SamplingResult",
    "sampling_analysis",
    "sampling_sweep",
    "SampledResult",
    "simulate_sampled",
    "ControllerC",
    "controller_c",
    "ControllerInLoop",
    "controller_in_loop",
    "GainDesign",
    "design",
    "DesignSpec",
    "Crosscheck",
    "crosscheck",
]


def __getattr__(name: str) -> Any:
    """PEP 562: import a public name's module on first use, and cache the name here."""
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value  # later lookups skip this function
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f"pdav.{name}")
    raise AttributeError(f"module 'pdav' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_SUBMODULES))


if TYPE_CHECKING:  # what static tools see; at run time __getattr__ provides these
    from pdav import so3
    from pdav.analysis.flows.basin import (
        ConvergenceMap,
        convergence_arrays,
        convergence_map,
        fibonacci_sphere,
        psi0_statistics,
    )
    from pdav.analysis.flows.manifold import focus_points, saddle_points
    from pdav.analysis.flows.manifold import study as manifold_study
    from pdav.analysis.linear.floquet import Floquet, TrueLinearization, floquet, perturb, true_linearization
    from pdav.analysis.linear.frequency import NutationEstimate, measure, nutation_estimate
    from pdav.analysis.linear.iosys import closed_loop_system
    from pdav.analysis.linear.linear_model import LinearModel, linear_model
    from pdav.analysis.linear.linearize import EigenStructure, autodiff_A, frozen_eigen, paper_A
    from pdav.analysis.robustness.design import GainDesign, design
    from pdav.analysis.robustness.margins import Margins, margins
    from pdav.analysis.robustness.montecarlo import MonteCarloResult, load_campaign
    from pdav.analysis.robustness.montecarlo import run_montecarlo as monte_carlo
    from pdav.analysis.robustness.sweep import load_sweep_spec, run_sweep
    from pdav.analysis.sampled.controller_in_loop import ControllerInLoop, controller_in_loop
    from pdav.analysis.sampled.sampling import SamplingResult, sampling_analysis, sampling_sweep
    from pdav.analysis.tracking.actuator import actuator_demand
    from pdav.analysis.tracking.torque_lines import predict_torque
    from pdav.errors import IntegrationError, ParameterError, PdavError, ScenarioError
    from pdav.integrate.batch import BatchResult, FlowSettings, batch_flow
    from pdav.integrate.lgvi import lgvi_flow, lgvi_step
    from pdav.integrate.sampled_loop import SampledResult, simulate_sampled
    from pdav.integrate.simulate import SimulationResult, simulate
    from pdav.interop.crosscheck import Crosscheck, crosscheck
    from pdav.io.scenario import load_scenario, paper_scenario, scenario_to_dict
    from pdav.model.c_controller import ControllerC, controller_c
    from pdav.model.closed_loop import LoopArrays, cld_rhs, closed_loop_rhs, loop_arrays
    from pdav.model.control import Errors, commanded_omega_dot, control_torque
    from pdav.model.control import errors as error_vectors
    from pdav.model.design_spec import DesignSpec
    from pdav.model.equilibria import Equilibrium, equilibrium
    from pdav.model.mismatch import Mismatch, apply_mismatch
    from pdav.model.params import Gains, Initial, Integrator, Plant, Reference, Scenario, Segment
    from pdav.model.reference import ReferenceState, reference_arrays, reference_state
