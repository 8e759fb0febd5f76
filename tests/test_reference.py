"""Minimum-snap references: rates against finite differences, both kinds."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdav import Reference, Segment, so3
from pdav.model.reference import min_snap, reference_arrays, reference_state

REF = Reference(
    segments=(
        Segment(axis=(1, 0, 0), angle_deg=90, duration=2.0),
        Segment(axis=(0, 0, 1), angle_deg=90, duration=2.0),
        Segment(axis=(1, 1, 1), angle_deg=-40, duration=0.7),  # c_k != 0: spin correction matters
    ),
    hold=0.5,
)


def test_min_snap_boundary_conditions():
    for tau in (0.0, 1.0):
        s, ds, dds = (float(x) for x in min_snap(jnp.asarray(tau)))
        assert s == tau and ds == 0.0 and dds == 0.0
        jerk = float(jax.grad(jax.grad(jax.grad(lambda t: min_snap(t)[0])))(jnp.asarray(tau)))
        assert abs(jerk) < 1e-9
    # derivatives are consistent with the profile
    tau = jnp.asarray(0.3)
    assert np.isclose(float(jax.grad(lambda t: min_snap(t)[0])(tau)), float(min_snap(tau)[1]))
    assert np.isclose(float(jax.grad(lambda t: min_snap(t)[1])(tau)), float(min_snap(tau)[2]))


def test_paper_reference_endpoints():
    ra = reference_arrays(Reference())
    q0 = np.asarray(reference_state(ra, 0.0).q_d)
    q_mid = np.asarray(reference_state(ra, 2.0).q_d)
    q_end = np.asarray(reference_state(ra, 4.5).q_d)
    assert np.allclose(q0, [0, 0, 1], atol=1e-15)
    assert np.allclose(q_mid, [0, -1, 0], atol=1e-15)  # 90 deg about E1
    assert np.allclose(q_end, [1, 0, 0], atol=1e-15)  # then 90 deg about E3
    st = reference_state(ra, 1.3)
    assert np.allclose(np.asarray(st.omega_d), [0, 0, 1000.0]) and not np.any(np.asarray(st.omega_d_dot))


@pytest.mark.parametrize("kind", ["paper", "consistent"])
@pytest.mark.parametrize("t", [0.3, 1.0, 2.6, 4.2, 4.5])
def test_rates_are_derivatives(kind, t):
    # the hand-derived rates against forward-mode autodiff of the positions in t
    ra = reference_arrays(Reference(kind=kind, segments=REF.segments, hold=REF.hold))
    st = reference_state(ra, t)
    d = jax.jacfwd(lambda t: reference_state(ra, t))(jnp.asarray(t))
    assert np.allclose(np.asarray(st.q_d_dot), np.asarray(d.q_d), rtol=1e-12, atol=1e-14)
    assert np.allclose(np.asarray(st.q_d), np.asarray(st.R_d)[:, 2], atol=1e-15)
    if kind == "consistent":
        # omega_d is the body rate of R_d: S(omega_d) = R_d^T dR_d/dt
        w_ad = np.asarray(so3.vee(np.asarray(st.R_d).T @ np.asarray(d.R_d)))
        assert np.allclose(np.asarray(st.omega_d), w_ad, rtol=1e-12, atol=1e-10)
        assert np.isclose(float(st.omega_d[2]), 1000.0, rtol=1e-12)
        assert np.allclose(np.asarray(st.omega_d_dot), np.asarray(d.omega_d), rtol=1e-10, atol=1e-9)
        assert float(so3.orthogonality_error(st.R_d)) < 1e-13
    else:
        assert np.allclose(np.asarray(st.omega_d), [0, 0, 1000.0])


def test_negative_time_and_past_the_end_hold():
    ra = reference_arrays(Reference())
    before, after = reference_state(ra, -1.0), reference_state(ra, 100.0)
    assert np.allclose(np.asarray(before.q_d), [0, 0, 1]) and not np.any(np.asarray(before.q_d_dot))
    assert np.allclose(np.asarray(after.q_d), [1, 0, 0], atol=1e-15)
