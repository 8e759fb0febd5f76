"""True local stability of the spinning equilibria: time-invariant linearizations and Floquet.

Why the frozen analysis is not the answer (docs/design.md item 2): along an equilibrium of eq:cle
the body spins, ``R_e(t) = R_e(0) exp(t S(omega_e)) = Rz(W t) R_e(0)`` with ``W`` the
inertial spin rate (``+omega_d`` on both branches). In the paper's coordinates (``xi``
inertial, ``dw`` body) the linearization is ``x_dot = A(t) x`` with ``A(t) = P(t) A(0)
P(t)^-1``, ``P(t) = diag(Rz(W t), I)``: periodic with the spin period, with constant
eigenvalues. Those frozen eigenvalues (what eq:mat gives at one instant) are not the
characteristic exponents. In co-rotating coordinates ``xi = Rz(W t) xi'`` the system is
autonomous, ``x'_dot = (A(0) - K) x'`` with ``K = diag(W S(E3), 0)``: the frozen matrix
misses the frame's rotation ``K``.

This module computes the true exponents three independent ways:

1. :func:`true_linearization` with ``frame="body"``: ``jax.jacfwd`` of the closed loop in
   body perturbation coordinates ``R = R_e(t) exp(S(eta))``, ``omega = omega_e + dw``,
   which are time-invariant because the closed loop with a constant reference is invariant
   under ``R -> Rz(a) R``;
2. the same with ``frame="inertial"``: ``R = Rz(W t) exp(S(xi')) R_e(0)`` (``xi'`` equals
   the inertial ``xi`` at ``t = 0`` and every period);
3. :func:`floquet`: the monodromy matrix of the nonlinear closed loop over one spin period,
   by ``jax.jacfwd`` through pdav's own RKMK4 integrator, checked by central differences.

Both charts are full charts of SO(3) x R^3 (six states, no constraint). Their ``eta_3``
(``xi'`` along ``E3``) is a turn about the pointing axis: the direction along the orbit and
along the family ``zeta`` of eq:cle. It gives the exponent 0 (the trivial Floquet
multiplier 1 of a periodic orbit of an autonomous system) and is the only mode that is not
admissible: it moves the state to another member of the family, not away from it. It is
the paper's ``lambda_3 = 0``, ``v3 = e3``, which eq:constr excludes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit, jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav._results import Result
from pdav.analysis.linear.linearize import classify, clean, paper_order, real_stable_basis
from pdav.errors import ParameterError
from pdav.integrate import sample_flow
from pdav.model.control import commanded_omega_dot, errors
from pdav.model.equilibria import Equilibrium

__all__ = [
    "FRAMES",
    "TrueLinearization",
    "true_linearization",
    "perturb",
    "coordinates",
    "full_A",
    "Floquet",
    "floquet",
    "monodromy",
    "monodromy_fd",
    "default_steps",
    "closed_loop_field",
    "match_eigenvalues",
    "closed_form_exponents",
]

FRAMES = ("body", "inertial")
_E3 = jnp.array([0.0, 0.0, 1.0])


def closed_loop_field(args, t, R, w):
    """eq:cld_1 for a constant reference, in :func:`pdav.integrate.sample_flow`'s form.

    ``args = (ref_state, gains)``; the aux output is a dummy zero.
    """
    ref_state, gains = args
    wdot = commanded_omega_dot(errors(R, w, ref_state, gains), gains)  # eq:cld_1
    return wdot, jnp.zeros(())


def _rz(angle):
    return so3.rot_z(angle)


def perturb(eq: Equilibrium, x6: Array, frame: str = "body", t: float = 0.0) -> tuple[Array, Array]:
    """The state ``(R, omega)`` at time ``t`` (s) whose perturbation coordinates are ``x6``.

    ``frame="body"``: ``R = R_e(t) exp(S(eta))``, ``x6 = (eta [rad, body], dw [rad/s, body])``.
    ``frame="inertial"``: ``R = Rz(W t) exp(S(xi')) R_e(0)``, ``x6 = (xi' [rad], dw)``,
    with ``xi'`` in the frame co-rotating with the equilibrium (inertial at ``t = 0``).
    In both, ``omega = omega_e + dw`` (body). ``R_e(t) = R_e(0) exp(t S(omega_e))``.
    """
    _check_frame(frame)
    x6 = jnp.asarray(x6, dtype=float)
    w = eq.omega + x6[3:]
    if frame == "body":
        re_t = so3.matmul(eq.R, so3.expm_so3(t * eq.omega))
        return so3.matmul(re_t, so3.expm_so3(x6[:3])), w
    rot = _rz(eq.inertial_rate * t)
    return so3.matmul(rot, so3.matmul(so3.expm_so3(x6[:3]), eq.R)), w


def coordinates(
    eq: Equilibrium,
    R: Array,
    omega: Array,
    frame: str = "body",
    t: float = 0.0,
) -> Array:
    """Inverse of :func:`perturb`: ``x6`` of the state ``(R, omega)`` at time ``t`` (s)."""
    _check_frame(frame)
    if frame == "body":
        re_t = so3.matmul(eq.R, so3.expm_so3(t * eq.omega))
        rot = so3.logm_so3(so3.matmul(re_t.T, R))
    else:
        rz = _rz(eq.inertial_rate * t)
        rot = so3.logm_so3(so3.matmul(rz.T, so3.matmul(R, eq.R.T)))
    return jnp.concatenate([rot, omega - eq.omega])


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ParameterError("frame", frame, "must be 'body' or 'inertial'")


@jit_traced_cache(static_argnames=("frame",))  # jit, traced program on disk (~0.3 s a process)
def _true_A(eq: Equilibrium, frame: str) -> Array:
    """Jacobian of the closed loop in the time-invariant chart ``frame``, at ``t = 0``."""
    ref, gains = eq.ref_state, eq.gains

    def field(x):
        rot, dw = x[:3], x[3:]
        w = eq.omega + dw  # eq:delo
        E = so3.expm_so3(rot)
        if frame == "body":
            R = so3.matmul(eq.R, E)
            # E^-1 E_dot = S(omega - E^T omega_e): right-trivialised, so dexp^-1_{-eta}
            rot_dot = so3.dexpinv(rot, w - so3.matTvec(E, eq.omega))
        else:
            R = so3.matmul(E, eq.R)
            # E_dot E^-1 = S(E R_e(0) omega - W E3): left-trivialised, so dexp^-1_{xi'}
            spatial = so3.matvec(E, so3.matvec(eq.R, w)) - so3.dot(_E3, so3.matvec(eq.R, eq.omega)) * _E3
            rot_dot = so3.dexpinv(-rot, spatial)
        w_dot = commanded_omega_dot(errors(R, w, ref, gains), gains)  # eq:cld_1
        return jnp.concatenate([rot_dot, w_dot])

    return jax.jacfwd(field)(jnp.zeros(6))


def full_A(R: Array, omega: Array, ref_state, gains) -> Array:
    """Jacobian of eq:cld on SO(3) x R^3 in the paper's chart ``R(eps) = exp(eps S(xi)) R``.

    Same ``dw`` rows as :func:`pdav.analysis.linear.linearize.autodiff_A`; the ``xi`` rows are the variation
    of ``R_dot = R S(omega)`` itself, ``xi_dot = R dw`` (no tangency constraint). At an
    equilibrium this is the periodic ``A(t)`` at ``t = 0`` of the full system.
    """
    from pdav.analysis.linear.linearize import _omega_rate

    def field(x):
        xi, dw = x[:3], x[3:]
        return jnp.concatenate([R @ dw, _omega_rate(R, omega, ref_state, gains, xi, dw)])

    return jax.jacfwd(field)(jnp.zeros(6))


@dataclass(frozen=True)
class TrueLinearization(Result):
    """Time-invariant linearization of a spinning equilibrium (the true exponents).

    ``A`` (6x6) in the chart ``frame`` (see :func:`perturb` for the map back to ``(R,
    omega)``), eigenvalues (1/s) in the paper's order and unit eigenvectors (columns; within
    a repeated eigenvalue an orthonormal basis of its eigenspace), ``trivial`` the index of
    the neutral symmetry mode (``None`` if not found), ``admissible`` all other modes,
    dimensions of the stable/unstable/centre subspaces among them, a real basis (columns) of
    the stable subspace, and ``defective`` whether some eigenvalue lacks a full eigenspace.
    """

    frame: str
    A: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    trivial: int | None
    admissible: np.ndarray
    classification: str
    n_stable: int
    n_unstable: int
    n_center: int
    stable_basis: np.ndarray
    stable_modes: tuple[int, ...]
    defective: bool
    residual: float


def _eigen_clusters(A: np.ndarray, lam: np.ndarray, rel: float = 1e-7):
    """Eigenvectors by SVD null spaces of ``A - lambda I``, one cluster of equal
    eigenvalues at a time (so a double eigenvalue with a 2-D eigenspace gets two vectors)."""
    n = lam.size
    scale = max(1.0, float(np.max(np.abs(lam))))
    vecs = np.zeros((n, n), dtype=complex)
    done = np.zeros(n, dtype=bool)
    defective = False
    anorm = float(np.max(np.abs(A)))
    for k in range(n):
        if done[k]:
            continue
        members = [j for j in range(n) if not done[j] and abs(lam[j] - lam[k]) <= rel * scale]
        centre = np.mean(lam[members])
        _, sv, vh = np.linalg.svd(A.astype(complex) - centre * np.eye(n))
        m = len(members)
        if sv[n - m] > 1e-8 * anorm:
            defective = True
        basis = vh[n - m :].conj().T
        for i, j in enumerate(members):
            v = basis[:, i]
            v = v / np.linalg.norm(v)
            pivot = int(np.argmax(np.abs(v) >= (1.0 - 1e-8) * np.abs(v).max()))
            vecs[:, j] = v * np.conj(v[pivot]) / abs(v[pivot])
            done[j] = True
    return vecs, defective


def true_linearization(eq: Equilibrium, frame: str = "body") -> TrueLinearization:
    """The time-invariant linearization of the relative equilibrium ``eq`` by autodiff.

    ``frame="body"`` or ``"inertial"`` (co-rotating; see the module docstring); both give
    the same eigenvalues (the charts differ by the constant map ``xi' = R_e(0) eta``).
    Classification follows these exponents, the trivial symmetry mode excluded.
    """
    _check_frame(frame)
    A = clean(np.asarray(_true_A(eq, frame)))
    lam = np.linalg.eigvals(A)
    lam = lam[paper_order(lam)]
    scale = max(1.0, float(np.max(np.abs(lam))))
    lam = np.where(np.abs(lam.imag) <= 1e-9 * scale, lam.real + 0j, lam)
    vecs, defective = _eigen_clusters(A, lam)
    # the generator of the symmetry R -> Rz(a) R: E3 in space, R_e(0)^T E3 = +-e3 in the body
    g = np.zeros(6)
    e3 = np.array([0.0, 0.0, 1.0])
    g[:3] = np.asarray(eq.R).T @ e3 if frame == "body" else e3
    trivial = None
    for k in range(6):
        if abs(lam[k]) <= 1e-9 * scale and abs(np.vdot(g, vecs[:, k])) >= 1.0 - 1e-6:
            trivial = k
            vecs[:, k] = g.astype(complex)
            break
    admissible = np.ones(6, dtype=bool)
    if trivial is not None:
        admissible[trivial] = False
    name, n_s, n_u, n_c = classify(lam[admissible])
    stable, used = real_stable_basis(lam, vecs, admissible)
    residual = float(np.max(np.abs(A @ vecs - vecs * lam[None, :])) / np.max(np.abs(A)))
    return TrueLinearization(
        frame=frame,
        A=A,
        eigenvalues=lam,
        eigenvectors=vecs,
        trivial=trivial,
        admissible=admissible,
        classification=name,
        n_stable=n_s,
        n_unstable=n_u,
        n_center=n_c,
        stable_basis=stable,
        stable_modes=used,
        defective=defective,
        residual=residual,
    )


# --------------------------------------------------------------------------------------
# Floquet: monodromy of the nonlinear flow over one spin period
# --------------------------------------------------------------------------------------


def default_steps(eq: Equilibrium, h_lambda: float = 0.01, minimum: int = 256) -> int:
    """RKMK4 steps per period so that ``max |lambda| h <= h_lambda`` (a multiple of 64).

    ``lambda`` are the true exponents and the spin. RK4's relative error in a multiplier
    ``exp(lambda T)`` is about ``|lambda| T (|lambda| h)^4 / 120``: 1e-9 at ``h_lambda =
    0.01`` for the paper's gains.
    """
    lam = true_linearization(eq).eigenvalues
    rate = max(float(np.max(np.abs(lam))), abs(eq.spin))
    n = max(minimum, math.ceil(rate * eq.period / h_lambda))
    return 64 * math.ceil(n / 64)


@jit  # steps traced: one program for every scenario's step count (sample_flow)
def _flow_map(x0: Array, eq: Equilibrium, period: Array, steps: int) -> Array:
    """One period of the nonlinear closed loop in body coordinates: ``x(0) -> x(T)``.

    ``eta(T)`` is read as ``vee(R_e(T)^T R(T))`` (the skew part of ``exp(S(eta))``), a chart
    that agrees with ``eta`` to first order, which is all the monodromy needs.
    """
    R0 = so3.matmul(eq.R, so3.expm_so3(x0[:3]))
    w0 = eq.omega + x0[3:]
    h = period / steps
    _, R, w, _ = sample_flow(closed_loop_field, (eq.ref_state, eq.gains), 0.0, R0, w0, h, 1, steps)
    re_t = so3.matmul(eq.R, so3.expm_so3(period * eq.omega))
    eta = so3.vee(so3.matmul(re_t.T, R[-1]))
    return jnp.concatenate([eta, w[-1] - eq.omega])


@jit
def _flow_map_jac(x0: Array, eq: Equilibrium, period: Array, steps: int) -> tuple[Array, Array]:
    """``(d flow / d x0, flow(x0))``: the Jacobian by ``jacfwd``, the value as its aux. One
    program serves the monodromy and the differences of :func:`monodromy_fd` (a plain
    ``_flow_map`` would be a second compilation, 2-3 s, for 12 evaluations of 0.01 s)."""

    def both(x):
        y = _flow_map(x, eq, period, steps)
        return y, y

    return jax.jacfwd(both, has_aux=True)(x0)


def monodromy(eq: Equilibrium, steps: int | None = None) -> np.ndarray:
    """Monodromy matrix (6x6, body chart) by ``jax.jacfwd`` through RKMK4 over one period."""
    n = default_steps(eq) if steps is None else int(steps)
    jac, _ = _flow_map_jac(jnp.zeros(6), eq, jnp.asarray(eq.period), n)
    return np.asarray(jac)


def monodromy_fd(eq: Equilibrium, steps: int | None = None, rel_step: float = 1e-6) -> np.ndarray:
    """Monodromy by central differences of the same flow map (the independent check).

    Steps: ``rel_step`` rad in ``eta``, ``rel_step * max(|omega_d|, 1)`` rad/s in ``dw``,
    both divided by the largest multiplier ``max |exp(lambda T)|`` so that a perturbation
    of an unstable equilibrium stays as small at ``T`` as at 0. The truncation error is
    second order in the perturbation, the rounding error about ``1e-16 / rel_step``.
    """
    n = default_steps(eq) if steps is None else int(steps)
    period = jnp.asarray(eq.period)
    growth = float(np.max(np.abs(np.exp(true_linearization(eq).eigenvalues * eq.period))))
    cols = []
    for i in range(6):
        d = rel_step * (1.0 if i < 3 else max(abs(eq.spin), 1.0)) / max(growth, 1.0)
        e = jnp.zeros(6).at[i].set(d)
        plus = _flow_map_jac(e, eq, period, n)[1]
        minus = _flow_map_jac(-e, eq, period, n)[1]
        cols.append(np.asarray(plus - minus) / (2.0 * d))
    return np.array(cols).T


@dataclass(frozen=True)
class Floquet(Result):
    """Floquet analysis of one equilibrium over one spin period ``T = 2 pi / |omega_d|``.

    ``multipliers`` (eigenvalues of ``monodromy``) and ``exponents = log(mu) / T`` (1/s,
    principal branch: imaginary parts are defined modulo ``2 pi / T``), in the order that
    matches ``true_linearization(eq).eigenvalues``; ``fd_rel_error`` the largest difference
    between the autodiff and the finite-difference monodromy (in the scaled chart ``(eta,
    dw / |omega_d|)``) over the largest entry; ``expm_rel_error`` that between the monodromy
    and ``expm(A_body T)``.
    """

    period: float
    steps: int
    monodromy: np.ndarray
    multipliers: np.ndarray
    exponents: np.ndarray
    fd_rel_error: float
    expm_rel_error: float


def match_eigenvalues(reference: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` reordered to pair each with the nearest unused ``reference`` entry."""
    ref = np.asarray(reference)
    vals = list(np.asarray(values))
    out = np.zeros(ref.size, dtype=complex)
    for k in np.argsort(-np.abs(ref)):  # hardest (largest) first
        j = int(np.argmin([abs(v - ref[k]) for v in vals]))
        out[k] = vals.pop(j)
    return out


def floquet(eq: Equilibrium, steps: int | None = None, check_fd: bool = True) -> Floquet:
    """Floquet multipliers and exponents of the equilibrium ``eq`` (nonlinear flow).

    The body chart makes the relative equilibrium a fixed point of the period map, so its
    Jacobian there is the monodromy. ``steps`` RKMK4 steps per period (default
    :func:`default_steps`).
    """
    n = default_steps(eq) if steps is None else int(steps)
    T = eq.period
    M = monodromy(eq, n)
    tl = true_linearization(eq, "body")
    mu = match_eigenvalues(np.exp(tl.eigenvalues * T), np.linalg.eigvals(M))
    expo = np.log(mu.astype(complex)) / T
    s = np.diag([1.0, 1.0, 1.0] + [max(abs(eq.spin), 1.0)] * 3)
    s_inv = np.linalg.inv(s)
    fd_err = float("nan")
    if check_fd:
        Mfd = monodromy_fd(eq, n)
        fd_err = float(np.max(np.abs(s_inv @ (Mfd - M) @ s)) / np.max(np.abs(s_inv @ M @ s)))
    import scipy.linalg  # here: 0.15 s of import that only the monodromy check needs

    E = scipy.linalg.expm(tl.A * T)
    expm_err = float(np.max(np.abs(s_inv @ (E - M) @ s)) / np.max(np.abs(s_inv @ M @ s)))
    return Floquet(T, n, M, mu, expo, fd_err, expm_err)


def closed_form_exponents(eq: Equilibrium) -> np.ndarray:
    """The true exponents (1/s) in closed form, in the order of :func:`paper_order`.

    With a constant reference ``ds/dt = -gamma s`` holds exactly for the sliding variable
    ``s`` of eq:S (three exponents ``-gamma``); on ``s = 0`` the tilt obeys ``eta e_omega =
    -(Lambda + Psi) e_q``, which decays at ``-Lambda/eta`` (twice) at the desired equilibrium
    (``Psi = 0``) and grows at ``+(Lambda + 2)/eta`` (twice) at the antipodal one (``Psi = 2``,
    ``e_q`` flips sign); the symmetry about the pointing axis gives the exponent 0
    (docs/design.md item 6). A check on every numerical route, and what ``pdav linearize``
    shows without ``--floquet``.
    """
    lam, eta, gam = float(eq.gains.Lambda), float(eq.gains.eta), float(eq.gains.gamma)
    tilt = -lam / eta if eq.which == "desired" else (lam + 2.0) / eta
    ev = np.array([0.0, -gam, -gam, -gam, tilt, tilt], dtype=complex)
    return ev[paper_order(ev)]
