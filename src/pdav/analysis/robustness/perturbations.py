"""Perturbations ``F(s)`` at the plant input: their linear effect on the loop and the
nonlinear closed loop with them, flown by pdav's one RKMK4."""

from __future__ import annotations

import math
from functools import partial
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np

from pdav.analysis.linear.linear_model import broken_loop
from pdav.analysis.robustness.loop_model import LoopModel
from pdav.integrate.lie_rk import rkmk4_step
from pdav.model import plant as plant_mod
from pdav.model.arrays import plant_arrays
from pdav.model.control import control_torque
from pdav.model.equilibria import Equilibrium, equilibrium
from pdav.model.params import Scenario

__all__ = ["Perturbation", "perturbed_rate", "perturbed_flows", "perturbed_flow"]


# --------------------------------------------------------------------------------------
# Perturbations F(s) at the plant input, linear and nonlinear
# --------------------------------------------------------------------------------------


class Perturbation(NamedTuple):
    """``F_i(s)`` on the torque deviation of each channel, first order: ``z_i' = -a_i z_i +
    v_i``, ``(F v)_i = c_i z_i + d_i v_i`` with ``v = u - u_eq`` (N m). ``F = I`` is
    ``a = 1, c = 0, d = 1``; it leaves pdav's loop exactly as it is."""

    a: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @staticmethod
    def identity() -> Perturbation:
        return Perturbation(np.ones(3), np.zeros(3), np.ones(3))

    @staticmethod
    def gain(i: int, k: float) -> Perturbation:
        """A real gain ``k`` on channel ``i``."""
        p = Perturbation.identity()
        p.d[i] = k
        return p

    @staticmethod
    def phase_lag(i: int, lag_deg: float, w: float) -> Perturbation:
        """The all-pass ``(a - s)/(a + s)`` on channel ``i``: unit gain, ``lag_deg`` of phase
        lag at ``w`` rad/s (``a = w / tan(lag/2)``), ``(a - s)/(a + s) = -1 + 2a/(s + a)``."""
        p = Perturbation.identity()
        a = w / math.tan(math.radians(lag_deg) / 2.0)
        p.a[i], p.c[i], p.d[i] = a, 2.0 * a, -1.0
        return p

    @staticmethod
    def disk(delta: np.ndarray, w: float, scale: float, a_max: float) -> Perturbation:
        """``F_i = (1 + delta_i(s)/2)/(1 - delta_i(s)/2)`` with ``delta_i(s) = scale |delta_i|
        sgn_i (a_i - s)/(a_i + s)``, an all-pass (times a sign) that equals ``scale delta_i``
        at ``s = jw``: so ``||delta_i||_inf = scale |delta_i|``, inside the disk at every
        frequency when ``scale < 1``. A ``delta_i`` within 1e-2 rad of the real axis is
        taken as the static real ``scale |delta_i| sgn(Re delta_i)`` (same norm, so still
        inside for ``scale < 1``; an all-pass for so small a phase would need a pole far
        below or far above the loop's rates), and so is one whose ``a_i`` exceeds
        ``a_max`` (too fast for the integrator's step)."""
        p = Perturbation.identity()
        for i, dl in enumerate(np.asarray(delta, dtype=complex)):
            k = scale * abs(dl)
            ph = math.atan2(dl.imag, dl.real)  # (-pi, pi]
            if abs(math.sin(ph)) < 1e-2:
                kk = math.copysign(k, dl.real)
                p.d[i] = (1.0 + kk / 2.0) / (1.0 - kk / 2.0)
                continue
            sgn = 1.0
            if ph > 0.0:  # a sign flip adds pi: the all-pass then needs a lag of pi - ph
                sgn, ph = -1.0, ph - math.pi
            lag = -ph  # in [0, pi)
            a = w / math.tan(lag / 2.0)
            if not a <= a_max:  # static: delta = sgn k (the all-pass at s -> 0)
                kk = sgn * k
                p.d[i] = (1.0 + kk / 2.0) / (1.0 - kk / 2.0)
                continue
            kk = sgn * k
            b1 = (1.0 - kk / 2.0) / (1.0 + kk / 2.0)
            a0 = a * b1
            p.a[i], p.c[i], p.d[i] = a0, a - b1 * a0, b1
        return p

    def response(self, w: float) -> np.ndarray:
        """``F_i(jw)`` (complex, per channel)."""
        return self.c / (1j * w + self.a) + self.d


def perturbed_rate(lm: LoopModel, p: Perturbation) -> float:
    """Largest real part (1/s) of the linear loop with ``F`` at the plant input.

    ``x' = A_p x + B_p (C_z z + D_z K x)``, ``z' = K x - a z``; a static channel
    (``c_i = 0``) has no ``z_i`` (it would only add its own, unobservable pole ``-a_i``).
    """
    dyn = np.nonzero(np.asarray(p.c) != 0.0)[0]
    d = np.diag(p.d)
    top = np.hstack([lm.A_p + lm.B_p @ d @ lm.K, lm.B_p[:, dyn] * np.asarray(p.c)[dyn][None, :]])
    bottom = np.hstack([lm.K[dyn], -np.diag(np.asarray(p.a)[dyn])])
    return float(np.max(np.linalg.eigvals(np.vstack([top, bottom])).real))


def _field(eq: Equilibrium, plant, model, u_eq, p: Perturbation):
    """The closed loop with ``F`` between the control law and the plant (constant reference)."""

    def f(t, R, y):  # noqa: N803  (y = (omega, z): the rate and F's states)
        w, z = y
        u, _ = control_torque(model, eq.gains, R, w, eq.ref_state)  # eq:u
        v = u - u_eq
        applied = u_eq + p.c * z + p.d * v
        return (plant_mod.omega_dot(plant, R, w, applied), v - p.a * z), None  # eq:eom_1

    return f


def _flow(eq, plant, model, u_eq, p, x0, h, n_samples, steps_per_sample):
    from pdav.analysis.linear.floquet import coordinates, perturb

    f = _field(eq, plant, model, u_eq, p)
    R0, w0 = perturb(eq, x0, "body")

    def inner(_, carry):
        i, R, w, z = carry  # noqa: N806
        R1, (w1, z1), _ = rkmk4_step(f, i * h, R, (w, z), h, rate=lambda y: y[0])  # noqa: N806
        return i + 1, R1, w1, z1

    def outer(carry, _):
        # a traced trip count, as in pdav.integrate.sample_flow: one compilation for every step
        carry = jax.lax.fori_loop(0, steps_per_sample, inner, carry)
        i, R, w, _ = carry  # noqa: N806
        return carry, coordinates(eq, R, w, "body", i * h)

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, jnp.zeros(3))
    _, x = jax.lax.scan(outer, init, None, length=n_samples)
    return x


@partial(jit, static_argnames=("n_samples",))
def _flows(eq, plant, model, u_eq, ps, x0, h, n_samples, steps_per_sample):
    """:func:`_flow` vmapped over a batch of perturbations (leading axis of ``ps``)."""

    def one(p):
        return _flow(eq, plant, model, u_eq, p, x0, h, n_samples, steps_per_sample)

    return jax.vmap(one)(ps)


def perturbed_flows(
    scenario: Scenario, ps: list[Perturbation], x0: np.ndarray, *, duration: float, step: float,
    n_samples: int, spin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Nonlinear closed loop near the desired equilibrium with ``F`` at the plant input.

    One run per perturbation in ``ps``, all from body-chart coordinates ``x0``
    (:func:`pdav.analysis.linear.floquet.perturb`) with ``z = 0``; returns the sample times (s)
    and the body-chart coordinates there (len(ps), n_samples, 6). pdav's plant
    (:func:`pdav.model.plant.omega_dot`) and control law
    (:func:`pdav.model.control.control_torque`), the constant reference of Sec. eig, RKMK4
    at ``step`` s. ``F = I`` reproduces pdav's loop (tests/test_margins.py).
    """
    eq = equilibrium(scenario, "desired", spin=spin)
    u_eq = np.asarray(broken_loop(eq, scenario, "body").u_eq)
    sps = max(1, round(duration / step / n_samples))
    # NumPy arrays, as Perturbation declares: the jitted _flows takes them as float64 JAX arrays
    stacked = Perturbation(*(np.array([q[k] for q in ps], dtype=float) for k in range(3)))
    x = _flows(eq, plant_arrays(scenario.plant), plant_arrays(scenario.controller_plant), jnp.asarray(u_eq),
               stacked, jnp.asarray(x0, dtype=float), float(step), n_samples, sps)  # fmt: skip
    t = np.arange(1, n_samples + 1) * sps * step
    return t, np.asarray(x)


def perturbed_flow(
    scenario: Scenario, p: Perturbation, x0: np.ndarray, *, duration: float, step: float, n_samples: int,
    spin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`perturbed_flows` for one perturbation: times (s) and coordinates (n, 6)."""
    t, x = perturbed_flows(scenario, [p], x0, duration=duration, step=step, n_samples=n_samples, spin=spin)
    return t, x[0]
