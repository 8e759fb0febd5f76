"""Forced Lie group variational integrator (LGVI) for a rigid body on SO(3) x R^3.

The discrete Lagrange-d'Alembert principle for ``L = 1/2 omega . J omega`` on SO(3), with
the applied torque ``M`` (everything on the right of eq:eom_1 except the gyroscopic term:
control torque eq:u plus the external torques of :mod:`pdav.model.plant`) entering the discrete
virtual work by the trapezoidal rule, gives the forced LGVI of Lee, Leok & McClamroch
(CDC 2005, "A Lie group variational integrator for the attitude dynamics of a rigid body
with applications to the 3D pendulum"; CMAME 196 (2007) for the full body):

    h S(J W_k + h/2 M_k) = F_k J_d - J_d F_k^T,       J_d = tr(J)/2 I - J,
    R_{k+1} = R_k F_k,
    J W_{k+1} = F_k^T (J W_k + h/2 M_k) + h/2 M_{k+1},

with ``M_k = M(t_k, R_k, W_k)``. With ``F = exp(S(f))`` the first equation is the vector
equation ``g = sin|f|/|f| J f + (1 - cos|f|)/|f|^2 f x J f``, ``g = h (J W_k + h/2 M_k)``.
It is solved for ``f`` by Newton's method started at ``f = J^{-1} g``. In PDAV the torque
is state feedback (``u`` depends on ``W``), so the momentum update is implicit in
``W_{k+1}`` as well; it is solved by Newton's method with the Jacobian ``dM/dW`` taken once
by forward-mode autodiff at the predictor (a simplified Newton iteration; its contraction
factor is ``h/2 |J^{-1} d^2M/dW^2| |dW|``; see :data:`W_ITERATIONS`).

Properties (each checked in ``tests/test_lgvi.py``):

- ``R`` is only ever multiplied by exponentials of ``so(3)`` elements, so it stays on
  SO(3) to rounding (no re-projection).
- The method is symmetric: a step of ``-h`` from ``(R_{k+1}, W_{k+1})`` solves the same
  equations with ``F`` replaced by ``F^T`` and returns exactly to ``(R_k, W_k)`` up to the
  Newton tolerance and rounding. Being symmetric, it has even order; it is second order.
- Iteration counts are fixed (no data-dependent loops), so a step jit-compiles and vmaps;
  each step reports its final Newton residuals (:class:`LgviResidual`) as the convergence
  check, and :func:`lgvi_flow` carries their running maxima.

Two ways to use it:

- :func:`lgvi_step_torque` / :func:`lgvi_flow`: torque form, ``torque(t, R, W) -> (M, aux)``
  and the inertia ``J`` given explicitly (:func:`closed_loop_torque` is the PDAV loop).
- :func:`lgvi_step`: the ``(f, t, R, w, h)`` stepper interface of :data:`pdav.integrate.STEPPERS`
  for an ordinary ``omega_dot`` field ``f``. The torque is recovered exactly as ``M = J
  omega_dot + omega x J omega`` (eq:eom_1 rearranged), so the LGVI integrates the very same
  vector field as RKMK4. ``J`` is read from ``f.inertia`` or, for the ``partial(field,
  loop_arrays)`` that :func:`pdav.integrate.sample_flow` and :mod:`pdav.integrate.batch` build, from
  ``loop_arrays.plant.J`` (the true plant's inertia).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from functools import partial
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax
import jax.numpy as jnp
from jax import Array

from pdav import so3
from pdav.errors import ParameterError
from pdav.integrate.lgvi_source import F_ITERATIONS, W_ITERATIONS
from pdav.model.control import control_torque
from pdav.model.plant import external_torque
from pdav.model.reference import reference_state

__all__ = [
    "LgviResidual",
    "LgviFlow",
    "TorqueField",
    "lgvi_step",
    "lgvi_step_torque",
    "lgvi_flow",
    "closed_loop_torque",
    "inertia_of",
    "solve_discrete_rotation",
]

#: ``torque(t, R, W) -> (M, aux)``: applied body torque (N m) other than ``-W x J W``.
TorqueField = Callable[[Array, Array, Array], tuple[Array, object]]

# Newton sweeps, F_ITERATIONS and W_ITERATIONS (their numbers are in lgvi_source, for both
# forms): for ``f``, 3 reach rounding for ``|f| = |h W|`` up to ~0.3 rad. For ``W_{k+1}`` the
# simplified Newton iteration contracts by ~1e-4 per sweep at h = 5e-6 s and ~1e-3 at 1e-4 s
# (PDAV gains, measured); 3 sweeps reach rounding for h <= 2e-5 s.


class LgviResidual(NamedTuple):
    """Convergence check of one step (dimensionless, relative).

    ``rotation``: ``|Phi(f) - g| / |g|`` of the discrete rotation equation at the final
    iterate. ``momentum``: ``|J W_{k+1} - F^T(J W_k + h/2 M_k) - h/2 M_{k+1}|`` relative
    to ``|J W_{k+1}|``, evaluated with the torque at the last linearisation/iterate, i.e.
    the size of the last simplified-Newton correction (an upper bound of the error of
    the previous iterate).
    """

    rotation: Array
    momentum: Array


class LgviFlow(NamedTuple):
    """Sampled LGVI flow: times (s), attitudes, body rates (rad/s), running maxima."""

    t: Array  # (n,)
    R: Array  # (n, 3, 3)
    w: Array  # (n, 3)
    aux_max: object  # max |aux| over the steps ending at each sample
    residual_max: LgviResidual  # max Newton residuals over the same steps


def _solve3(a: Array, b: Array) -> Array:
    """``a^{-1} b`` for a 3x3 ``a`` by the adjugate (fuses under XLA; ``a`` is ~``J``)."""
    c0, c1, c2 = a[:, 0], a[:, 1], a[:, 2]
    r0, r1, r2 = so3.cross(c1, c2), so3.cross(c2, c0), so3.cross(c0, c1)
    det = so3.dot(c0, r0)
    return jnp.stack([so3.dot(r0, b), so3.dot(r1, b), so3.dot(r2, b)]) / det


def _rotation_map(J: Array, f: Array) -> Array:
    """``vee(F J_d - J_d F^T)`` for ``F = exp(S(f))``: ``a J f + b f x J f``.

    ``a = sin|f|/|f|``, ``b = (1 - cos|f|)/|f|^2 = 2 sin^2(|f|/2)/|f|^2``, with Taylor
    series below ``|f| = 1e-4`` so the map and its Jacobian stay finite at ``f = 0``.
    """
    a, b = so3.rodrigues_coefficients(f)
    jf = so3.matvec(J, f)
    return a * jf + b * so3.cross(f, jf)


def solve_discrete_rotation(J: Array, g: Array, iterations: int = F_ITERATIONS) -> tuple[Array, Array]:
    """Solve ``S(g) = F J_d - J_d F^T`` for ``F = exp(S(f))`` near the identity.

    ``g`` (N m s, body) is ``h`` times the momentum to be transported. Returns ``f``
    (rad) and the relative residual ``|Phi(f) - g| / |g|`` after ``iterations`` Newton
    sweeps from ``f = J^{-1} g``.
    """
    phi = partial(_rotation_map, J)
    jac = jax.jacfwd(phi)

    def sweep(f, _):
        return f - _solve3(jac(f), phi(f) - g), None

    f, _ = jax.lax.scan(sweep, _solve3(J, g), None, length=iterations)
    r = phi(f) - g
    gn = jnp.sqrt(so3.dot(g, g))
    res = jnp.sqrt(so3.dot(r, r)) / jnp.where(gn > 0.0, gn, 1.0)
    return f, res


def lgvi_step_torque(
    J: Array,
    torque: TorqueField,
    t: Array,
    R: Array,
    w: Array,
    h: Array,
    *,
    f_iterations: int = F_ITERATIONS,
    w_iterations: int = W_ITERATIONS,
) -> tuple[Array, Array, object, LgviResidual]:
    """One forced LGVI step of size ``h`` (s; negative integrates backward).

    ``J`` (3, 3) inertia (kg m^2), ``torque(t, R, w) -> (M, aux)`` the applied body torque
    (N m). Returns ``(R1, w1, aux, residual)`` with ``aux`` from the step's start state.
    """
    m0, aux = torque(t, R, w)
    p0 = so3.matvec(J, w) + 0.5 * h * m0  # J W_k + h/2 M_k
    f, res_f = solve_discrete_rotation(J, h * p0, f_iterations)
    dF = so3.expm_minus_eye(f)  # F - I, kept apart from I for accuracy
    R1 = R + so3.matmul(R, dF)  # R_{k+1} = R_k F_k
    c = p0 + so3.matTvec(dF, p0)  # F^T (J W_k + h/2 M_k)
    t1 = t + h

    def m_of(v):
        return torque(t1, R1, v)[0]

    # predictor: the trapezoid with M_{k+1} ~ M_k
    w_pred = _solve3(J, c + 0.5 * h * m0)
    m_pred, jvp = jax.linearize(m_of, w_pred)
    dm_dw = jax.vmap(jvp, out_axes=1)(jnp.eye(3))  # columns dM/dW e_i
    newton = J - 0.5 * h * dm_dw

    def residual(v, m_v):
        return so3.matvec(J, v) - c - 0.5 * h * m_v

    def sweep(carry, _):
        v, m_v = carry
        v1 = v - _solve3(newton, residual(v, m_v))
        return (v1, m_of(v1)), None

    (w1, m1), _ = jax.lax.scan(sweep, (w_pred, m_pred), None, length=w_iterations)
    r = residual(w1, m1)  # the torque at the final iterate was evaluated by the last sweep
    pn = jnp.sqrt(so3.dot(c, c))
    res_w = jnp.sqrt(so3.dot(r, r)) / jnp.where(pn > 0.0, pn, 1.0)
    return R1, w1, aux, LgviResidual(res_f, res_w)


def inertia_of(f: Callable) -> Array:
    """The inertia ``J`` an ``omega_dot`` field ``f`` belongs to (see module docstring).

    Raises :class:`pdav.ParameterError` when ``f`` carries no inertia.
    """
    J = getattr(f, "inertia", None)
    if J is None and isinstance(f, functools.partial) and f.args:
        J = getattr(getattr(f.args[0], "plant", None), "J", None)
    if J is None:
        raise ParameterError(
            "integrator method",
            "lgvi",
            "needs the rigid body's inertia: integrate a field whose first argument is a "
            "pdav LoopArrays (pdav.loop_arrays(scenario)), give the field an 'inertia' "
            "attribute, or use pdav.integrate.lgvi_step_torque with J and a torque field",
        )
    return jnp.asarray(J)


def lgvi_step(f: Callable, t: Array, R: Array, w: Array, h: Array):
    """The LGVI behind the ``(f, t, R, w, h) -> (R1, w1, aux)`` stepper interface.

    ``f(t, R, w) -> (omega_dot, aux)``; the torque is ``M = J omega_dot + w x J w``
    (eq:eom_1 solved back for the applied torque), ``J`` from :func:`inertia_of`.
    """
    J = inertia_of(f)

    def torque(t, R, w):
        wd, aux = f(t, R, w)
        return so3.matvec(J, wd) + so3.cross(w, so3.matvec(J, w)), aux

    R1, w1, aux, _ = lgvi_step_torque(J, torque, t, R, w, h)
    return R1, w1, aux


def closed_loop_torque(la, t: Array, R: Array, w: Array) -> tuple[Array, Array]:
    """Applied torque on the true plant under PDAV: ``u`` plus the external torque.

    ``u`` is eq:u_1 from the controller's model (:func:`pdav.control_torque`), the rest the
    plant's external torque (eq:eom_1, :func:`pdav.model.plant.external_torque`); ``la`` is a
    :class:`pdav.LoopArrays`. ``aux`` is the control torque ``u`` (N m).
    """
    ref = reference_state(la.ref, t)
    u, _ = control_torque(la.model, la.gains, R, w, ref)
    return u + external_torque(la.plant, R, w), u


@partial(
    jit,
    static_argnames=("torque_field", "n_samples", "steps_per_sample", "f_iterations", "w_iterations"),
)
def lgvi_flow(
    torque_field: Callable,
    args: object,
    J: Array,
    t0: Array,
    R0: Array,
    w0: Array,
    h: Array,
    n_samples: int,
    steps_per_sample: int,
    f_iterations: int = F_ITERATIONS,
    w_iterations: int = W_ITERATIONS,
) -> LgviFlow:
    """LGVI flow of ``torque_field(args, t, R, w) -> (M, aux)`` with inertia ``J``.

    Same sampling as :func:`pdav.integrate.sample_flow`: the state at ``t0 + k m h``,
    ``k = 1..n_samples``, ``m = steps_per_sample`` (the initial state is not included);
    ``h < 0`` integrates backward. Single trajectory; ``jax.vmap`` it over ``R0, w0``.
    """
    tq = partial(torque_field, args)
    _, aux0 = tq(t0, R0, w0)
    zero_aux = jax.tree_util.tree_map(jnp.zeros_like, aux0)
    zero_res = LgviResidual(jnp.zeros(()), jnp.zeros(()))

    def inner(carry, _):
        i, R, w, amax, rmax = carry
        R1, w1, aux, res = lgvi_step_torque(
            J, tq, t0 + i * h, R, w, h, f_iterations=f_iterations, w_iterations=w_iterations
        )
        amax = jax.tree_util.tree_map(lambda m, a: jnp.maximum(m, jnp.abs(a)), amax, aux)
        rmax = LgviResidual(*(jnp.maximum(m, r) for m, r in zip(rmax, res, strict=True)))
        return (i + 1, R1, w1, amax, rmax), None

    def outer(carry, _):
        i, R, w, _, _ = carry
        (i, R, w, amax, rmax), _ = jax.lax.scan(
            inner, (i, R, w, zero_aux, zero_res), None, length=steps_per_sample
        )
        return (i, R, w, amax, rmax), (t0 + i * h, R, w, amax, rmax)

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, zero_aux, zero_res)
    _, (t, R, w, amax, rmax) = jax.lax.scan(outer, init, None, length=n_samples)
    return LgviFlow(t, R, w, amax, rmax)
