"""The closed loop and RKMK4 compiled to machine code with Numba: the fast single path.

Why a second implementation beside the JAX one: a single trajectory is a long chain of
tiny dependent operations. XLA on the CPU dispatches each fused kernel separately, which
costs about 8 us per RKMK4 step of this closed loop (some 280 kernels a step); the same
arithmetic compiled by Numba into one loop costs well under 1 us. JAX stays the engine for
everything that needs autodiff, vmap over many states, or a GPU; this module exists only
so that one simulation of the paper scenario takes about a second. The two are checked
against each other to rounding in the tests, which also makes each an independent check
of the other.

Vectors are 3-tuples and matrices row-major 9-tuples, so nothing is allocated per step.
Every formula mirrors :mod:`pdav.model.control`, :mod:`pdav.model.plant` and :mod:`pdav.model.reference`
and cites the same equations.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from pdav.model.closed_loop import LoopArrays

__all__ = ["pack", "run_chunk"]

_JIT = {"cache": True, "fastmath": False, "nogil": True}


@nb.njit(**_JIT)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(**_JIT)
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@nb.njit(**_JIT)
def _axpy(s, a, b):  # s a + b
    return (s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2])


@nb.njit(**_JIT)
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@nb.njit(**_JIT)
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@nb.njit(**_JIT)
def _mv(m, v):
    return (
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    )


@nb.njit(**_JIT)
def _mtv(m, v):
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


@nb.njit(**_JIT)
def _mm(a, b):
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )


@nb.njit(**_JIT)
def _expm_minus_eye(u):
    """``exp(S(u)) - I`` by Rodrigues (eq:expm), formed apart from the identity.

    Same series switch as :func:`pdav.so3.expm_so3`; ``1 - cos t = 2 sin^2(t/2)`` avoids
    the cancellation whose one-signed error would otherwise accumulate in ``R``.
    """
    t2 = _dot(u, u)
    if t2 < 1e-8:
        a = 1.0 - t2 / 6.0 + t2 * t2 / 120.0
        b = 0.5 - t2 / 24.0 + t2 * t2 / 720.0
    else:
        t = math.sqrt(t2)
        a = math.sin(t) / t
        sh = math.sin(0.5 * t) / t
        b = 2.0 * sh * sh
    x, y, z = u
    return (
        -b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z,
        a * z + b * x * y, -b * (x * x + z * z), -a * x + b * y * z,
        -a * y + b * x * z, a * x + b * y * z, -b * (x * x + y * y),
    )  # fmt: skip


@nb.njit(**_JIT)
def _expm(u):
    d = _expm_minus_eye(u)
    return (d[0] + 1.0, d[1], d[2], d[3], d[4] + 1.0, d[5], d[6], d[7], d[8] + 1.0)


@nb.njit(**_JIT)
def _times_expm(R, u):
    """``R exp(S(u))`` as ``R + R (exp(S(u)) - I)``: the small increment is formed apart
    from the identity, so the rounding of each step is that of one addition to ``R``."""
    rd = _mm(R, _expm_minus_eye(u))
    return (R[0] + rd[0], R[1] + rd[1], R[2] + rd[2], R[3] + rd[3], R[4] + rd[4],
            R[5] + rd[5], R[6] + rd[6], R[7] + rd[7], R[8] + rd[8])  # fmt: skip


@nb.njit(**_JIT)
def _dexpinv(u, v):
    uv = _cross(u, v)
    return _axpy(1.0 / 12.0, _cross(u, uv), _axpy(0.5, uv, v))


@nb.njit(**_JIT)
def _reference(t, ref, r_start):
    """Mirror of :func:`pdav.model.reference.reference_state`; ``ref`` packs the segment table."""
    nk = r_start.shape[0]
    spin, consistent = ref[0], ref[1]
    k = 0
    for j in range(nk):
        if t >= ref[2 + 9 * j + 3]:
            k = j
    base = 2 + 9 * k
    axis = (ref[base], ref[base + 1], ref[base + 2])
    t0, dur, angle = ref[base + 3], ref[base + 4], ref[base + 5]
    ck, psi_before = ref[base + 6], ref[base + 7]
    tau = min(max((t - t0) / dur, 0.0), 1.0)
    w = 1.0 - tau
    s = tau**4 * (35.0 - 84.0 * tau + 70.0 * tau * tau - 20.0 * tau**3)
    ds = 140.0 * tau**3 * w**3
    dds = 420.0 * tau * tau * w * w * (1.0 - 2.0 * tau)
    theta = angle * s
    theta_dot = angle * ds / dur
    theta_ddot = angle * dds / (dur * dur)
    rs = r_start[k]
    r_p = _mm(_expm(_scale(theta, axis)), (rs[0], rs[1], rs[2], rs[3], rs[4], rs[5], rs[6], rs[7], rs[8]))
    q_d = (r_p[2], r_p[5], r_p[8])
    w_in = _scale(theta_dot, axis)
    a_in = _scale(theta_ddot, axis)
    q_d_dot = _cross(w_in, q_d)
    if consistent > 0.5:
        psi = spin * t - psi_before - ck * theta
        psi_dot = spin - ck * theta_dot
        psi_ddot = -ck * theta_ddot
        c, sn = math.cos(psi), math.sin(psi)
        r_d = _mm(r_p, (c, -sn, 0.0, sn, c, 0.0, 0.0, 0.0, 1.0))
        w_tot = _axpy(psi_dot, q_d, w_in)
        w_tot_dot = _axpy(psi_dot, q_d_dot, _axpy(psi_ddot, q_d, a_in))
        return r_d, q_d, q_d_dot, _mtv(r_d, w_tot), _mtv(r_d, w_tot_dot)
    return r_p, q_d, q_d_dot, (0.0, 0.0, spin), (0.0, 0.0, 0.0)


@nb.njit(**_JIT)
def _known_torque(p, R, w):
    """``f`` of eq:u (plus thrust torque) for the packed plant ``p``."""
    jw = (p[0] * w[0] + p[1] * w[1] + p[2] * w[2],
          p[3] * w[0] + p[4] * w[1] + p[5] * w[2],
          p[6] * w[0] + p[7] * w[1] + p[8] * w[2])  # fmt: skip
    m, d, g = p[18], p[19], p[20]
    r = (0.0, 0.0, d)
    grav = (m * g * R[6], m * g * R[7], m * g * R[8])  # m g R^T E3
    ext = _sub(_axpy(1.0, (p[21], p[22], p[23]), _cross(r, (p[24], p[25], p[26]))), _cross(r, grav))
    return _sub(ext, _cross(w, jw))


@nb.njit(**_JIT)
def _rhs(t, R, w, plant, model, gains, ref, r_start):
    """Closed-loop body acceleration and diagnostics ``(Psi, e_omega3, u)``."""
    lam0, eta, gamma = gains[0], gains[1], gains[2]
    r_d, q_d, q_d_dot, om_d, om_d_dot = _reference(t, ref, r_start)
    q = (R[2], R[5], R[8])
    psi = 1.0 - _dot(q, q_d)  # eq:psi
    e_q = _mtv(R, _cross(q_d, q))  # eq:eq
    w_db = _mtv(R, _mv(r_d, om_d))
    e_w = _sub(w, w_db)  # eq:eo
    q_dot = _mv(R, (w[1], -w[0], 0.0))  # eq:dq, R S(w) e3
    e_q_dot = _sub(_mtv(R, _axpy(1.0, _cross(q_d_dot, q), _cross(q_d, q_dot))), _cross(w, e_q))  # eq:deq
    psi_dot = _dot(e_q, e_w)  # eq:dpsi
    alpha = _sub(_cross(w, w_db), _mtv(R, _mv(r_d, om_d_dot)))
    lam = lam0 + psi
    s = _axpy(lam, e_q, _scale(eta, e_w))  # eq:S
    wd_cmd = _sub(
        _scale(-1.0 / eta, _axpy(lam, e_q_dot, _axpy(psi_dot, e_q, _scale(gamma, s)))), alpha
    )  # eq:cld_1
    u = _sub(_mv(model, wd_cmd), _known_torque(model, R, w))  # eq:u_1
    tau = _axpy(1.0, u, _known_torque(plant, R, w))
    wdot = _mv((plant[9], plant[10], plant[11], plant[12], plant[13], plant[14],
                plant[15], plant[16], plant[17]), tau)  # fmt: skip  # eq:eom_1
    return wdot, psi, e_w[2], u


@nb.njit(**_JIT)
def run_chunk(t0, i0, R0, w0, h, n_samples, sps, plant, model, gains, ref, r_start):
    """RKMK4 from ``(R0, w0)`` at step index ``i0`` (time ``t0 + i h``).

    Returns ``(R (n, 9), w (n, 3), amax (n, 6))`` at the ends of the ``n_samples``
    sample intervals; ``amax`` holds the per-step maxima of ``Psi``, ``|e_omega3|``,
    ``|u_1..3|`` and ``|u|`` over each interval. Mirrors :func:`pdav.integrate.rkmk4_step`.
    """
    R_out = np.empty((n_samples, 9))
    w_out = np.empty((n_samples, 3))
    a_out = np.zeros((n_samples, 6))
    R = (R0[0], R0[1], R0[2], R0[3], R0[4], R0[5], R0[6], R0[7], R0[8])
    w = (w0[0], w0[1], w0[2])
    i = i0
    for k in range(n_samples):
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        a4 = 0.0
        a5 = 0.0  # noqa: E702
        for _ in range(sps):
            t = t0 + i * h
            k1w, psi, ew3, u = _rhs(t, R, w, plant, model, gains, ref, r_start)
            a0 = max(a0, abs(psi))
            a1 = max(a1, abs(ew3))  # noqa: E702
            a2 = max(a2, abs(u[0]))
            a3 = max(a3, abs(u[1]))
            a4 = max(a4, abs(u[2]))  # noqa: E702
            a5 = max(a5, math.sqrt(_dot(u, u)))
            k1u = w
            u2 = _scale(0.5 * h, k1u)
            w2 = _axpy(0.5 * h, k1w, w)
            k2w = _rhs(t + 0.5 * h, _mm(R, _expm(u2)), w2, plant, model, gains, ref, r_start)[0]
            k2u = _dexpinv(u2, w2)
            u3 = _scale(0.5 * h, k2u)
            w3 = _axpy(0.5 * h, k2w, w)
            k3w = _rhs(t + 0.5 * h, _mm(R, _expm(u3)), w3, plant, model, gains, ref, r_start)[0]
            k3u = _dexpinv(u3, w3)
            u4 = _scale(h, k3u)
            w4 = _axpy(h, k3w, w)
            k4w = _rhs(t + h, _mm(R, _expm(u4)), w4, plant, model, gains, ref, r_start)[0]
            k4u = _dexpinv(u4, w4)
            s6 = h / 6.0
            du = _scale(s6, _axpy(2.0, k2u, _axpy(2.0, k3u, _axpy(1.0, k1u, k4u))))
            w = _axpy(s6, _axpy(2.0, k2w, _axpy(2.0, k3w, _axpy(1.0, k1w, k4w))), w)
            R = _times_expm(R, du)
            i += 1
        for j in range(9):
            R_out[k, j] = R[j]
        w_out[k, 0] = w[0]
        w_out[k, 1] = w[1]
        w_out[k, 2] = w[2]  # noqa: E702
        a_out[k, 0] = a0
        a_out[k, 1] = a1
        a_out[k, 2] = a2  # noqa: E702
        a_out[k, 3] = a3
        a_out[k, 4] = a4
        a_out[k, 5] = a5  # noqa: E702
        if not (math.isfinite(w[0]) and math.isfinite(w[1]) and math.isfinite(w[2])):
            return R_out[: k + 1], w_out[: k + 1], a_out[: k + 1]
    return R_out, w_out, a_out


def _pack_plant(p) -> np.ndarray:
    return np.concatenate(
        [
            np.asarray(p.J).reshape(9),
            np.asarray(p.J_inv).reshape(9),
            [float(p.m), float(p.d), float(p.g)],
            np.asarray(p.M_p),
            np.asarray(p.F_p),
        ]
    ).astype(np.float64)


def pack(la: LoopArrays) -> tuple[np.ndarray, ...]:
    """Flatten :class:`LoopArrays` into the float64 arrays :func:`run_chunk` takes."""
    ra = la.ref
    nk = np.asarray(ra.t0).shape[0]
    table = np.zeros(2 + 9 * nk)
    table[0], table[1] = float(ra.spin), float(ra.consistent)
    for k in range(nk):
        b = 2 + 9 * k
        table[b : b + 3] = np.asarray(ra.axes[k])
        table[b + 3] = float(ra.t0[k])
        table[b + 4] = float(ra.durations[k])
        table[b + 5] = float(ra.angles[k])
        table[b + 6] = float(ra.c[k])
        table[b + 7] = float(ra.psi_before[k])
    g = la.gains
    gains = np.array([float(g.Lambda), float(g.eta), float(g.gamma)])
    r_start = np.asarray(ra.r_start).reshape(nk, 9).copy()
    return _pack_plant(la.plant), _pack_plant(la.model), gains, table, r_start
