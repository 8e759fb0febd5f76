"""RKMK4: order 4, SO(3) kept, JAX and Numba paths agree, adaptive reference agrees."""

import jax.numpy as jnp
import numpy as np
import pytest

from pdav import Initial, IntegrationError, Integrator, Reference, Scenario, Segment, so3
from pdav.integrate import adaptive_flow, sample_flow
from pdav.integrate.compiled import pack, run_chunk
from pdav.integrate.simulate import initial_state
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays, torque_and_errors
from pdav.model.plant import omega_dot

# a short, demanding window: off the reference, moving reference, full spin
SC = Scenario(
    reference=Reference(
        kind="paper", segments=(Segment(axis=(1, 1, 0), angle_deg=60, duration=0.1),), hold=0.0
    ),
    initial=Initial(rotation_vector=(0.05, -0.02, 0.4), omega=(8.0, -5.0, 980.0)),
)
T = 0.008


def field(la, t, R, w):
    u, err, _ = torque_and_errors(la, t, R, w)
    return omega_dot(la.plant, R, w, u), jnp.stack([err.Psi])


def numba_final(h, t_end=T, sc=SC):
    R0, w0 = initial_state(sc)
    n = int(round(t_end / h))
    R, w, _ = run_chunk(0.0, 0, R0.reshape(9), w0, h, 1, n, *pack(loop_arrays(sc)))
    return R[-1].reshape(3, 3), w[-1]


@pytest.fixture(scope="module")
def reference_solution():
    R0, w0 = initial_state(SC)

    def f(la, t, R, w):
        return closed_loop_rhs(la, t, R, w), None

    R, w, _ = adaptive_flow(f, loop_arrays(SC), 0.0, R0, w0, jnp.array([T]), rtol=1e-13, atol=1e-13)
    return np.asarray(R[-1]), np.asarray(w[-1])


def test_fourth_order_by_step_halving(reference_solution):
    R_ref, w_ref = reference_solution
    hs = [4e-5, 2e-5, 1e-5]
    errs = []
    for h in hs:
        R, w = numba_final(h)
        errs.append(np.abs(w - w_ref).max() / np.abs(w_ref).max())
    rates = [np.log2(errs[i] / errs[i + 1]) for i in range(2)]
    assert all(3.7 < r < 4.3 for r in rates), (errs, rates)


def test_agrees_with_the_adaptive_reference(reference_solution):
    R_ref, w_ref = reference_solution
    R, w = numba_final(2.5e-6)
    assert np.abs(w - w_ref).max() < 1e-9 * np.abs(w_ref).max()
    assert np.abs(R - R_ref).max() < 1e-10


def test_jax_and_numba_paths_agree_to_rounding():
    la = loop_arrays(SC)
    R0, w0 = initial_state(SC)
    h, n = 5e-6, 400
    _, Rj, wj, _ = sample_flow(field, la, 0.0, jnp.asarray(R0), jnp.asarray(w0), h, 4, n // 4)
    Rn, wn, _ = run_chunk(0.0, 0, R0.reshape(9), w0, h, 4, n // 4, *pack(la))
    assert np.abs(np.asarray(wj) - wn).max() < 1e-11 * np.abs(wn).max()
    assert np.abs(np.asarray(Rj).reshape(4, 9) - Rn).max() < 1e-12


def test_backward_returns_to_the_start():
    la = loop_arrays(SC)
    R0, w0 = initial_state(SC)
    h, n = 5e-6, 600
    # 4 samples, as the test above: the same program (n_samples shapes the output, so it
    # is static; the step count per sample is traced), compiled once for both
    _, R1, w1, _ = sample_flow(field, la, 0.0, jnp.asarray(R0), jnp.asarray(w0), h, 4, n // 4)
    _, R2, w2, _ = sample_flow(field, la, n * h, R1[-1], w1[-1], -h, 4, n // 4)
    # RK4 is not symmetric: the return error is the global error, O(h^4)
    assert np.abs(np.asarray(w2[-1]) - w0).max() < 1e-6 * np.abs(w0).max()
    assert np.abs(np.asarray(R2[-1]) - R0).max() < 1e-8


def test_first_steps_start_the_samples_later_on_the_same_path():
    # the stability sweep's window: the samples after first_steps steps are the same states,
    # at the same times, as the later samples of a flow sampled from the start
    la = loop_arrays(SC)
    R0, w0 = initial_state(SC)
    h, m = 5e-6, 150
    t, R, w, _ = sample_flow(field, la, 0.0, jnp.asarray(R0), jnp.asarray(w0), h, 4, m)
    t2, R2, w2, _ = sample_flow(field, la, 0.0, jnp.asarray(R0), jnp.asarray(w0), h, 4, m, first_steps=2 * m)
    assert np.array_equal(np.asarray(t2[:3]), np.asarray(t[1:])) and float(t2[0]) == 2 * m * h
    assert np.array_equal(np.asarray(R2[:3]), np.asarray(R[1:]))
    assert np.array_equal(np.asarray(w2[:3]), np.asarray(w[1:]))


def test_attitude_stays_on_so3_without_projection():
    R, _ = numba_final(5e-6, t_end=0.2)
    assert float(so3.orthogonality_error(R)) < 1e-13


def test_non_finite_state_names_the_time():
    from pdav.integrate.simulate import simulate

    sc = Scenario(integrator=Integrator(step=2e-3, sample_rate=500.0),
                  initial=Initial(rotation_vector=(0.3, 0, 0)))  # fmt: skip
    with pytest.raises(IntegrationError, match=r"t = .* s; try a smaller integrator step"):
        simulate(sc, duration=1.0)
