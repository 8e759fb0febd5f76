"""The forced LGVI step in the scalar-and-tuple form of the model source (Numba builds).

The method, its implicit equations and its Newton iterations are those of
:func:`pdav.integrate.lgvi.lgvi_step_torque` (JAX; read its module docstring), written for
registers (vectors 3-tuples, matrices row-major 9-tuples, the functions of
:mod:`pdav.model.equations`):

    h S(J W_k + h/2 M_k) = F_k J_d - J_d F_k^T,   R_{k+1} = R_k F_k,
    J W_{k+1} = F_k^T (J W_k + h/2 M_k) + h/2 M_{k+1}.

The two Jacobians that the JAX step takes by forward-mode autodiff are written out:

- the rotation equation's, ``d/df (a J f + b f x J f)``, by the derivatives of Rodrigues'
  coefficients (:func:`rotation_jacobian`); full Newton, :data:`F_ITERATIONS` sweeps;
- ``dM/dW`` of the applied torque by central differences (:func:`torque_jacobian`). The
  closed loop's torque is a quadratic polynomial in ``W`` (eq:u: terms linear in ``W``
  plus the model's gyroscopic ``W x J W``), for which a central difference is exact up to
  rounding at any spacing, so the simplified Newton matrix is the autodiff one to rounding.
  (A term that is not polynomial would make it approximate; the simplified iteration then
  only contracts a little slower, and the reported residual says whether it converged.)

Placeholders rebound per build (:mod:`pdav.integrate.compiled`): ``torque(t, R, w, args)
-> (M, aux)`` the applied body torque other than ``-W x J W`` (N m) and ``inertia(args)``
the true plant's ``J`` (kg m^2, 9-tuple). A test pins :func:`lgvi_step` to the JAX step.
"""

from __future__ import annotations

from math import cos, sin, sqrt

from pdav.model.equations import (
    axpy,
    cross,
    dot,
    expm_minus_eye,
    mm,
    mtv,
    mv,
    rodrigues_ab,
    scale,
    select,
    sub,
)

__all__ = [
    "solve3",
    "unit",
    "rotation_map",
    "rotation_jacobian_column",
    "rotation_jacobian",
    "solve_rotation",
    "torque_jacobian_column",
    "torque_jacobian",
    "lgvi_step",
    "lgvi_flow_step",
]

#: Newton sweeps of both LGVI forms (this one and :mod:`pdav.integrate.lgvi`, which explains them).
F_ITERATIONS = 3
W_ITERATIONS = 3
#: Below this ``|f|^2`` (rad^2) the derivatives of Rodrigues' coefficients come from their
#: series (closed forms lose ``eps / |f|^2`` to cancellation; the series' truncation is
#: below 1e-10 relative there). Only the Newton matrix uses them: its accuracy changes the
#: speed of convergence, not the solution.
JAC_SERIES_T2 = 1e-2
#: Spacing of the central differences of ``dM/dW``, relative to ``1 + |W|`` (rad/s).
JAC_REL_STEP = 1e-3


def torque(t, R, w, args):  # rebound per build: (M, aux)
    raise NotImplementedError


def inertia(args):  # rebound per build: J as a row-major 9-tuple
    raise NotImplementedError


def solve3(a, b):
    """``a^{-1} b`` for a row-major 3x3 ``a`` by the adjugate (columns' cross products)."""
    c0, c1, c2 = (a[0], a[3], a[6]), (a[1], a[4], a[7]), (a[2], a[5], a[8])
    r0, r1, r2 = cross(c1, c2), cross(c2, c0), cross(c0, c1)
    det = dot(c0, r0)
    return (dot(r0, b) / det, dot(r1, b) / det, dot(r2, b) / det)


def rotation_map(J, f):
    """``vee(F J_d - J_d F^T) = a J f + b f x J f`` for ``F = exp(S(f))`` (eq:expm's a, b)."""
    a, b = rodrigues_ab(f)
    jf = mv(J, f)
    return axpy(b, cross(f, jf), scale(a, jf))


def unit(k):
    """``e_k`` (``k`` = 0, 1, 2)."""
    return (select(k == 0, 1.0, 0.0), select(k == 1, 1.0, 0.0), select(k == 2, 1.0, 0.0))


def rotation_jacobian_column(J, f, a, b, jf, g, k):
    """Column ``k`` of :func:`rotation_jacobian`."""
    jc = (J[k], J[3 + k], J[6 + k])
    return axpy(f[k], g, axpy(b, sub(cross(f, jc), cross(jf, unit(k))), scale(a, jc)))


def rotation_jacobian(J, f):
    """``d rotation_map / df`` (row-major): ``a J + b (S(f) J - S(J f)) + (J f) grad(a)^T
    + (f x J f) grad(b)^T`` with ``grad(a) = 2 a'(t^2) f``, ``grad(b) = 2 b'(t^2) f``."""
    a, b = rodrigues_ab(f)
    t2 = dot(f, f)
    small = t2 < JAC_SERIES_T2
    t = sqrt(select(small, 1.0, t2))  # safe on the unused side of select (JAX evaluates both)
    s, c, sh = sin(t), cos(t), sin(0.5 * t)
    # a = sin t / t, b = 2 sin^2(t/2) / t^2; derivatives in t^2 (series: a, b's Taylor terms)
    da = select(small, -1.0 / 6.0 + t2 / 60.0 - t2 * t2 / 1680.0, (t * c - s) / (2.0 * t * t * t))
    db_closed = (t * s - 4.0 * sh * sh) / (2.0 * t * t * t * t)
    db = select(small, -1.0 / 24.0 + t2 / 360.0 - t2 * t2 / 13440.0, db_closed)
    jf = mv(J, f)
    g = axpy(2.0 * da, jf, scale(2.0 * db, cross(f, jf)))  # the outer products' left side
    c0 = rotation_jacobian_column(J, f, a, b, jf, g, 0)
    c1 = rotation_jacobian_column(J, f, a, b, jf, g, 1)
    c2 = rotation_jacobian_column(J, f, a, b, jf, g, 2)
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


def solve_rotation(J, g):
    """Solve ``rotation_map(J, f) = g`` by Newton from ``f = J^{-1} g``: ``(f, |r| / |g|)``."""
    f = solve3(J, g)
    for _ in range(F_ITERATIONS):
        f = sub(f, solve3(rotation_jacobian(J, f), sub(rotation_map(J, f), g)))
    r = sub(rotation_map(J, f), g)
    gn = sqrt(dot(g, g))
    return f, sqrt(dot(r, r)) / select(gn > 0.0, gn, 1.0)


def torque_jacobian_column(t, R, w, args, d, k):
    """``(M(w + d e_k) - M(w - d e_k)) / (2 d)``, ``2 d`` as represented."""
    e = unit(k)
    hi, lo = axpy(d, e, w), axpy(-d, e, w)
    return scale(1.0 / (hi[k] - lo[k]), sub(torque(t, R, hi, args)[0], torque(t, R, lo, args)[0]))


def torque_jacobian(t, R, w, args):
    """``dM/dW`` (row-major, N m s) at ``(t, R, w)`` by central differences (exact for a
    torque quadratic in ``W``; see the module docstring)."""
    d = JAC_REL_STEP * (1.0 + sqrt(dot(w, w)))
    c0 = torque_jacobian_column(t, R, w, args, d, 0)
    c1 = torque_jacobian_column(t, R, w, args, d, 1)
    c2 = torque_jacobian_column(t, R, w, args, d, 2)
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


def lgvi_step(t, R, w, h, args):
    """One forced LGVI step of ``h`` (s; negative integrates backward).

    Returns ``(R1, w1, aux, res_rotation, res_momentum)``: ``aux`` from the torque at the
    start state, the relative Newton residuals of :class:`pdav.integrate.lgvi.LgviResidual`.
    """
    J = inertia(args)
    m0, aux = torque(t, R, w, args)
    p0 = axpy(0.5 * h, m0, mv(J, w))  # J W_k + h/2 M_k
    f, res_f = solve_rotation(J, scale(h, p0))
    dF = expm_minus_eye(f)  # F - I, kept apart from I for accuracy
    rd = mm(R, dF)
    R1 = (R[0] + rd[0], R[1] + rd[1], R[2] + rd[2], R[3] + rd[3], R[4] + rd[4],
          R[5] + rd[5], R[6] + rd[6], R[7] + rd[7], R[8] + rd[8])  # fmt: skip
    c = axpy(1.0, mtv(dF, p0), p0)  # F^T (J W_k + h/2 M_k)
    t1 = t + h
    w1 = solve3(J, axpy(0.5 * h, m0, c))  # predictor: the trapezoid with M_{k+1} ~ M_k
    m1 = torque(t1, R1, w1, args)[0]
    D = torque_jacobian(t1, R1, w1, args)
    q = -0.5 * h
    newton = (J[0] + q * D[0], J[1] + q * D[1], J[2] + q * D[2], J[3] + q * D[3], J[4] + q * D[4],
              J[5] + q * D[5], J[6] + q * D[6], J[7] + q * D[7], J[8] + q * D[8])  # fmt: skip
    for _ in range(W_ITERATIONS):
        r = sub(sub(mv(J, w1), c), scale(0.5 * h, m1))
        w1 = sub(w1, solve3(newton, r))
        m1 = torque(t1, R1, w1, args)[0]
    r = sub(sub(mv(J, w1), c), scale(0.5 * h, m1))  # with the torque at the final iterate
    pn = sqrt(dot(c, c))
    return R1, w1, aux, res_f, sqrt(dot(r, r)) / select(pn > 0.0, pn, 1.0)


def lgvi_flow_step(t, R, w, h, args):
    """:func:`lgvi_step` in the batched loop's interface: the larger residual."""
    R1, w1, aux, res_f, res_w = lgvi_step(t, R, w, h, args)
    return R1, w1, aux, select(res_f > res_w, res_f, res_w)
