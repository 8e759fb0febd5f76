"""Geometry: hat/vee, Rodrigues, log, Euler 3-1-3 and its rates (eq:omegaeuler)."""

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from pdav import so3

# XLA on the CPU flushes subnormal numbers to zero, so they are outside the domain here
vec = st.lists(st.floats(-3.0, 3.0, allow_subnormal=False), min_size=3, max_size=3).map(np.array)


@given(vec, vec)
def test_hat_is_cross_and_vee_inverts(a, b):
    assert np.allclose(np.asarray(so3.hat(a)) @ b, np.cross(a, b), atol=1e-14)
    assert np.allclose(np.asarray(so3.vee(so3.hat(a))), a, atol=0)
    assert np.allclose(np.asarray(so3.cross(a, b)), np.cross(a, b), atol=1e-14)


@given(vec)
def test_expm_matches_scipy_and_log_inverts(u):
    r = np.asarray(so3.expm_so3(u))
    assert np.abs(r - Rotation.from_rotvec(u).as_matrix()).max() < 1e-14
    assert float(so3.orthogonality_error(r)) < 1e-14
    if np.linalg.norm(u) < np.pi - 1e-6:
        assert np.abs(np.asarray(so3.logm_so3(r)) - u).max() < 1e-12


def test_log_near_pi_and_zero():
    for u in ([0.0, 0.0, np.pi - 1e-7], [0.0, np.pi, 0.0], [1e-12, 0.0, 0.0], [0.0, 0.0, 0.0]):
        u = np.array(u)
        assert np.abs(np.asarray(so3.logm_so3(so3.expm_so3(u))) - u).max() < 1e-12


def test_matrix_helpers_match_numpy():
    rng = np.random.default_rng(0)
    a, b, v = rng.normal(size=(3, 3)), rng.normal(size=(3, 3)), rng.normal(size=3)
    assert np.allclose(np.asarray(so3.matmul(a, b)), a @ b, atol=1e-14)
    assert np.allclose(np.asarray(so3.matvec(a, v)), a @ v, atol=1e-14)
    assert np.allclose(np.asarray(so3.matTvec(a, v)), a.T @ v, atol=1e-14)
    u = rng.normal(size=3)
    assert np.allclose(np.asarray(so3.times_expm(a, u)), a @ Rotation.from_rotvec(u).as_matrix(), atol=1e-14)


@given(st.floats(-3.1, 3.1), st.floats(0.01, 3.13), st.floats(-3.1, 3.1))
@settings(max_examples=50)
def test_euler313_roundtrip(phi, theta, psi):
    r = np.asarray(so3.matmul(so3.matmul(so3.rot_z(phi), so3.rot_x(theta)), so3.rot_z(psi)))
    assert np.allclose(np.asarray(so3.euler313(r)), [phi, theta, psi], atol=1e-10)


def test_euler_rates_match_finite_differences_of_the_angles():
    # R(t) = exp(t S(w_in)) R0 with a body rate; compare eq:omegaeuler with central
    # differences of the angles (O(dt^2) ~ 1e-10 here)
    R0 = np.asarray(so3.expm_so3(np.array([0.7, -0.4, 0.2])))
    w_body = np.array([0.9, -1.3, 7.0])

    def R_at(t):
        return R0 @ np.asarray(so3.expm_so3(w_body * t))

    dt = 1e-6
    for t in (0.0, 0.1, 0.37):
        ang = np.asarray(so3.euler313(R_at(t)))
        rates = np.asarray(so3.euler313_rates(jnp.asarray(ang), jnp.asarray(w_body)))
        fd = (np.asarray(so3.euler313(R_at(t + dt))) - np.asarray(so3.euler313(R_at(t - dt)))) / (2 * dt)
        fd = (fd + np.pi / dt) % (2 * np.pi / dt) - np.pi / dt  # unwrap a jump of 2 pi
        assert np.allclose(rates, fd, rtol=1e-7, atol=1e-7)


def test_expm_is_differentiable_at_zero():
    jac = jax.jacfwd(so3.expm_so3)(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(jac)))
    # d/du exp(S(u)) at 0 is S(e_i) for each direction
    for i in range(3):
        assert np.allclose(np.asarray(jac[:, :, i]), np.asarray(so3.hat(np.eye(3)[i])), atol=1e-15)


def test_sphere_distance():
    e = np.eye(3)
    assert np.isclose(float(so3.sphere_distance(e[0], e[1])), np.pi / 2)
    assert np.isclose(float(so3.sphere_distance(e[2], -e[2])), np.pi)
    assert float(so3.sphere_distance(e[2], e[2])) == 0.0
