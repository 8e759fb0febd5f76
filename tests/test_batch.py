"""The batched flow engine against the single-trajectory path and an independent reduction."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

import pdav
from pdav.analysis.flows.basin import fibonacci_sphere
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

    The strict held build of the Numba batch equals the Numba single-trajectory kernel bit
    for bit (one RKMK4 text, :mod:`pdav.integrate.kernel_source`). The default engine runs
    this R_d = I reference (and perfect model) on the identity build, whose FMA contraction
    (``compiled.IDENTITY_FASTMATH``) rounds each fused product once instead of twice: at most
    half an ulp per operation and step, so over N_STEPS steps of this converging flow
    (no amplification: these states are far from the saddle) at most N_STEPS ulps of the
    state's scale. The JAX batch and the JAX single path are two XLA programs (a vmapped
    loop and a plain one) that XLA may fuse, hence contract, differently: the same bound
    of N_STEPS ulps (measured: 3 ulps of 1 in R, 3 of the spin in omega, since the RKMK4
    stages 2-4 run in one ``lax.scan``; 0.5 ulp with the stages unrolled).
    """
    from pdav.integrate import compiled
    from pdav.integrate.compiled import pack, run_chunk

    assert settings.resolved_engine == "numba"
    packed = pack(pdav.loop_arrays(held))
    build, args = compiled._args(packed, 0.0)
    assert build == {"held": True, "identity": True, "same_model": True}
    strict = compiled.batch_kernels("rkmk4", True, "flow")
    R0s, w0s = states
    Rs, ws = np.ascontiguousarray(R0s.reshape(-1, 9)).copy(), w0s.copy()
    ired, fred = np.full((8, 3), -1, dtype=np.int64), np.tile([np.inf, -np.inf], (8, 1))
    rs = compiled._reference(0.0, packed[3], packed[4])
    strict.batch_chunk(
        Rs, ws, 0.0, 0, N_STEPS, H, (*packed[:3], rs), 1e-2, ired, fred, np.empty((0, 0, 0)), 0
    )
    for k, (R0, w0) in enumerate(zip(*states, strict=True)):
        R, w, _ = run_chunk(0.0, 0, R0.reshape(9), w0, H, 1, N_STEPS, *packed)
        np.testing.assert_array_equal(Rs[k], R[-1])
        np.testing.assert_array_equal(ws[k], w[-1])
        assert close_ulps(result.R[k], R[-1].reshape(3, 3), ulps=N_STEPS)
        assert close_ulps(result.omega[k], w[-1], ulps=N_STEPS)
    jx = batch.batch_flow(held, *states, dataclasses.replace(settings, engine="jax"))
    for k, (_, R, w) in enumerate(single):
        assert close_ulps(jx.R[k], R[-1], ulps=N_STEPS)
        assert close_ulps(jx.omega[k], w[-1], ulps=N_STEPS)
    # the two engines: RKMK4 in both, stage rotations rounded differently (R exp(S(u)) in
    # registers, R + R (exp(S(u)) - I) in JAX); 400 steps keep them within 1e-13
    assert np.abs(jx.R - result.R).max() < 1e-13
    assert np.abs(jx.omega - result.omega).max() < 1e-13 * SPIN


def test_identity_build_with_a_mismatched_model(held, states, settings, result):
    """A controller model unlike the plant (mass and arm 10 % off) takes the identity build
    with two arrays (``same_model`` off); against the single-trajectory kernel the bound
    of test_matches_single_trajectory_path (FMA rounding, N_STEPS ulps) holds, while the
    model's error makes the final states differ from the perfect model's by far more."""
    from pdav.integrate import compiled
    from pdav.integrate.compiled import pack, run_chunk

    off = dataclasses.replace(held.plant, mass=held.plant.mass * 1.1, arm=held.plant.arm * 0.9)
    sc = dataclasses.replace(held, controller_model=off)
    packed = pack(pdav.loop_arrays(sc))
    assert compiled._args(packed, 0.0)[0] == {"held": True, "identity": True}
    res = batch.batch_flow(sc, *states, settings)
    perfect = result  # the perfect model's flows
    for k, (R0, w0) in enumerate(zip(*states, strict=True)):
        R, w, _ = run_chunk(0.0, 0, R0.reshape(9), w0, H, 1, N_STEPS, *packed)
        assert close_ulps(res.R[k], R[-1].reshape(3, 3), ulps=N_STEPS)
        assert close_ulps(res.omega[k], w[-1], ulps=N_STEPS)
    assert np.abs(res.omega - perfect.omega).max() > 1e3 * N_STEPS * np.spacing(SPIN)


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
    assert dataclasses.replace(settings, method="lgvi").resolved_engine == "numba"
    assert np.abs(lg.R - result.R).max() < 1e-4
    assert np.abs(lg.R - result.R).max() > 1e-9  # a different method, not the same numbers
    assert lg.orthogonality.max() < 1e-13
    # the JAX engine's LGVI (torque recovered as J omega_dot + omega x J omega) gives the
    # Numba one's numbers to rounding (400 steps; cf. test_lgvi's stepper-interface bounds)
    jx = batch.batch_flow(held, *states, dataclasses.replace(settings, method="lgvi", engine="jax"))
    assert np.abs(jx.R - lg.R).max() < 1e-13
    assert np.abs(jx.omega - lg.omega).max() < 1e-12 * SPIN
    np.testing.assert_allclose(jx.d_saddle_min, lg.d_saddle_min, rtol=1e-12)
    np.testing.assert_array_equal(jx.converged, lg.converged)


@pytest.fixture(scope="module")
def near_saddle(held):
    """States about the antipodal saddle ``(-e3, -omega_d)`` (eq:anti). A spin error decays
    at -gamma (the v4 mode) and a transverse rate error grows at the unstable exponent
    ~2083 1/s, so over 10 ms some flows enter the ball ``d <= 1e-3``, some leave it, some
    both, some neither."""
    q = np.tile([0.0, 0.0, -1.0], (6, 1))
    q[2, :2] = [3e-5, -2e-5]
    R0 = batch.rotation_from_e3(q)
    w0 = np.tile([0.0, 0.0, -SPIN], (6, 1))
    w0[:, 2] += [1.5e-3, 1.5e-3, 1e-5, -3e-3, 0.0, 5e-4]  # spin errors (rad/s)
    w0[:, 0] += [0.0, 1e-6, 1e-5, 1e-7, 1e-5, 0.0]  # transverse rate errors
    return R0, w0


def test_saddle_reduction_against_the_stored_samples(held, near_saddle, monkeypatch):
    """The manifold's build of the one batched loop: RKMK4 with the saddle reduction and
    every state stored. The samples are run_chunk's states bit for bit (one RKMK4 text);
    the reduction equals the one recomputed here in NumPy from the samples, its distances
    eq:dmet recomputed from the stored R and omega."""
    from pdav.integrate.compiled import flow_run, pack, run_chunk, threaded_flow_run

    thr, n = 1e-3, 2000
    packed = pack(pdav.loop_arrays(held))
    R0, w0 = near_saddle
    R, w, ired, fred, S, aux_end = flow_run(R0, w0, 0.0, H, thr, n, packed, reduction="saddle", save_every=1)
    assert S.shape == (6, n + 1, 15)
    for k in range(6):
        Rk, wk, _ = run_chunk(0.0, 0, R0[k].reshape(9), w0[k], H, n, 1, *packed)
        np.testing.assert_array_equal(S[k, 1:, :9], Rk)
        np.testing.assert_array_equal(S[k, 1:, 9:12], wk)
        np.testing.assert_array_equal(S[k, 0, :12], np.concatenate([R0[k].ravel(), w0[k]]))
    np.testing.assert_array_equal(S[:, -1, :9], R.reshape(6, 9))
    # eq:dmet to the saddle (-q_d, -omega_d) and to the target, q_d = e3, omega_d = spin e3
    q, ws = S[:, :, [2, 5, 8]], S[:, :, 9:12]
    w_d = np.array([0.0, 0.0, SPIN])
    d_anti = (1.0 + q[..., 2]) + np.linalg.norm(ws + w_d, axis=-1)
    d_des = (1.0 - q[..., 2]) + np.linalg.norm(ws - w_d, axis=-1)
    np.testing.assert_allclose(S[..., 13], d_anti, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(S[..., 12], d_des, rtol=1e-12)
    np.testing.assert_array_equal(aux_end, S[:, -1, 12:15])
    entered = left = 0
    for k in range(6):
        d = S[k, :, 13]
        j = int(np.argmin(d))
        out_before = np.nonzero(d[:j] > thr)[0]
        out_after = np.nonzero(d[j + 1 :] > thr)[0]
        assert fred[k, 0] == d[j] and ired[k, 0] == j  # d_min, i_min
        assert ired[k, 1] == (out_before[-1] + 1 if out_before.size else 0)  # i_enter
        assert ired[k, 2] == (j + 1 + out_after[0] if out_after.size else -1)  # i_leave
        assert fred[k, 1] == np.sqrt(np.sum(ws[k] * ws[k], axis=1)).max()  # max |omega|
        entered += d[j] <= thr and out_before.size > 0
        left += d[j] <= thr and out_after.size > 0
    assert entered >= 2 and left >= 2  # the states exercise every branch of the reduction
    assert np.all(fred[:, 2] == 0.0)  # RKMK4 has no residual
    # threads over chunks and slices within a call do not change a bit
    from pdav.integrate import compiled

    monkeypatch.setattr(compiled, "SLICE_STEPS", 7 * 6)  # 7 steps a slice
    out2 = threaded_flow_run(R0, w0, 0.0, H, thr, n, packed, reduction="saddle", save_every=1, threads=2)
    for a, b in zip((R, w, ired, fred, S, aux_end), out2, strict=True):
        np.testing.assert_array_equal(a, b)


def test_stop_is_answered_between_slices(held, near_saddle):
    from pdav.integrate.compiled import SLICE_STEPS, flow_run, pack

    calls = []

    def stop():
        calls.append(1)
        return len(calls) >= 2

    R0, w0 = near_saddle
    with pytest.raises(KeyboardInterrupt):
        flow_run(R0, w0, 0.0, H, 1e-3, 10 * SLICE_STEPS, pack(pdav.loop_arrays(held)), stop=stop)
    assert len(calls) == 2  # after the second slice of ten


def test_interrupt_in_progress_stops_the_threads(held, states, settings):
    """Ctrl-C (here raised by the progress callback) propagates out of batch_flow through
    the thread pool (whose running chunks are then stopped between slices: the slicing is
    tested by test_stop_is_answered_between_slices), and the engine runs on afterwards."""
    R0, w0 = states
    s = dataclasses.replace(settings, chunk_size=2)

    def progress(done, n):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        batch.batch_flow(held, R0, w0, s, threads=2, progress=progress)
    # and the engine runs normally afterwards
    again = batch.batch_flow(held, R0[:2], w0[:2], s, threads=2)
    assert again.converged.shape == (2,)


def test_result_to_dict_and_to_xarray(result):
    """The result convention: ``to_dict`` holds the same numbers, ``to_xarray`` them with units."""
    import json

    d = json.loads(json.dumps(result.to_dict(), allow_nan=True))
    assert d["steps"] == result.steps
    np.testing.assert_array_equal(np.array(d["d_final"], dtype=float), result.d_final)
    ds = result.to_xarray()
    assert ds.sizes["trajectory"] == result.d_final.size
    np.testing.assert_array_equal(ds["t_reach"].values, result.t_reach)
    assert ds["t_reach"].attrs["units"] == "s" and ds["omega"].attrs["units"] == "rad s-1"
    assert ds["d_final"].attrs["units"].startswith("1 + rad s-1")
