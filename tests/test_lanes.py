"""The batched RKMK4 in SIMD lanes (pdav.integrate.lanes_source) against the loop that runs one
trajectory after another (pdav.integrate.batch_source): the same numbers.

Where a build has no FMA contraction (every build but the basin maps' identity build), the
lanes perform the same IEEE operations in the same order as the one-trajectory loop, several
trajectories per instruction (4 with AVX2): the results must be equal bit for bit, the reductions'
step indices included. Rodrigues' coefficients come from the polynomial in the lanes; a
step that turns further than its interval (pi/4) is redone by the exact step, so a batch
that mixes such steps with ordinary ones is equal bit for bit too.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pdav
from pdav.analysis.flows.basin import fibonacci_sphere
from pdav.integrate import batch, compiled
from pdav.model.arrays import pack_scenario
from pdav.model.params import Reference
from pdav.so3_scalar import POLY_T2

B = 70  # a full block of 64 lanes and a padded one


def _states(n: int, spin: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    R0 = batch.rotation_from_e3(fibonacci_sphere(n))
    w0 = rng.normal(scale=5.0, size=(n, 3))
    w0[:, 2] += spin
    return R0, w0


def _both(R0, w0, h, n_steps, packed, **kw):
    lanes = compiled.flow_run(R0, w0, 0.0, h, 1e-2, n_steps, packed, lanes=True, **kw)
    loop = compiled.flow_run(R0, w0, 0.0, h, 1e-2, n_steps, packed, lanes=False, **kw)
    return lanes, loop


def _assert_equal(lanes, loop):
    for a, b in zip(lanes, loop, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        np.testing.assert_array_equal(a, b)


def test_moving_reference_equal_bit_for_bit():
    """The paper's tracking reference (it moves: the per-step build), 300 steps from 70
    states with spin errors: R, omega, the flow reduction (first and last step inside the
    tolerance, closest saddle approach and its step, max Psi) and the final aux equal."""
    sc = pdav.paper_scenario()
    packed = pack_scenario(sc)
    assert compiled._args(packed, 0.0)[0] == {"held": False}
    R0, w0 = _states(B, sc.reference.spin, np.random.default_rng(1))
    lanes, loop = _both(R0, w0, sc.integrator.step, 300, packed)
    _assert_equal(lanes, loop)
    assert np.all(lanes[2][:, 0] >= -1) and np.isfinite(lanes[3]).all()


def test_held_reference_with_samples_equal_bit_for_bit():
    """A reference held away from R_d = I (the held build) with the manifold's saddle
    reduction and a sample every 7 steps: states, reductions and every sample equal."""
    sc = dataclasses.replace(pdav.paper_scenario(), reference=Reference(segments=(), hold=1.0))
    plant, model, gains, ref, r_start = pack_scenario(sc)
    tilt = batch.rotation_from_e3(np.array([[0.6, 0.0, 0.8]]))[0]
    r_start = np.ascontiguousarray(np.broadcast_to(tilt.reshape(9), r_start.shape))
    packed = (plant, model, gains, ref, r_start)
    assert compiled._args(packed, 0.0)[0] == {"held": True}
    R0, w0 = _states(B, sc.reference.spin, np.random.default_rng(2))
    lanes, loop = _both(R0, w0, 5e-6, 210, packed, reduction="saddle", save_every=7)
    _assert_equal(lanes, loop)
    assert lanes[4].shape == (B, 31, 15) and np.isfinite(lanes[4]).all()


def _redone(packed, R0, w0, h, n_steps) -> int:
    """Lane-steps the lanes' kernel redid by the exact step, from the kernel itself."""
    build, args = compiled._args(packed, 0.0)
    k = compiled.lane_kernels(reduction="flow", **build)
    X = compiled.lane_array(R0, w0, "flow")
    no_samples = np.empty((0, 0, 0))
    return k.lanes_chunk(
        X, len(R0), 0.0, 0, n_steps, h, compiled._lane_args(build, args), 1e-2, no_samples, 0
    )


def test_steps_beyond_the_polynomial_redone_exactly():
    """A step of 1 ms at 1000 rad/s turns 1 rad, beyond the polynomial's pi/4: those lanes
    are redone by the exact step (sin) while the slow lanes of the same blocks are not
    all; the batch equals the one-trajectory loop bit for bit. At the scenario's own step
    (5 us: 5 mrad per step) no lane-step is redone."""
    sc = pdav.paper_scenario()
    packed = pack_scenario(sc)
    R0, w0 = _states(B, 0.0, np.random.default_rng(3))
    w0[::2, 2] += 1000.0  # every other lane turns 1 rad per step
    w0[1::2, 2] += 10.0
    assert (1e-3 * 1000.0) ** 2 > POLY_T2 > (1e-3 * 20.0) ** 2
    lanes, loop = _both(R0, w0, 1e-3, 3, packed)
    _assert_equal(lanes, loop)
    assert 3 * (B // 2) <= _redone(packed, R0, w0, 1e-3, 3) < 3 * 128
    assert _redone(packed, R0, w0, sc.integrator.step, 3) == 0


def test_identity_build_within_rounding():
    """The basin maps' build (R_d = I, FMA contraction): the lanes fuse products as the
    one-trajectory build may not, so the states agree to rounding, not bit for bit: over
    400 converging steps within 400 ulps of the state's scale (each fused operation rounds
    once instead of twice; tests/test_batch.py has the same bound against the
    single-trajectory kernel), and the reductions' step indices are equal."""
    sc = dataclasses.replace(pdav.paper_scenario(), reference=Reference(segments=(), hold=1.0))
    packed = pack_scenario(sc)
    assert compiled._args(packed, 0.0)[0] == {"held": True, "identity": True, "same_model": True}
    R0, w0 = _states(B, sc.reference.spin, np.random.default_rng(4))
    (Ra, wa, ia, fa, _, xa), (Rb, wb, ib, fb, _, xb) = _both(R0, w0, 5e-6, 400, packed)
    assert np.abs(Ra - Rb).max() <= 400 * np.spacing(1.0)
    assert np.abs(wa - wb).max() <= 400 * np.spacing(np.abs(wb).max())
    np.testing.assert_array_equal(ia, ib)
    np.testing.assert_allclose(fa, fb, rtol=1e-12)
    np.testing.assert_allclose(xa, xb, rtol=1e-10, atol=1e-15)


@pytest.mark.parametrize("n", [1, 64, 65])
def test_any_batch_size(n):
    """One trajectory, one full block, a block and one: the padding changes nothing."""
    sc = pdav.paper_scenario()
    packed = pack_scenario(sc)
    R0, w0 = _states(B, sc.reference.spin, np.random.default_rng(5))
    full = compiled.flow_run(R0, w0, 0.0, 5e-6, 1e-2, 50, packed)
    part = compiled.flow_run(R0[:n], w0[:n], 0.0, 5e-6, 1e-2, 50, packed)
    for a, b in zip(full, part, strict=True):
        np.testing.assert_array_equal(a[:n], b)
