"""The batched flow engine against the single-trajectory path and an independent reduction."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import pdav
from pdav.analysis.basin import fibonacci_sphere
from pdav.errors import ParameterError
from pdav.integrate import batch, sample_flow
from pdav.model.params import Reference

H = 5e-6
N_STEPS = 400
SPIN = 1000.0


def close_ulps(a, b, ulps: int = 4) -> bool:
    """``|a - b|`` within a few units in the last place of the array's scale."""
    a, b = np.asarray(a), np.asarray(b)
    scale = np.maximum(np.abs(a), np.abs(b)).max()
    return bool(np.all(np.abs(a - b) <= ulps * np.spacing(scale)))


@pytest.fixture(scope="module")
def held():
    """The paper's plant and gains with the reference held at R_d = I (eq:des)."""
    return dataclasses.replace(pdav.Scenario(), reference=Reference(segments=(), hold=1.0))


@pytest.fixture(scope="module")
def states():
    pts = fibonacci_sphere(8)
    R0 = batch.rotation_from_e3(pts)
    w0 = np.zeros((8, 3))
    w0[:, 2] = SPIN
    w0[:, 0] = np.linspace(-5.0, 5.0, 8)  # some spin error across e3 as well
    return R0, w0


@pytest.fixture(scope="module")
def settings():
    return batch.FlowSettings(horizon=N_STEPS * H, step=H, tol=1e-2, saddle_radius=0.5, chunk_size=8)


@pytest.fixture(scope="module")
def result(held, states, settings):
    return batch.batch_flow(held, *states, settings)


@pytest.fixture(scope="module")
def single(held, states):
    """Every state through pdav's single-trajectory path, sampled at every step."""
    la = pdav.loop_arrays(held)
    out = []
    for R0, w0 in zip(*states, strict=True):
        t, R, w, amax = sample_flow(
            batch.flow_field, la, jnp.asarray(0.0), jnp.asarray(R0), jnp.asarray(w0),
            jnp.asarray(H), N_STEPS, 1,
        )  # fmt: skip
        out.append((np.asarray(t), np.asarray(R), np.asarray(w)))
    return out


def test_matches_single_trajectory_path(held, states, settings, result, single):
    """Same vector field, same stepper, same step: batching must not change the arithmetic.

    The Numba batch (the default engine) equals the Numba single-trajectory kernel bit for
    bit (one RKMK4 text, :mod:`pdav.integrate.kernel_source`); the JAX batch equals the JAX
    single path to a few ulps (XLA may fuse a vmapped loop differently).
    """
    from pdav.integrate.compiled import pack, run_chunk

    assert settings.resolved_engine == "numba"
    packed = pack(pdav.loop_arrays(held))
    for k, (R0, w0) in enumerate(zip(*states, strict=True)):
        R, w, _ = run_chunk(0.0, 0, R0.reshape(9), w0, H, 1, N_STEPS, *packed)
        np.testing.assert_array_equal(result.R[k], R[-1].reshape(3, 3))
        np.testing.assert_array_equal(result.omega[k], w[-1])
    jx = batch.batch_flow(held, *states, dataclasses.replace(settings, engine="jax"))
    for k, (_, R, w) in enumerate(single):
        assert close_ulps(jx.R[k], R[-1])
        assert close_ulps(jx.omega[k], w[-1])
    # the two engines: RKMK4 in both, stage rotations rounded differently (R exp(S(u)) in
    # registers, R + R (exp(S(u)) - I) in JAX); 400 steps keep them within 1e-13
    assert np.abs(jx.R - result.R).max() < 1e-13
    assert np.abs(jx.omega - result.omega).max() < 1e-13 * SPIN


def test_chunk_composition_does_not_change_numbers(held, states, settings, result):
    R0, w0 = states
    # one state alone, in a chunk padded with copies of itself
    alone = batch.batch_flow(held, R0[5:6], w0[5:6], dataclasses.replace(settings, chunk_size=4))
    assert close_ulps(alone.R[0], result.R[5])
    assert close_ulps(alone.omega[0], result.omega[5])
    assert alone.d_saddle_min[0] == pytest.approx(result.d_saddle_min[5], rel=1e-14)
    # a batch larger than the chunk: padding of the last chunk is dropped, order kept
    split = batch.batch_flow(held, R0[:7], w0[:7], dataclasses.replace(settings, chunk_size=4))
    assert len(split.converged) == 7
    for k in range(7):
        assert close_ulps(split.R[k], result.R[k])


def test_reductions_against_independent_numpy(result, single, states, settings):
    """eq:dmet recomputed in NumPy from the stored single-trajectory states."""
    R0, w0 = states
    q_d = np.array([0.0, 0.0, 1.0])  # R_d = I
    w_d = np.array([0.0, 0.0, SPIN])
    for k, (t, R, w) in enumerate(single):
        Rs = np.concatenate([R0[k][None], R])  # states at t = 0, h, ..., n h
        ws = np.concatenate([w0[k][None], w])
        ts = np.concatenate([[0.0], t])
        q = Rs[:, :, 2]
        d_des = (1.0 - q @ q_d) + np.linalg.norm(ws - w_d, axis=1)
        d_anti = (1.0 + q @ q_d) + np.linalg.norm(ws + w_d, axis=1)
        psi = 1.0 - q @ q_d
        inside = d_des < settings.tol
        if inside.any():
            assert result.t_reach[k] == pytest.approx(ts[np.argmax(inside)], abs=1e-15)
        else:
            assert np.isnan(result.t_reach[k])
        if inside[-1]:
            last_out = np.nonzero(~inside)[0]
            expect = ts[last_out[-1] + 1] if last_out.size else 0.0
            assert result.t_settle[k] == pytest.approx(expect, abs=1e-15)
        else:
            assert np.isnan(result.t_settle[k])
        j = int(np.argmin(d_anti))
        assert result.d_saddle_min[k] == pytest.approx(d_anti[j], rel=1e-12)
        assert result.t_saddle_min[k] == pytest.approx(ts[j], abs=1e-15)
        assert result.psi_max[k] == pytest.approx(psi.max(), rel=1e-12, abs=1e-15)
        assert result.d_final[k] == pytest.approx(d_des[-1], rel=1e-12)
        assert result.near_saddle[k] == (d_anti.min() < settings.saddle_radius)
    assert result.steps == 8 * N_STEPS


def test_rotation_stays_on_so3(result):
    assert result.orthogonality.max() < 1e-13


def test_rotation_from_e3():
    q = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.3, -0.4, 0.5]])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    R = batch.rotation_from_e3(q)
    np.testing.assert_allclose(R[:, :, 2], q, atol=1e-15)
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), eye, atol=1e-15)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-15)
    # shortest arc: the rotation axis is across e3 and q
    np.testing.assert_allclose(R[3] @ np.cross([0, 0, 1.0], q[3]), np.cross([0, 0, 1.0], q[3]), atol=1e-15)


def test_memory_per_trajectory_bounded(held, settings):
    m = batch.memory_per_trajectory(held, settings)
    # state and reductions are 17 numbers (136 B); RK stages and temporaries add a few kB.
    # A stored trajectory would be N_STEPS * 12 * 8 B = 38 kB: nothing is kept per step.
    assert 136 <= m["bytes_per_trajectory"] < N_STEPS * 12 * 8 / 2
    assert m["chunk_size"] == settings.chunk_size


def test_bad_input_is_reported(held):
    with pytest.raises(ParameterError, match="chunk_size"):
        batch.FlowSettings(chunk_size=0)
    with pytest.raises(ParameterError, match="method"):
        batch.FlowSettings(method="euler")
    with pytest.raises(ParameterError, match="horizon"):
        batch.FlowSettings(horizon=-1.0)
    with pytest.raises(ParameterError, match="shape"):
        batch.batch_flow(held, np.eye(3), np.zeros(3))
    with pytest.raises(ParameterError, match="rotations"):
        batch.batch_flow(held, 2.0 * np.eye(3)[None], np.zeros((1, 3)))


@pytest.mark.skipif("lgvi" not in batch.STEPPERS, reason="no LGVI stepper registered")
def test_stepper_taken_by_name(held, states, settings, result):
    """The LGVI (2nd order) through the same engine stays within its O(h^2) error of RKMK4.

    Measured: max |R_lgvi - R_rkmk4| = 4.4e-5 at h = 5e-6 s and 1.1e-5 at h/2 over 2 ms
    (ratio 4.0, second order); here 400 steps of 5e-6 s.
    """
    lg = batch.batch_flow(held, *states, dataclasses.replace(settings, method="lgvi"))
    assert np.abs(lg.R - result.R).max() < 1e-4
    assert np.abs(lg.R - result.R).max() > 1e-9  # a different method, not the same numbers
    assert lg.orthogonality.max() < 1e-13
