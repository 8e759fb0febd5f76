"""The forced Lie group variational integrator: order, SO(3) drift, reversibility, agreement.

Every flow here runs through one of a few compiled harnesses with the step size and the
number of steps as traced arguments, so the whole file compiles each integrator once.
"""

from __future__ import annotations

from functools import partial

from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdav import so3
from pdav.errors import ParameterError
from pdav.integrate import STEPPERS, adaptive_flow, rkmk4_step, sample_flow
from pdav.integrate.lgvi import (
    closed_loop_torque,
    inertia_of,
    lgvi_flow,
    lgvi_step,
    lgvi_step_torque,
    solve_discrete_rotation,
)
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays
from pdav.model.params import Reference, Scenario

# an off-equilibrium start (0.37 rad from q_d, 100 rad/s spin error): the loop is
# strongly nonlinear here, so the tests exercise every term of eq:u and eq:eom
R0 = so3.expm_so3(jnp.array([0.3, -0.2, 0.1]))
W0 = jnp.array([20.0, -10.0, 900.0])
T = 0.002  # s


@pytest.fixture(scope="module")
def la():
    # a non-trivial plant: gravity torque and propeller drag on, and a controller model
    # with a 10 % wrong inertia, so the applied torque is not the controller's belief
    sc = Scenario(reference=Reference(segments=()))
    sc = Scenario(
        plant=sc.plant.__class__(propeller_torque=(1e-4, -2e-4, 3e-4), mass=0.05, arm=0.02),
        controller_model=sc.plant.__class__(
            inertia=tuple(tuple(1.1 * x for x in row) for row in sc.plant.inertia)
        ),
        reference=sc.reference,
    )
    return loop_arrays(sc)


def _field(la, t, R, w):
    return closed_loop_rhs(la, t, R, w), jnp.zeros(())


@jit
def _lgvi(la, R, w, h, n):
    tq = partial(closed_loop_torque, la)

    def body(i, c):
        R, w, r = c
        R1, w1, _, res = lgvi_step_torque(la.plant.J, tq, i * h, R, w, h)
        return R1, w1, jnp.maximum(r, jnp.maximum(res.rotation, res.momentum))

    return jax.lax.fori_loop(0, n, body, (R, w, jnp.asarray(0.0)))


@jit
def _rk(la, R, w, h, n):
    f = partial(_field, la)

    def body(i, c):
        R1, w1, _ = rkmk4_step(f, i * h, c[0], c[1], h)
        return R1, w1

    return jax.lax.fori_loop(0, n, body, (R, w))


@pytest.fixture(scope="module")
def reference(la):
    """RKMK4 with 16000 steps over T (h = 1.25e-7 s): error ~1e-12 rad/s, far below LGVI's."""
    return _rk(la, R0, W0, T / 16000, 16000)


def _err(a, b):
    return float(jnp.max(jnp.abs(a[1] - b[1]))), float(jnp.max(jnp.abs(a[0] - b[0])))


def test_second_order(la, reference):
    errs = []
    for n in (100, 200, 400, 800):
        R, w, res = _lgvi(la, R0, W0, T / n, n)
        errs.append(_err((R, w), reference))
        assert float(res) < 1e-14  # Newton converged to rounding at every step
    ew = np.array([e[0] for e in errs])
    eR = np.array([e[1] for e in errs])
    order_w = np.log2(ew[:-1] / ew[1:])
    order_R = np.log2(eR[:-1] / eR[1:])
    # a symmetric method has even order; the LGVI is 2nd order: halving h quarters the error
    assert np.all(np.abs(order_w - 2.0) < 0.05), order_w
    assert np.all(np.abs(order_R - 2.0) < 0.05), order_R


def test_agrees_with_rkmk4_and_adaptive(la, reference):
    # the adaptive Dopri8 reference is an independent integrator (R in R^9, diffrax)
    Ra, wa, _ = adaptive_flow(_field, la, 0.0, R0, W0, jnp.array([T]), rtol=1e-12, atol=1e-12)
    assert float(jnp.max(jnp.abs(wa[-1] - reference[1]))) < 1e-8
    R1, w1, _ = _lgvi(la, R0, W0, T / 400, 400)
    R2, w2, _ = _lgvi(la, R0, W0, T / 800, 800)
    err2 = float(jnp.max(jnp.abs(w2 - wa[-1])))
    assert err2 < 1e-5 * 900.0  # h = 2.5e-6 s: a 2nd-order error of ~1e-6 relative
    # a symmetric method's error expands in even powers of h: Richardson extrapolation
    # removes the h^2 term, and what is left must be far smaller if both integrators
    # converge to the same solution
    w_rich = (4.0 * w2 - w1) / 3.0
    R_rich = (4.0 * R2 - R1) / 3.0
    assert float(jnp.max(jnp.abs(w_rich - wa[-1]))) < 1e-3 * err2
    assert float(jnp.max(jnp.abs(R_rich - Ra[-1]))) < 1e-3 * float(jnp.max(jnp.abs(R2 - Ra[-1])))


def test_so3_drift(la):
    # 20000 steps (0.1 s at h = 5e-6 s): R is only multiplied by exponentials, so the drift
    # is a random walk of rounding, ~sqrt(n) * 1e-16 ~ 1.4e-14
    R, _, _ = _lgvi(la, R0, W0, 5e-6, 20000)
    assert float(so3.orthogonality_error(R)) < 1e-13


def test_forward_then_backward_returns(la, reference):
    n = 400
    R1, w1, _ = _lgvi(la, R0, W0, T / n, n)
    Rb, wb, _ = _lgvi(la, R1, w1, -T / n, n)
    back_err = max(float(jnp.max(jnp.abs(wb - W0))) / 900.0, float(jnp.max(jnp.abs(Rb - R0))))
    # symmetric: the return error is rounding (amplified by the flow), not truncation; the
    # one-way truncation error at this step is ~2e-3 rad/s, i.e. 1e9 times larger
    assert back_err < 1e-11
    trunc = _err((R1, w1), reference)[0] / 900.0
    assert back_err < 1e-6 * trunc
    # RKMK4 is not symmetric: its return error is its truncation error
    Rr, wr = _rk(la, R0, W0, T / n, n)
    Rrb, wrb = _rk(la, Rr, wr, -T / n, n)
    assert float(jnp.max(jnp.abs(wrb - W0))) / 900.0 > 100 * back_err


def test_single_step_is_symmetric(la):
    R1, w1, _ = _lgvi(la, R0, W0, 1e-5, 1)
    # the backward step should start at t = h; the reference is constant, so t = 0 is the same
    Rb, wb, _ = _lgvi(la, R1, w1, -1e-5, 1)
    assert float(jnp.max(jnp.abs(wb - W0))) < 1e-12 * 900
    assert float(jnp.max(jnp.abs(Rb - R0))) < 1e-14


def test_rotation_solve_large_angles():
    J = jnp.asarray(Scenario().plant.J)
    Jd = 0.5 * jnp.trace(J) * jnp.eye(3) - J
    rng = np.random.default_rng(1)
    f_true = jnp.asarray(rng.normal(size=(4, 3))) * jnp.array([1e-6, 1e-3, 0.1, 0.3])[:, None]
    F = so3.expm_so3(f_true)
    g = so3.vee(F @ Jd - Jd @ jnp.swapaxes(F, -1, -2))  # the left side, built from its solution
    f, res = jit(jax.vmap(solve_discrete_rotation, in_axes=(None, 0)))(J, g)
    assert float(jnp.max(res)) < 1e-15
    assert float(jnp.max(jnp.abs(f - f_true))) < 1e-14


def test_free_rigid_body_conserves_spatial_momentum():
    # M = 0: the LGVI preserves the momentum map R J W exactly (Lee, Leok, McClamroch)
    J = jnp.asarray(Scenario().plant.J)

    def free(t, R, w):
        return jnp.zeros(3), jnp.zeros(())

    @jit
    def run(R, w):
        def body(i, c):
            R1, w1, _, _ = lgvi_step_torque(J, free, 0.0, c[0], c[1], 2e-4)
            return R1, w1

        return jax.lax.fori_loop(0, 5000, body, (R, w))

    w_free = jnp.array([300.0, -200.0, 500.0])
    R, w = run(R0, w_free)
    p0 = R0 @ (J @ w_free)
    p1 = R @ (J @ w)
    assert float(jnp.max(jnp.abs(p1 - p0)) / jnp.max(jnp.abs(p0))) < 1e-12
    e0, e1 = w_free @ J @ w_free, w @ J @ w
    # energy is not exactly conserved but stays bounded (no drift) for a variational method
    assert abs(float(e1 - e0) / float(e0)) < 1e-3


def test_relative_equilibria_under_the_discrete_flow():
    # with w along the principal axis e3 and zero errors, M = 0 and the discrete map has the
    # relative equilibrium as a fixed point (up to its spin phase): exact at the focus
    lae = loop_arrays(Scenario(reference=Reference(segments=())))
    Wd = jnp.array([0.0, 0.0, 1000.0])
    R, w, _ = _lgvi(lae, jnp.eye(3, dtype=jnp.float64), Wd, 5e-6, 2000)
    assert float(jnp.max(jnp.abs(R[:, 2] - jnp.array([0.0, 0.0, 1.0])))) < 1e-15
    assert float(jnp.max(jnp.abs(w - Wd))) < 1e-12
    # at the saddle, R_e = exp(pi S(e1)) carries sin(pi) ~ 1.2e-16 of rounding; that
    # perturbation grows at the true unstable exponent (Lambda + 2)/eta = 2083 1/s (the
    # frozen eq:mat predicts 2367 1/s): the double-precision limit of the manifold study
    # strongly typed (a NumPy angle): a weakly typed R would compile _lgvi again (3 s cold)
    Re = so3.rot_x(np.float64(np.pi))
    We = jnp.array([0.0, 0.0, -1000.0])
    dev = []
    for n in (1000, 2000):
        R, w, _ = _lgvi(lae, Re, We, 5e-6, n)
        dev.append(float(jnp.linalg.norm(w - We)))
    rate = np.log(dev[1] / dev[0]) / (1000 * 5e-6)
    assert abs(rate - (25e6 + 2.0) / 12e3) < 0.01 * 2083.0, rate


def test_stepper_interface_matches_torque_form(la):
    assert STEPPERS["lgvi"] is lgvi_step
    n = 200
    _, R, w, _ = sample_flow(_field, la, 0.0, R0, W0, T / n, 1, n, method="lgvi")
    Rt, wt, _ = _lgvi(la, R0, W0, T / n, n)
    # M = J w_dot + w x J w reproduces u + external torque to rounding
    assert float(jnp.max(jnp.abs(w[-1] - wt))) < 1e-9
    assert float(jnp.max(jnp.abs(R[-1] - Rt))) < 1e-13


def test_lgvi_flow_vmapped(la):
    rng = np.random.default_rng(0)
    Rs = so3.expm_so3(jnp.asarray(rng.normal(size=(3, 3)) * 0.2))
    ws = W0 + jnp.asarray(rng.normal(size=(3, 3)) * 10.0)
    run = jax.vmap(lgvi_flow, in_axes=(None, None, None, None, 0, 0, None, None, None))
    out = run(closed_loop_torque, la, la.plant.J, 0.0, Rs, ws, T / 100, 2, 50)
    assert out.w.shape == (3, 2, 3) and out.t.shape == (3, 2)
    assert float(jnp.max(out.residual_max.momentum)) < 1e-14
    assert float(jnp.max(out.residual_max.rotation)) < 1e-14
    for k in range(3):
        Rk, wk, _ = _lgvi(la, Rs[k], ws[k], T / 100, 100)
        assert float(jnp.max(jnp.abs(out.w[k, -1] - wk))) < 1e-10
        assert float(jnp.max(jnp.abs(out.R[k, -1] - Rk))) < 1e-14


def test_plain_field_without_inertia_is_refused():
    def f(t, R, w):
        return jnp.zeros(3), jnp.zeros(())

    with pytest.raises(ParameterError, match="inertia"):
        inertia_of(f)


# --- the Numba LGVI (pdav.integrate.lgvi_source) pinned to this JAX step ----------------------


@jit
def _jax_step(la, t, R, w, h):
    R1, w1, aux, res = lgvi_step_torque(la.plant.J, partial(closed_loop_torque, la), t, R, w, h)
    return R1, w1, res.rotation, res.momentum


@jit
def _jax_dM_dW(la, t, R, w):
    return jax.jacfwd(lambda v: closed_loop_torque(la, t, R, v)[0])(w)


def _inertia(rng) -> tuple:
    """A physical inertia (kg m^2): moments obeying the triangle inequality, random axes."""
    a, b = rng.uniform(2e-5, 9e-5, 2)
    c = rng.uniform(abs(a - b) + 1e-6, a + b - 1e-6)
    q = np.asarray(so3.expm_so3(jnp.asarray(rng.normal(size=3))))
    j = q @ np.diag([a, b, c]) @ q.T
    return tuple(map(tuple, 0.5 * (j + j.T)))


def _random_loop(rng):
    """A random plant and a different controller model (inertia, mass, arm, thrust,
    propeller torque), random gains, either reference kind with moving segments."""
    from pdav.model.params import Gains, Plant, Segment

    def plant():
        return Plant(  # the inertia about the centre of mass: every mass and arm is a body
            inertia=_inertia(rng),
            inertia_about="centre_of_mass",
            mass=rng.uniform(0.01, 0.2),
            arm=rng.uniform(0.0, 0.1),
            propeller_torque=tuple(rng.uniform(-0.5, 0.5, 3) * 1e-3),
            thrust=tuple(rng.uniform(-0.5, 0.5, 3)),
        )

    segs = tuple(
        Segment(
            axis=tuple(rng.normal(size=3)), angle_deg=rng.uniform(-120, 120), duration=rng.uniform(0.05, 2.0)
        )
        for _ in range(2)
    )
    ref = Reference(
        kind=str(rng.choice(["paper", "consistent"])), spin=rng.uniform(-1500, 1500), hold=0.1, segments=segs
    )
    # Lambda / eta and gamma bounded so that h |J^-1 dM/dW| stays well below 1 at h <= 2e-6 s
    gains = Gains(Lambda=rng.uniform(1e4, 5e7), eta=rng.uniform(1e3, 5e4), gamma=rng.uniform(1.0, 2e3))
    return loop_arrays(Scenario(plant=plant(), controller_model=plant(), gains=gains, reference=ref))


@pytest.mark.parametrize("seed", range(12))
def test_numba_step_matches_jax(seed):
    """The same step from random loops and states: R to 1e-13, omega to 1e-12 relative (a
    few hundred operations, each rounding once, and the Newton iterates converged to
    rounding in both), residuals both at rounding (below 1e-13), and dM/dW by central
    differences equal to forward-mode autodiff (exact for a torque quadratic in omega)."""
    from pdav.integrate.compiled import lgvi_kernels, pack

    rng = np.random.default_rng(seed)
    la = _random_loop(rng)
    packed = tuple(pack(la))
    R = np.asarray(so3.expm_so3(jnp.asarray(rng.uniform(-3, 3, 3))))
    w = rng.uniform(-2000.0, 2000.0, 3)
    t, h = rng.uniform(-0.5, 3.0), rng.choice([-1.0, 1.0]) * rng.uniform(2e-7, 2e-6)
    k = lgvi_kernels()
    R1, w1, _, res_f, res_w = k.lgvi_step(t, tuple(R.ravel()), tuple(w), h, packed)
    R1j, w1j, res_fj, res_wj = _jax_step(la, t, jnp.asarray(R), jnp.asarray(w), h)
    assert np.abs(np.reshape(R1, (3, 3)) - np.asarray(R1j)).max() < 1e-13
    assert np.abs(np.asarray(w1) - np.asarray(w1j)).max() <= 1e-12 * np.abs(w1).max()
    assert max(res_f, res_w, float(res_fj), float(res_wj)) < 1e-13
    D = np.reshape(k.torque_jacobian(t + h, tuple(np.ravel(R1)), tuple(w1), packed), (3, 3))
    Dj = np.asarray(_jax_dM_dW(la, t + h, jnp.reshape(jnp.asarray(R1), (3, 3)), jnp.asarray(w1)))
    assert np.abs(D - Dj).max() <= 1e-9 * np.abs(Dj).max()


def test_numba_step_residuals_match_jax_above_rounding():
    """At h = 3e-4 s the simplified Newton iteration for omega has not converged after its 3
    sweeps (residual ~1e-8): both steps report the same residual (to 1e-6 relative: it is
    a difference of nearly equal terms of size |J omega|, so its own rounding is ~1e-16 /
    1e-8 of it) and the same iterate."""
    from pdav.integrate.compiled import lgvi_kernels, pack

    la = loop_arrays(Scenario())
    R, w = np.asarray(so3.expm_so3(jnp.array([0.3, -0.2, 0.1]))), np.array([20.0, -10.0, 900.0])
    R1, w1, _, res_f, res_w = lgvi_kernels().lgvi_step(
        0.01, tuple(R.ravel()), tuple(w), 3e-4, tuple(pack(la))
    )
    # t and h typed as the test above passes them (a Python float, a NumPy one): the same
    # compiled step (3 s cold), not a second one for other weak types
    R1j, w1j, res_fj, res_wj = _jax_step(la, 0.01, jnp.asarray(R), jnp.asarray(w), np.float64(3e-4))
    assert 1e-10 < float(res_wj) < 1e-6
    assert res_w == pytest.approx(float(res_wj), rel=1e-6)
    assert res_f < 1e-15 and float(res_fj) < 1e-15
    assert np.abs(np.asarray(w1) - np.asarray(w1j)).max() <= 1e-12 * 900.0
    assert np.abs(np.reshape(R1, (3, 3)) - np.asarray(R1j)).max() < 1e-13


def test_numba_batched_lgvi_matches_jax(la):
    """The batched loop's LGVI build (the manifold's) against the JAX harness over 200 steps:
    the same bounds as the stepper-interface test above."""
    from pdav.integrate.compiled import flow_run, pack

    rng = np.random.default_rng(1)
    Rs = np.asarray(so3.expm_so3(jnp.asarray(rng.normal(size=(3, 3)) * 0.2)))
    ws = np.asarray(W0) + rng.normal(size=(3, 3)) * 10.0
    n = 200
    R, w, _, fred, _, _ = flow_run(
        Rs, ws, 0.0, T / n, 1e-3, n, pack(la), integrator="lgvi", reduction="saddle"
    )
    for k in range(3):
        Rk, wk, rk = _lgvi(la, jnp.asarray(Rs[k]), jnp.asarray(ws[k]), T / n, n)
        assert float(jnp.max(jnp.abs(w[k] - wk))) < 1e-9
        assert float(jnp.max(jnp.abs(R[k] - Rk))) < 1e-13
        assert fred[k, 2] < 1e-14 and float(rk) < 1e-14  # max Newton residuals
