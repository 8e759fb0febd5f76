"""The sampled loop in SIMD lanes against the one-run loop, and the Numba builds' ``exp``.

The lanes (:mod:`pdav.integrate.sampled_lanes_source`) do the one-run loop's arithmetic:
Rodrigues' coefficients from the polynomial that the exact step also takes within its
interval (a lane's step beyond it is redone by the exact step), and ``exp`` from
:mod:`pdav.model.vector_exp` in both builds; IEEE operations give the same result in a
vector register as in a scalar one, and Numba compiles both without fastmath (no
contraction into FMAs). So a run's numbers are the same bit for bit in a lane as alone,
whatever runs share its block: that is what these tests assert, and what keeps a Monte
Carlo sample's numbers independent of the batch it ran in.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pdav.analysis.robustness.campaign import draw_sample, load_campaign
from pdav.integrate import sampled_kernels as sk
from pdav.integrate.sampled_lanes_source import BLOCK
from pdav.model.backends import compiled_exp
from pdav.model.implementation import Implementation

N_PERIODS = 40
STEPS = 50
NAMES = ("R", "omega", "Psi", "e_omega", "u", "torque", "torque_peak", "omega_meas")


def _exp_all(x: np.ndarray) -> np.ndarray:
    import numba as nb

    f = compiled_exp()

    @nb.njit
    def each(x, out):
        for i in range(x.shape[0]):
            out[i] = f(x[i])

    out = np.empty_like(x)
    each(x, out)
    return out


def test_the_lanes_exp_is_within_two_ulp_of_the_c_library():
    """Degree-13 Taylor on |r| <= ln 2 / 2 (truncation 5e-18), the roundings of its small
    terms (scaled down by their size), of the last two additions and of the final product,
    against the C library's own half ulp: at most 2 ulp in all (1 measured here); the ends
    as documented."""
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-708.0, 709.78, 200_000), rng.uniform(-1.0, 1.0, 100_000),
                        np.linspace(-708.0, 709.78, 20_001), [0.0, -0.0, 1e-300, -5e-324]])  # fmt: skip
    got = _exp_all(x)
    ref = np.array([math.exp(v) for v in x])
    ulp = np.abs(got - ref) / np.spacing(ref)
    assert ulp.max() <= 2.0
    ends = _exp_all(np.array([-708.5, -1e5, 709.8, 1e5, np.nan, -np.inf, np.inf]))
    assert ends[:2].tolist() == [0.0, 0.0] and ends[2:4].tolist() == [math.inf, math.inf]
    assert math.isnan(ends[4]) and ends[5] == 0.0 and ends[6] == math.inf


def _rows(count: int, *, rate_limit: float | None = None) -> list[sk.PackedRun]:
    """``count`` draws of the shipped campaign (dispersed plant, gains, delay: m1 from 1 to
    about 25 of the 50 steps), one with no delay (no split), optionally rate-limited."""
    camp = load_campaign(None)
    scs = [draw_sample(camp, i).scenario for i in range(count)]
    impl = scs[3].sampled_implementation
    scs[3] = dataclasses.replace(
        scs[3], implementation=Implementation(sample_rate=impl.sample_rate, delay=0.0)
    )
    if rate_limit is not None:
        scs = [dataclasses.replace(sc, actuator=dataclasses.replace(sc.actuator, rate_limit=rate_limit))
               for sc in scs]  # fmt: skip
    return [sk.pack_run(sc, N_PERIODS, STEPS) for sc in scs]


def _both(rows: list[sk.PackedRun]) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    one = sk.run_packed(rows, N_PERIODS, workers=1, lanes=False)
    lanes = sk.run_packed(rows, N_PERIODS, workers=2, lanes=True)
    return one, lanes


def _assert_same(one, lanes) -> None:
    for name, a, b in zip(NAMES, one[:8], lanes[:8], strict=True):
        np.testing.assert_array_equal(a, b, err_msg=name)
    np.testing.assert_array_equal(one[8], lanes[8])


@pytest.mark.parametrize("rate_limit", [None, 40.0], ids=["lag", "lag+rate"])
def test_the_lanes_run_the_one_run_loop_bit_for_bit(rate_limit):
    """Forty runs (a block and a padded one), each its own plant, gains, delay split and
    noise; one stopped by an overflow at its first step (NaN from there, in both)."""
    rows = _rows(BLOCK + 8, rate_limit=rate_limit)
    assert {int(r.lay[1]) for r in rows} == {int(rate_limit is not None)}
    assert len({int(r.lay[4]) for r in rows}) > 5 and any(r.lay[3] == 0 for r in rows)
    rows[5].w0 = np.array([1e300, -1e300, 1e300])
    one, lanes = _both(rows)
    assert one[8][5] < N_PERIODS and one[8][0] == N_PERIODS
    _assert_same(one, lanes)
    if rate_limit is not None:  # the rate limit binds somewhere: the slew branch is tested
        du = np.abs(np.diff(one[5], axis=1)) / rows[0].timing[0]
        assert np.nanmax(du) >= 0.99 * rate_limit


def test_a_lane_beyond_the_polynomial_is_redone_by_the_exact_step():
    """One step a period at 1000 to 1620 Hz: the 1000 rad/s spin turns 1.0 to 0.62 rad a
    step, beyond the polynomial's pi/4 rad below 1273 Hz; the lanes redo those lanes' steps
    by the exact step and still equal the one-run loop (every run stays near its spin
    axis: the loop is stable at these rates). The lanes take each run's own period."""
    camp = load_campaign(None)
    scs = []
    for i in range(BLOCK):
        sc = draw_sample(camp, i).scenario
        scs.append(dataclasses.replace(sc, implementation=Implementation(sample_rate=1000.0 + 20.0 * i)))
    rows = [sk.pack_run(sc, N_PERIODS, 1) for sc in scs]
    ins = [np.ascontiguousarray(np.stack([getattr(r, k) for r in rows])) for k in sk._FIELDS]
    outs = sk._outputs(len(rows), N_PERIODS)
    redone = sk.sampled_lane_kernels().sampled_lanes_rows(*ins, *outs, True, False)
    one = sk.run_packed(rows, N_PERIODS, workers=1, lanes=False)
    assert 0.2 * BLOCK * N_PERIODS < redone < 0.8 * BLOCK * N_PERIODS
    assert np.nanmax(one[2]) < 1e-3 and np.all(one[8] == N_PERIODS)
    _assert_same(one, outs)


def test_fewer_runs_than_a_block_and_mixed_actuators_stay_on_the_one_run_loop(monkeypatch):
    """A group smaller than a block runs one after another; groups of another actuator
    kind are kept apart, each in its order."""
    calls = []
    real = sk._run_rows
    monkeypatch.setattr(sk, "_run_rows", lambda rows, n, k=None, lanes=False, outs=None: (
        calls.append((len(rows), lanes)) or real(rows, n, k, lanes, outs)))  # fmt: skip
    lag = _rows(BLOCK)
    rate = _rows(4, rate_limit=40.0)
    mixed = [*lag[:2], *rate, *lag[2:]]
    out = sk.run_packed(mixed, N_PERIODS, workers=1)
    assert sorted(calls) == sorted([(BLOCK, True), (4, False)])
    alone = sk.run_packed(rate, N_PERIODS, workers=1, lanes=False)
    np.testing.assert_array_equal(out[0][2:6], alone[0])
