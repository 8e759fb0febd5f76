"""The paper's linearization eq:mat of eq:cld, and an independent Jacobian by autodiff.

Perturbation coordinates (eq:delR, eq:delo): ``R(eps) = exp(eps S(xi)) R`` with ``xi`` an
inertial rotation vector, body ``omega(eps) = omega + eps dw``; the state of eq:mat is
``x = (xi, dw)`` (rad, rad/s). :func:`paper_A` implements eq:mat with its blocks exactly as
printed (using eq:deqe, eq:Ddeqe, eq:deoe); :func:`autodiff_A` differentiates the closed loop
itself (:func:`pdav.model.control.errors` and :func:`pdav.model.control.commanded_omega_dot`, i.e.
eq:cld) with ``jax.jacfwd``. Both work at any state and reference, not only at equilibria.

:func:`frozen_eigen` gives the eigen-structure of ``A`` frozen at an equilibrium (what the
paper prints, Sec. des and Sec. anti); the true exponents of the spinning equilibria are in
:mod:`pdav.analysis.linear.floquet`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from pdav import so3
from pdav._results import Result
from pdav.model.arrays import GainArrays
from pdav.model.control import commanded_omega_dot, errors
from pdav.model.equilibria import Equilibrium
from pdav.model.reference import ReferenceState

__all__ = [
    "paper_A",
    "autodiff_A",
    "JacobianCheck",
    "jacobian_check",
    "EigenStructure",
    "frozen_eigen",
    "classify",
    "clean",
    "constraint_matrix",
    "paper_order",
    "PAPER_PHASE",
]

_E3 = jnp.array([0.0, 0.0, 1.0])
_I3 = jnp.eye(3)


def _outer(a: Array, b: Array) -> Array:
    return a[:, None] * b[None, :]


@jit_traced_cache  # jit, its traced program kept on disk (tracing it: ~0.2 s a process)
def paper_A(R: Array, omega: Array, ref_state: ReferenceState, gains: GainArrays) -> Array:
    """The matrix ``A`` (6x6) of eq:mat, ``x_dot = A x`` with ``x = (xi, dw)``.

    Every block is transcribed from the paper as printed, at the state ``(R, omega)`` (body
    rate, rad/s) and reference ``ref_state``; no simplification for equilibria is made.
    Units: ``Xi_xi`` 1/s, ``Xi_omega`` 1, ``Omega_xi`` 1/s^2, ``Omega_omega`` 1/s.
    """
    lam, eta, gam = gains.Lambda, gains.eta, gains.gamma
    S = so3.hat
    Rt = R.T
    q = R[:, 2]  # eq:q
    qd, qd_dot = ref_state.q_d, ref_state.q_d_dot
    wd_in = ref_state.R_d @ ref_state.omega_d  # R_d omega_d
    wd_dot_in = ref_state.R_d @ ref_state.omega_d_dot
    err = errors(R, omega, ref_state, gains)
    e_q, e_w, e_q_dot = err.e_q, err.e_omega, err.e_q_dot
    psi, psi_dot = err.Psi, err.Psi_dot
    q_dot = R @ S(omega) @ _E3  # eq:dq
    Re_q, Re_w = R @ e_q, R @ e_w
    lp = lam + psi
    # the xi-part of eq:deqe: e_q^eps = D xi
    D = Rt @ (S(S(qd) @ q) - S(qd) @ S(q))
    qqT = _outer(q, q)

    xi_xi = qqT @ S(R @ omega)  # eq:Ddelqint_3
    xi_w = (_I3 - qqT) @ R
    brace = (
        _outer(e_q, Re_w) @ S(Re_q)
        + _outer(e_q, Re_q) @ S(Re_w)
        + _outer(e_q_dot, qd) @ S(q)
        + lp
        * (
            Rt @ S(S(qd_dot) @ q + S(qd) @ q_dot)
            - Rt @ S(qd) @ S(R @ S(omega) @ _E3)
            - Rt @ S(qd_dot) @ S(q)
            - S(omega) @ Rt @ (S(S(qd) @ q) - S(qd) @ S(q))
        )
        + (_outer(e_q, Re_w) @ R + (psi_dot + gam * lp) * _I3) @ D
        + gam * _outer(e_q, qd) @ S(q)
        - (_outer(e_q, Re_q) @ R + eta * gam * _I3) @ Rt @ S(wd_in)
    )
    om_xi = Rt @ S(wd_dot_in) - S(omega) @ Rt @ S(wd_in) - brace / eta  # eq:mat, Omega_xi
    om_w = (
        S(Rt @ wd_in)
        - ((_outer(e_q, Re_q) @ R + eta * gam * _I3) + lp * (S(e_q) - S(Rt @ qd) @ S(_E3))) / eta
    )  # eq:mat, Omega_omega
    top = jnp.concatenate([xi_xi, xi_w], axis=1)
    bottom = jnp.concatenate([om_xi, om_w], axis=1)
    return jnp.concatenate([top, bottom], axis=0)


def _xi_rate(R: Array, omega: Array, xi: Array, dw: Array) -> Array:
    """``xi_dot`` from the variation of eq:cld_2, solved as in eq:Ddelqint_1..3.

    ``jax.jvp`` gives ``delta q_dot`` (eq:Ddelqalt) of ``q_dot = R(eps) S(omega(eps)) e3``;
    eq:Ddelq then leaves ``S(xi_dot) q = delta q_dot - S(xi) q_dot``, which fixes the part of
    ``xi_dot`` normal to ``q`` (``S(q)`` of it), and the tangency ``q . xi = 0`` fixes the
    part along ``q`` (``q . xi_dot = -xi . q_dot``).
    """

    def q_dot_of(eps):
        R_eps = so3.matmul(so3.expm_so3(eps * xi), R)  # eq:delR
        return R_eps @ (so3.hat(omega + eps * dw) @ _E3)  # eq:cld_2 with eq:delo

    q_dot, dq_dot = jax.jvp(q_dot_of, (0.0,), (1.0,))
    q = R[:, 2]
    normal = so3.cross(q, dq_dot - so3.cross(xi, q_dot))
    return normal - so3.dot(xi, q_dot) * q


def _omega_rate(R, omega, ref_state, gains, xi, dw):
    """``d/d eps`` of eq:cld_1 along ``R(eps) = exp(eps S(xi)) R``, ``omega + eps dw``."""

    def rhs(eps):
        R_eps = so3.matmul(so3.expm_so3(eps * xi), R)  # eq:delR
        w_eps = omega + eps * dw  # eq:delo
        return commanded_omega_dot(errors(R_eps, w_eps, ref_state, gains), gains)  # eq:cld_1

    return jax.jvp(rhs, (0.0,), (1.0,))[1]


@jit_traced_cache  # as paper_A (tracing jacfwd through eq:cld: ~0.4 s a process)
def autodiff_A(R: Array, omega: Array, ref_state: ReferenceState, gains: GainArrays) -> Array:
    """The autodiff counterpart of eq:mat: the same 6x6 map ``(xi, dw) -> (xi_dot, dw_dot)``.

    What "the same" must mean: the paper's ``x = (xi, dw)`` is not a chart of SO(3) x R^3.
    Its ``xi`` perturbs ``q`` on S^2 (``xi`` in ``T_q S^2``), and the ``xi`` row of eq:mat,
    eq:Ddelqint_3, is the variation of eq:cld_2 (``q_dot``), solved for ``xi_dot`` with the
    tangency ``q . xi = 0`` (which it keeps invariant). It is *not* the variation of
    ``R_dot = R S(omega)``, whose ``xi`` row would be ``xi_dot = R dw`` (the component along
    ``q``, a turn about the pointing axis, then integrates ``dw_3``). So:

    - ``xi`` row: ``jax.jvp`` of ``q_dot = R S(omega) e3`` under eq:delR/eq:delo, then the two
      algebraic steps eq:Ddelq -> eq:Ddelqint_3 (see ``_xi_rate``);
    - ``dw`` row: ``jax.jvp`` of eq:cld_1 (the controller's own code) under eq:delR/eq:delo,
      for every ``xi`` in R^3 (the closed loop depends on all of ``R``, not only on ``q``).

    ``jax.jacfwd`` over the six directions assembles the matrix. The Jacobian of the full
    SO(3) x R^3 flow in the same chart is :func:`pdav.analysis.linear.floquet.full_A`; the true exponents
    come from the time-invariant charts of :mod:`pdav.analysis.linear.floquet`.
    """

    def field(x):
        xi, dw = x[:3], x[3:]
        return jnp.concatenate([_xi_rate(R, omega, xi, dw), _omega_rate(R, omega, ref_state, gains, xi, dw)])

    # the map is linear in x: jacfwd at any point (0 here) is the matrix
    return jax.jacfwd(field)(jnp.zeros(6))


class JacobianCheck(NamedTuple):
    """``paper_A`` against ``autodiff_A``: ``max |A_p - A_ad|`` and that over ``max |A_ad|``."""

    max_abs_error: float
    max_rel_error: float


def jacobian_check(
    R: Array,
    omega: Array,
    ref_state: ReferenceState,
    gains: GainArrays,
) -> JacobianCheck:
    """Compare the printed eq:mat with the autodiff Jacobian at one state and reference.

    The relative error is taken against the largest entry of ``A`` (its entries span ten
    decades, 1e-4 .. 1e6, so an entrywise ratio would measure rounding of the small ones).
    """
    ap = np.asarray(paper_A(R, omega, ref_state, gains))
    ad = np.asarray(autodiff_A(R, omega, ref_state, gains))
    diff = float(np.max(np.abs(ap - ad)))  # NumPy: exact operations, no JAX dispatch each
    scale = float(np.max(np.abs(ad)))
    return JacobianCheck(diff, diff / scale if scale > 0.0 else diff)


# --------------------------------------------------------------------------------------
# Eigen-structure of A frozen at an equilibrium (Sec. eig)
# --------------------------------------------------------------------------------------

#: Below this fraction of ``max |A|`` an entry of ``A`` at an equilibrium is rounding: the
#: equilibria have exact zeros there, and ``exp(pi S(e1))`` leaves ``sin(pi) ~ 1.2e-16``
#: (times 1e3..1e6) in them.
CLEAN_THRESHOLD = 1e-12

#: How the paper (MATLAB) fixed the phase of its complex eigenvectors. LAPACK scales each
#: eigenvector to unit norm and makes its largest component real. In these circularly
#: polarized modes (the equilibria are symmetric about e3) the dw_1 and dw_2 components
#: (x entries 4 and 5) have exactly equal modulus, so which one LAPACK makes real, and the
#: sign, is decided by rounding. pdav applies the choice the paper printed:
#: ``(which, k) -> (component index, sign)`` for the upper-half-plane members v1, v2.
PAPER_PHASE: dict[tuple[str, int], tuple[int, float]] = {
    ("desired", 1): (3, -1.0),  # v1 = ... - 0.7071 e4 + 0.7071i e5
    ("desired", 2): (4, -1.0),  # v2 = ... + 0.7071i e4 - 0.7071 e5
    ("antipodal", 1): (4, 1.0),  # v1 = ... - 0.7071i e4 + 0.7071 e5
    ("antipodal", 2): (3, 1.0),  # v2 = ... + 0.7071 e4 + 0.7071i e5
}


@dataclass(frozen=True)
class EigenStructure(Result):
    """Eigen-structure of a 6x6 linearization, modes in the paper's order.

    Order: the complex pairs' upper-half-plane members by decreasing imaginary part
    (``lambda_1``, ``lambda_2``), then the real eigenvalues by decreasing value
    (``lambda_3``, ``lambda_4``), then the conjugates (``lambda_5 = conj lambda_1``,
    ``lambda_6 = conj lambda_2``). Eigenvalues in 1/s; eigenvectors unit 2-norm columns of
    ``x = (xi [rad], dw [rad/s])``.

    ``constraint`` is ``C`` of eq:constr, ``null_space`` an orthonormal basis of its null
    space (eq:null, columns), ``admissible[k]`` whether mode ``k`` takes part in solutions
    that satisfy eq:constr, ``n_stable``/``n_unstable``/``n_center`` the dimensions of the
    stable/unstable/centre subspaces within it, ``stable_basis`` a real basis (columns) of
    the admissible stable subspace (``Re v``, ``Im v`` of each stable pair, each stable real
    ``v``, in mode order), ``stable_modes`` the mode indices (0-based) it is built from,
    ``residual`` ``max |A V - V Lambda| / max |A|``.
    """

    A: np.ndarray
    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    constraint: np.ndarray
    null_space: np.ndarray
    admissible: np.ndarray
    classification: str
    n_stable: int
    n_unstable: int
    n_center: int
    stable_basis: np.ndarray
    stable_modes: tuple[int, ...]
    residual: float


def clean(A: np.ndarray, threshold: float = CLEAN_THRESHOLD) -> np.ndarray:
    """``A`` with the entries below ``threshold * max |A|`` set to exactly zero.

    Why: LAPACK balances a matrix (``dgebal``) before its eigen-decomposition, scaling rows
    and columns by powers of two chosen from the entries' sizes. Rounding residues of 1e-46
    .. 1e-13 in the antipodal ``A`` make it choose scalings of 2^100 and more, after which
    the computed eigenvectors are all but ``e3`` (numpy returns ``e3`` for every mode).
    """
    A = np.asarray(A, dtype=float)
    return np.where(np.abs(A) < threshold * np.max(np.abs(A)), 0.0, A)


def paper_order(eigenvalues: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Indices that sort eigenvalues into the paper's order (see :class:`EigenStructure`)."""
    ev = np.asarray(eigenvalues)
    scale = max(1.0, float(np.max(np.abs(ev))))
    cplx_up = [k for k in range(ev.size) if ev[k].imag > tol * scale]
    cplx_dn = [k for k in range(ev.size) if ev[k].imag < -tol * scale]
    real = [k for k in range(ev.size) if abs(ev[k].imag) <= tol * scale]
    cplx_up.sort(key=lambda k: -ev[k].imag)
    real.sort(key=lambda k: -ev[k].real)
    # each conjugate follows its partner's position
    dn = []
    for k in cplx_up:
        j = min(cplx_dn, key=lambda m: abs(ev[m] - np.conj(ev[k])))
        cplx_dn.remove(j)
        dn.append(j)
    return np.array(cplx_up + real + dn + cplx_dn, dtype=int)


def null_vector(A: np.ndarray, lam: complex) -> np.ndarray:
    """Unit vector spanning the (numerical) null space of ``A - lam I``, from the SVD.

    Independent of LAPACK's eigenvector scaling and balancing; for a simple eigenvalue the
    right singular vector of the smallest singular value is the eigenvector.
    """
    m = np.asarray(A, dtype=complex) - lam * np.eye(A.shape[0])
    _, _, vh = np.linalg.svd(m)
    v = vh[-1].conj()
    return v / np.linalg.norm(v)


def fix_phase(v: np.ndarray, pivot: int | None = None, sign: float = 1.0) -> np.ndarray:
    """Unit norm, and component ``pivot`` made real with the given sign.

    ``pivot=None`` is LAPACK's rule: the first component of largest modulus, made real and
    (pdav's choice where LAPACK leaves it to rounding) positive. A ``pivot`` whose modulus
    does not tie with the largest (to 1e-8) falls back to that rule.
    """
    v = np.asarray(v, dtype=complex)
    v = v / np.linalg.norm(v)
    mod = np.abs(v)
    if pivot is None or mod[pivot] < (1.0 - 1e-8) * mod.max():
        pivot = int(np.argmax(mod >= (1.0 - 1e-8) * mod.max()))
        sign = 1.0
    return sign * v * (np.conj(v[pivot]) / mod[pivot])


def classify(eigenvalues: np.ndarray, tol: float = 1e-9) -> tuple[str, int, int, int]:
    """Name the equilibrium type from its admissible eigenvalues (1/s).

    Returns ``(classification, n_stable, n_unstable, n_center)``. ``Re`` within ``tol *
    max |lambda|`` of zero counts as centre; a stable equilibrium with a complex pair is a
    focus, with real eigenvalues only a node.
    """
    ev = np.asarray(eigenvalues)
    scale = max(1.0, float(np.max(np.abs(ev)))) if ev.size else 1.0
    n_s = int(np.sum(ev.real < -tol * scale))
    n_u = int(np.sum(ev.real > tol * scale))
    n_c = int(ev.size - n_s - n_u)
    oscill = bool(np.any(np.abs(ev.imag) > tol * scale))
    if n_c:
        name = "non-hyperbolic"
    elif n_s and n_u:
        name = "saddle"
    elif n_s:
        name = "asymptotically stable " + ("focus" if oscill else "node")
    else:
        name = "unstable " + ("focus" if oscill else "node")
    return name, n_s, n_u, n_c


def constraint_matrix(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``C = [q^T 0]`` of eq:constr and an orthonormal basis of its null space (eq:null).

    The tangent-plane part is built from the canonical axes least aligned with ``q``
    (Gram-Schmidt), so for ``q = +-e3`` the basis is exactly ``{e1, e2, e4, e5, e6}``.
    """
    q = np.asarray(q, dtype=float)
    c = np.concatenate([q, np.zeros(3)])[None, :]
    order = np.argsort(np.abs(q), kind="stable")[:2]
    tangent: list[np.ndarray] = []
    for i in order:
        e = np.zeros(3)
        e[i] = 1.0
        e = e - (e @ q) * q
        for t in tangent:
            e = e - (e @ t) * t
        tangent.append(e / np.linalg.norm(e))
    basis = np.zeros((6, 5))
    basis[:3, 0], basis[:3, 1] = tangent
    basis[3:, 2:] = np.eye(3)
    return c, basis


def real_stable_basis(
    eigenvalues: np.ndarray, eigenvectors: np.ndarray, modes: np.ndarray, tol: float = 1e-9
) -> tuple[np.ndarray, tuple[int, ...]]:
    """Real basis (columns) of the span of the stable modes among ``modes`` (bool mask).

    A complex pair contributes ``Re v`` and ``Im v`` of its upper-half-plane member, a real
    mode its eigenvector; the columns are not orthogonalised, so at the antipodal
    equilibrium they are ``Re v1, Im v1, v4`` of Sec. anti.
    """
    ev = np.asarray(eigenvalues)
    scale = max(1.0, float(np.max(np.abs(ev))))
    cols, used = [], []
    for k in range(ev.size):
        if not modes[k] or ev[k].real >= -tol * scale or ev[k].imag < -tol * scale:
            continue
        v = eigenvectors[:, k]
        used.append(k)
        if abs(ev[k].imag) > tol * scale:
            cols += [v.real, v.imag]
        else:
            cols.append(v.real)
    if not cols:
        return np.zeros((eigenvectors.shape[0], 0)), ()
    return np.array(cols).T, tuple(used)


def frozen_eigen(eq: Equilibrium) -> EigenStructure:
    """Eigen-structure of eq:mat frozen at the equilibrium ``eq`` (the paper's analysis).

    Method: ``A`` from :func:`paper_A`, rounding residues removed (:func:`clean`), the
    eigenvalues by LAPACK, each eigenvector as the null vector of ``A - lambda I``
    (:func:`null_vector`), then unit norm and the paper's phase (:data:`PAPER_PHASE`).
    A mode is admissible when its eigenvector lies in the null space of ``C`` (eq:constr):
    the paper's argument that ``lambda_3 = 0`` (``v3 = e3``, xi along ``q``) does not partake.

    This is the *frozen* analysis: ``A`` is evaluated at ``t = 0`` while the body spins, so
    these are not the characteristic exponents (see :mod:`pdav.analysis.linear.floquet`). In particular the
    frozen stable subspace of the antipodal saddle (``Re v1, Im v1, v4``) is not the true
    one: ``v1`` has a component along the true unstable modes, and the nonlinear flow
    started along it leaves the saddle. For the tangent of the true stable manifold use
    ``true_linearization(eq, "inertial").stable_basis`` (the paper's chart at ``t = 0``).
    """
    A = clean(np.asarray(paper_A(eq.R, eq.omega, eq.ref_state, eq.gains)))
    lam = np.linalg.eigvals(A)
    order = paper_order(lam)
    lam = lam[order]
    scale = max(1.0, float(np.max(np.abs(lam))))
    # exact real/complex pairs: the conjugates of lambda_1, lambda_2 are taken as such
    n_up = int(np.sum(lam.imag > 1e-9 * scale))
    lam = np.where(np.abs(lam.imag) <= 1e-9 * scale, lam.real + 0j, lam)
    vecs = np.zeros((6, 6), dtype=complex)
    which = eq.which
    for k in range(6 - n_up):
        pivot, sign = PAPER_PHASE.get((which, k + 1), (None, 1.0))
        vecs[:, k] = fix_phase(null_vector(A, lam[k]), pivot, sign)
    for j in range(n_up):
        lam[6 - n_up + j] = np.conj(lam[j])
        vecs[:, 6 - n_up + j] = np.conj(vecs[:, j])
    residual = float(np.max(np.abs(A @ vecs - vecs * lam[None, :])) / np.max(np.abs(A)))
    c, basis = constraint_matrix(np.asarray(eq.q))
    admissible = np.abs(c @ vecs)[0] <= 1e-9
    name, n_s, n_u, n_c = classify(lam[admissible])
    stable, used = real_stable_basis(lam, vecs, admissible)
    return EigenStructure(
        A=A,
        eigenvalues=lam,
        eigenvectors=vecs,
        constraint=c,
        null_space=basis,
        admissible=admissible,
        classification=name,
        n_stable=n_s,
        n_unstable=n_u,
        n_center=n_c,
        stable_basis=stable,
        stable_modes=used,
        residual=residual,
    )
