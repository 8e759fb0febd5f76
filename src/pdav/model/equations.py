"""The one source of pdav's equations: geometry, references, plant, control law, closed loop.

Everything pdav integrates or differentiates is written here once, as plain Python
functions over scalars and tuples: vectors are 3-tuples, matrices row-major 9-tuples,
parameters flat arrays indexed by the named offsets of :mod:`pdav.model.layout`. Such
text is what both compilers accept unchanged:

- :mod:`pdav.model.backends` hands each function, with its globals rebound, to
  ``numba.njit`` (the fast single-trajectory and batched CPU kernels: nothing is allocated
  per step, the state lives in registers), to JAX (``sqrt``/``sin``/``cos``/``select``
  become ``jnp`` functions: the result traces, differentiates, vmaps and runs on GPUs),
  and to NumPy (scipy baselines, predictions).
- Branches are written as ``select(cond, a, b)`` so that JAX can trace them; both sides are
  evaluated, so every expression is kept finite on both sides (the "safe" arguments below).

Adding a term to the plant means editing :func:`external_torque` here (a new parameter is
declared once, as a field of :class:`pdav.model.params.Plant`, and read here by
``plant_offset``); every backend, integrator and analysis follows (docs/design.md). The
array-level JAX API (:mod:`pdav.model.control`, :mod:`pdav.model.plant`,
:mod:`pdav.model.reference`, :mod:`pdav.model.closed_loop`) wraps these functions.

The scalar geometry (hat-map algebra, Rodrigues eq:expm) lives in :mod:`pdav.so3_scalar` and
is re-exported here, so a backend built from this module carries it too.

Equation labels are the paper's (``docs/equations.md`` gives their numbers).
"""

from __future__ import annotations

from math import exp, sqrt  # rebound per backend

from pdav.model.layout import (
    G_ETA,
    G_GAMMA,
    G_LAMBDA,
    P_ARM,
    P_F_P,
    P_GRAVITY,
    P_J,
    P_J_INV,
    P_M_P,
    P_MASS,
    REF_CONSISTENT,
    REF_SEG0,
    REF_SPIN,
    SEG_ANGLE,
    SEG_AXIS,
    SEG_C,
    SEG_DURATION,
    SEG_PSI_BEFORE,
    SEG_STRIDE,
    SEG_T0,
    plant_offset,
)
from pdav.so3_scalar import (
    add,
    axpy,
    branch,
    cross,
    dexpinv,
    dot,
    expm,
    expm_minus_eye,
    fmax,
    fmin,
    mat9,
    mm,
    mtv,
    mv,
    rodrigues_ab,
    rodrigues_poly,
    rodrigues_trig,
    rot_z,
    scale,
    select,
    select3,
    select9,
    sinc_poly,
    sub,
    times_expm,
    vec3,
)

__all__ = [
    "select",
    "branch",
    "fmin",
    "fmax",
    "select3",
    "select9",
    "cross",
    "dot",
    "axpy",
    "scale",
    "sub",
    "add",
    "mv",
    "mtv",
    "mm",
    "mat9",
    "vec3",
    "sinc_poly",
    "rodrigues_poly",
    "rodrigues_trig",
    "rodrigues_ab",
    "expm_minus_eye",
    "expm",
    "times_expm",
    "dexpinv",
    "rot_z",
    "min_snap",
    "reference",
    "errors",
    "commanded_omega_dot",
    "external_torque",
    "known_torque",
    "control_torque",
    "plant_omega_dot",
    "closed_loop",
    "closed_loop_at",
    "dmet",
    "flow_distances",
    "clip",
    "actuator_axis",
    "held_omega_dot",
    "gyro_reading",
]

# --- references ---------------------------------------------------------------------------------


def min_snap(tau):
    """Minimum-snap profile ``35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`` and its first two
    derivatives in ``tau``, with ``tau`` clipped to [0, 1] (rest before and after)."""
    tau = fmin(fmax(tau, 0.0), 1.0)
    w = 1.0 - tau
    s = tau**4 * (35.0 - 84.0 * tau + 70.0 * tau * tau - 20.0 * tau**3)
    ds = 140.0 * tau**3 * w**3
    dds = 420.0 * tau * tau * w * w * (1.0 - 2.0 * tau)
    return s, ds, dds


def reference(t, ref, r_start):
    """The reference at time ``t`` (s): ``(R_d, q_d, q_d_dot, omega_d, omega_d_dot)``.

    ``ref`` is the segment table (:mod:`pdav.model.layout`), ``r_start`` (K, 9) the pointing
    rotation at each segment's start. Segments follow one another, so at most one moves:
    the last one that has started is evaluated. Kinds (docs/design.md, the references):
    ``paper`` gives ``R_d = R_p``, ``omega_d = spin e3``, ``omega_d_dot = 0`` literally;
    ``consistent`` gives ``R_d = R_p Rz(psi)`` with ``omega_d`` its true body rate.
    """
    nk = r_start.shape[0]
    k = 0
    for j in range(1, nk):
        k = select(t >= ref[REF_SEG0 + SEG_STRIDE * j + SEG_T0], j, k)
    base = REF_SEG0 + SEG_STRIDE * k
    spin, consistent = ref[REF_SPIN], ref[REF_CONSISTENT]
    axis = (ref[base + SEG_AXIS], ref[base + SEG_AXIS + 1], ref[base + SEG_AXIS + 2])
    t0, dur, angle = ref[base + SEG_T0], ref[base + SEG_DURATION], ref[base + SEG_ANGLE]
    ck, psi_before = ref[base + SEG_C], ref[base + SEG_PSI_BEFORE]
    s, ds, dds = min_snap((t - t0) / dur)
    theta = angle * s
    theta_dot = angle * ds / dur
    theta_ddot = angle * dds / (dur * dur)
    rs = (r_start[k, 0], r_start[k, 1], r_start[k, 2], r_start[k, 3], r_start[k, 4],
          r_start[k, 5], r_start[k, 6], r_start[k, 7], r_start[k, 8])  # fmt: skip
    r_p = mm(expm(scale(theta, axis)), rs)
    q_d = (r_p[2], r_p[5], r_p[8])
    w_in = scale(theta_dot, axis)  # inertial rate of the pointing frame
    a_in = scale(theta_ddot, axis)
    q_d_dot = cross(w_in, q_d)
    # consistent kind: R_d = R_p Rz(psi), psi_dot = spin - c_k theta_dot
    psi = spin * t - psi_before - ck * theta
    psi_dot = spin - ck * theta_dot
    psi_ddot = -ck * theta_ddot
    r_c = mm(r_p, rot_z(psi))
    w_tot = axpy(psi_dot, q_d, w_in)
    w_tot_dot = axpy(psi_dot, q_d_dot, axpy(psi_ddot, q_d, a_in))
    is_c = consistent > 0.5
    r_d = select9(is_c, r_c, r_p)
    omega_d = select3(is_c, mtv(r_c, w_tot), (0.0, 0.0, spin))
    omega_d_dot = select3(is_c, mtv(r_c, w_tot_dot), (0.0, 0.0, 0.0))  # d/dt(R_d^T w) = R_d^T w_dot
    return r_d, q_d, q_d_dot, omega_d, omega_d_dot


# --- the control law (eq:u) -------------------------------------------------------------------


def errors(R, w, r_d, q_d, q_d_dot, om_d, om_d_dot, gains):
    """``(Psi, Psi_dot, e_q, e_q_dot, e_omega, s, alpha)`` at ``(R, w)`` (body frame).

    eq:psi, eq:eq, eq:eo, eq:dpsi, eq:deq, eq:S and eq:u's alpha.
    """
    q = (R[2], R[5], R[8])
    psi = 1.0 - dot(q, q_d)  # eq:psi
    e_q = mtv(R, cross(q_d, q))  # eq:eq
    w_db = mtv(R, mv(r_d, om_d))  # R^T R_d omega_d
    e_w = sub(w, w_db)  # eq:eo
    q_dot = mv(R, (w[1], -w[0], 0.0))  # eq:dq, R S(w) e3
    e_q_dot = sub(mtv(R, axpy(1.0, cross(q_d_dot, q), cross(q_d, q_dot))), cross(w, e_q))  # eq:deq
    psi_dot = dot(e_q, e_w)  # eq:dpsi: R e_q . R e_omega = e_q . e_omega (R orthogonal)
    alpha = sub(cross(w, w_db), mtv(R, mv(r_d, om_d_dot)))  # eq:u
    s = axpy(gains[G_LAMBDA] + psi, e_q, scale(gains[G_ETA], e_w))  # eq:S
    return psi, psi_dot, e_q, e_q_dot, e_w, s, alpha


def commanded_omega_dot(psi, psi_dot, e_q, e_q_dot, s, alpha, gains):
    """The closed-loop body acceleration eq:cld_1 that the control law imposes (rad/s^2)."""
    lam = gains[G_LAMBDA] + psi
    return sub(
        scale(-1.0 / gains[G_ETA], axpy(lam, e_q_dot, axpy(psi_dot, e_q, scale(gains[G_GAMMA], s)))), alpha
    )  # eq:cld_1


P_FRICTION = plant_offset("friction")  # 3, viscous bearing friction c (N m s/rad, body)


def external_torque(p, R, w):
    """``M_p + S(d e3) F_p - S(d e3) m g R^T E3 - diag(c) omega`` about the pivot, body axes
    (N m; eq:eom_1 and, not in the paper, the bearing's viscous friction).

    The thrust acts at the centre of mass ``d e3``. This is the one place a torque on the
    body is written: every integrator, the linearization and the control law read it.
    """
    m, d, g = p[P_MASS], p[P_ARM], p[P_GRAVITY]
    r = (0.0, 0.0, d)
    grav = (m * g * R[6], m * g * R[7], m * g * R[8])  # m g R^T E3
    friction = (p[P_FRICTION] * w[0], p[P_FRICTION + 1] * w[1], p[P_FRICTION + 2] * w[2])
    return sub(sub(axpy(1.0, vec3(p, P_M_P), cross(r, vec3(p, P_F_P))), cross(r, grav)), friction)


def known_torque(p, R, w):
    """The paper's ``f = M_p - S(d e3) m g R^T E3 - S(omega) J omega`` (eq:u), plus thrust
    and friction: every torque but the control's."""
    return sub(external_torque(p, R, w), cross(w, mv(mat9(p, P_J), w)))


def control_torque(model, gains, R, w, r_d, q_d, q_d_dot, om_d, om_d_dot):
    """Control torque ``u`` (N m, body) of eq:u_1 from the controller's plant ``model``.

    ``u = J (eq:cld_1) - f``: with a perfect model the plant then follows eq:cld exactly.
    Returns ``(u, (Psi, Psi_dot, e_q, e_q_dot, e_omega, s, alpha))``.
    """
    err = errors(R, w, r_d, q_d, q_d_dot, om_d, om_d_dot, gains)
    psi, psi_dot, e_q, e_q_dot, e_w, s, alpha = err
    wd_cmd = commanded_omega_dot(psi, psi_dot, e_q, e_q_dot, s, alpha, gains)
    u = sub(mv(mat9(model, P_J), wd_cmd), known_torque(model, R, w))  # eq:u_1
    return u, err


def plant_omega_dot(p, R, w, u):
    """``J omega_dot + S(omega) J omega = u + M_p - S(d e3) m g R^T E3`` (eq:eom_1), solved."""
    return mv(mat9(p, P_J_INV), axpy(1.0, u, known_torque(p, R, w)))


def closed_loop_at(R, w, plant, model, gains, r_d, q_d, q_d_dot, om_d, om_d_dot):
    """The true plant under eq:u at one reference state: ``(omega_dot, Psi, e_omega3, u)``."""
    u, err = control_torque(model, gains, R, w, r_d, q_d, q_d_dot, om_d, om_d_dot)
    return plant_omega_dot(plant, R, w, u), err[0], err[4][2], u


def closed_loop(t, R, w, plant, model, gains, ref, r_start):
    """Closed-loop body acceleration at time ``t`` and the diagnostics ``(Psi, e_omega3, u)``.

    The attitude obeys ``R_dot = R S(omega)`` (eq:eom_2); the integrators handle that part.
    """
    r_d, q_d, q_d_dot, om_d, om_d_dot = reference(t, ref, r_start)
    return closed_loop_at(R, w, plant, model, gains, r_d, q_d, q_d_dot, om_d, om_d_dot)


def dmet(q1, w1, q2, w2):
    """The paper's distance ``Psi(q1, q2) + |w1 - w2|`` on ``S^2 x R^3`` (eq:dmet).

    It adds the dimensionless ``Psi`` (eq:psi) to a rate in rad/s, as the paper does.
    """
    dw = sub(w1, w2)
    return (1.0 - dot(q1, q2)) + sqrt(dot(dw, dw))


def flow_distances(R, w, q_d, om_d, psi):
    """``(d_desired, d_saddle, Psi)``: eq:dmet to ``(q_d, omega_d)`` and to the antipodal
    saddle ``(-q_d, -omega_d)`` (eq:anti), and ``Psi`` (eq:psi) passed through."""
    q = (R[2], R[5], R[8])
    mq = (-q_d[0], -q_d[1], -q_d[2])
    mw = (-om_d[0], -om_d[1], -om_d[2])
    return dmet(q, w, q_d, om_d), dmet(q, w, mq, mw), psi


# --- the hardware of the sampled loop (issue 14; docs/implementation.md) ------------------------
# Not in the paper: the actuator and gyro of pdav.model.implementation. Written here so that
# the Numba kernel of the sampled loop and its JAX form (autodiff of the one-sample map) share
# one text. Over JAX or NumPy arrays these functions act element-wise on (3,) axes.


def clip(x, lim):
    """``x`` clipped to ``[-lim, lim]`` (``lim >= 0``; ``inf``: no limit)."""
    return fmin(fmax(x, -lim), lim)


def actuator_axis(z0, c, s, w_b, rate, lag, slew):
    """Actuator state ``z(s)`` of ``z_dot = clip(w_b (c - z), +-rate)``, ``z(0) = z0``, under a
    held command ``c``, one axis (N m; ``s`` in s, ``w_b`` rad/s, ``rate`` N m/s).

    ``lag``/``slew``: whether the actuator has a first-order lag / a rate limit (static).
    Closed form: while ``|w_b (c - z)| > rate`` the state slews at ``+-rate`` until ``|c - z|
    = rate / w_b`` (at ``s_1 = (|c - z0| - rate / w_b) / rate``), then decays as ``c - (c -
    z(s_1)) exp(-w_b (s - s_1))``. Without a lag: a pure slew ``z0 + clip(c - z0, rate s)``;
    without a rate limit: the plain lag; with neither, ``z = c``.
    """
    if not (lag or slew):
        return c
    if not lag:
        return z0 + clip(c - z0, rate * s)
    e0 = c - z0
    if not slew:
        return c - e0 * exp(-w_b * s)
    knee = rate / w_b
    mag = abs(e0)
    sgn = select(e0 < 0.0, -1.0, 1.0)
    slewing = mag > knee
    s1 = select(slewing, (mag - knee) / rate, 0.0)
    ramp = z0 + sgn * rate * s
    # fmax(., 0): the unused branch must not overflow (its gradient would be NaN in JAX)
    tail = c - sgn * knee * exp(-w_b * fmax(s - s1, 0.0))
    big = select(s <= s1, ramp, tail)
    small = c - e0 * exp(-w_b * s)
    return select(slewing, big, small)


def held_omega_dot(p, R, w, z0, c, s, act, lag, slew):
    """eq:eom_1 under the held command ``c`` (3-tuple, N m) at ``s`` s into the hold.

    The torque on the body is ``clip(z(s), +-limit)`` per axis (:func:`actuator_axis`);
    ``act = (w_b, rate, limit_x, limit_y, limit_z)``.
    """
    w_b, rate = act[0], act[1]
    tau = (
        clip(actuator_axis(z0[0], c[0], s, w_b, rate, lag, slew), act[2]),
        clip(actuator_axis(z0[1], c[1], s, w_b, rate, lag, slew), act[3]),
        clip(actuator_axis(z0[2], c[2], s, w_b, rate, lag, slew), act[4]),
    )
    return plant_omega_dot(p, R, w, tau)


def gyro_reading(w, bias, sigma, n, rng):
    """``clip(omega + bias + sigma n, +-range)`` per axis (rad/s): the gyro at a sample."""
    return (
        clip(w[0] + bias[0] + sigma * n[0], rng),
        clip(w[1] + bias[1] + sigma * n[1], rng),
        clip(w[2] + bias[2] + sigma * n[2], rng),
    )
