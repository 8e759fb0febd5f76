"""The sampled loop's fast path (Numba), its JAX form and its adaptive reference agree.

The Numba kernel (:mod:`pdav.integrate.sampled_kernels`) and the JAX ``lax.scan``
(:mod:`pdav.integrate.sampled`) evaluate the same model source with the same RKMK4 steps,
so they agree to rounding; the adaptive reference (:mod:`pdav.integrate.sampled_reference`)
runs the same sample loop with scipy's DOP853 on the holds, so it agrees with the fast path
to the fast path's own step error.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pdav.integrate.sampled_batch import simulate_sampled_batch
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.integrate.sampled_reference import simulate_sampled_adaptive
from pdav.io.scenario import paper_scenario
from pdav.model.implementation import Actuator, Implementation, Sensors
from pdav.model.params import Gains, Initial, Plant

#: the critical zero-order-hold rate of the paper scenario (Hz; docs/implementation.md,
#: checked against python-control in tests/test_sampling.py)
CRITICAL_HZ = 1386.36


@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


def _records(r):
    return {
        "R": r.R,
        "omega": r.omega,
        "Psi": r.Psi,
        "e_omega": r.e_omega,
        "u": r.u,
        "torque": r.torque,
        "torque_peak": r.torque_peak,
        "omega_meas": r.omega_meas,
    }


CASES = {
    # a delay of 0.66 periods (two holds a period), lag, rate limit and saturation active,
    # gyro noise, bias and range, attitude noise; the paper's moving reference
    "everything": dict(
        implementation=Implementation(2000.0, delay=3.3e-4),
        actuator=Actuator(torque_limit=(0.6, 0.5, 0.7), rate_limit=400.0, bandwidth_hz=300.0),
        sensors=Sensors(
            gyro_noise_density=1e-3,
            gyro_bias=(1e-3, -2e-3, 5e-4),
            gyro_range=1000.1,
            attitude_noise=1e-4,
            seed=3,
        ),
    ),
    # two whole periods of delay (no split), a pure rate limiter
    "whole-period-delay": dict(
        implementation=Implementation(3000.0, delay=2.0 / 3000.0), actuator=Actuator(rate_limit=300.0)
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_numba_kernel_equals_the_jax_form(paper, case):
    """Every record of a 0.1 s run to 1e-9 of its largest value. Both forms round
    alike operation by operation but not bit for bit (XLA fuses and reorders); the
    difference, ~1e-16 a step, grows with the loop's sensitivity over the run (measured
    3e-11 on a diverging run); a modelling difference shows at 1e-4 or more."""
    sc = dataclasses.replace(paper, **CASES[case])
    fast = simulate_sampled(sc, duration=0.1)
    ref = simulate_sampled(sc, duration=0.1, engine="jax")
    assert fast.steps_per_sample == ref.steps_per_sample
    expected = _records(ref)
    for name, a in _records(fast).items():
        b = expected[name]
        assert a.shape == b.shape, name
        assert np.max(np.abs(a - b)) <= 1e-9 * np.max(np.abs(b)), name
    assert np.all(fast.torque_peak >= np.abs(fast.torque))
    if case == "everything":  # the limits are active, so the test covers them
        assert np.max(np.abs(fast.torque)) == pytest.approx(0.7)
        assert np.max(np.abs(fast.omega_meas[:, 2])) == pytest.approx(1000.1)


def test_batch_rows_are_the_single_runs_bit_for_bit(paper):
    """Runs that differ in plant, gains, reference, delay, actuator and noise, batched on
    one or two threads, equal each one run alone: one kernel, the same arithmetic."""
    base = dataclasses.replace(paper, implementation=Implementation(2500.0))
    one_segment = dataclasses.replace(paper.reference, segments=paper.reference.segments[:1])
    scs = [
        base,
        dataclasses.replace(
            base,
            plant=Plant(
                inertia=((2.1e-4, 0.0, 0.0), (0.0, 2.0e-4, 0.0), (0.0, 0.0, 3.9e-4)), mass=0.05, arm=0.01
            ),
            gains=Gains(Lambda=20e6, eta=10e3, gamma=400.0),
        ),
        dataclasses.replace(
            base,
            reference=one_segment,
            implementation=Implementation(2500.0, delay=1e-4),
            actuator=Actuator(bandwidth_hz=800.0),
        ),
        dataclasses.replace(
            base,
            sensors=Sensors(gyro_noise_density=2e-3, seed=11),
            initial=Initial(rotation_vector=(0.1, 0.0, 0.0), omega=(0.0, 0.0, 990.0)),
        ),
    ]
    batch = simulate_sampled_batch(scs, duration=0.03, workers=2)
    again = simulate_sampled_batch(scs, duration=0.03, workers=1)
    assert np.array_equal(batch.Psi, again.Psi) and np.array_equal(batch.torque, again.torque)
    for k, sc in enumerate(scs):
        r = simulate_sampled(sc, duration=0.03, steps_per_sample=batch.steps_per_sample)
        assert np.array_equal(batch.Psi[k], r.Psi)
        assert np.array_equal(batch.omega[k], r.omega)
        assert np.array_equal(batch.q[k], r.R[:, :, 2])
        assert np.array_equal(batch.torque[k], r.torque)
        assert np.array_equal(batch.torque_peak[k], r.torque_peak)
    assert np.all(batch.orthogonality < 1e-12)
    assert not np.any(batch.diverged)


def _step(paper, fs, *, delay=0.0, actuator=None):
    """A 1-degree tilt off the spinning equilibrium with a long hold, sampled at ``fs`` Hz."""
    ref = dataclasses.replace(paper.reference, segments=(), hold=10.0)
    return dataclasses.replace(
        paper,
        reference=ref,
        initial=Initial(
            rotation_vector=(math.radians(1.0), 0.0, 0.0), omega=(0.0, 0.0, paper.reference.spin)
        ),
        implementation=Implementation(sample_rate=fs, delay=delay),
        actuator=actuator,
    )


@pytest.mark.parametrize("factor", [0.85, 1.5])
def test_step_on_the_fast_path_and_the_adaptive_reference_gives_the_same_numbers(paper, factor):
    """Acceptance (issue 14): the 1-degree step diverges 15 % below the critical rate and
    converges 50 % above it on both paths, whose Psi agree to the fast path's own step error
    (estimated by halving the step; RKMK4 error ~h^4, so |P48 - P96| bounds it with a
    factor 16/15) plus the adaptive run's tolerance (1e-12 relative, grown by the loop)."""
    fs = factor * CRITICAL_HZ
    sc = _step(paper, fs)
    dur = 40.0 / fs
    adaptive = simulate_sampled_adaptive(sc, duration=dur)
    fast = simulate_sampled(sc, duration=dur, steps_per_sample=48)
    finer = simulate_sampled(sc, duration=dur, steps_per_sample=96)
    for r in (adaptive, fast):
        if factor < 1.0:
            assert r.Psi[-1] > 1e3 * r.Psi[0]
        else:
            assert r.Psi[-1] < 1e-8 * r.Psi[0] and not r.diverged
    step_error = np.abs(fast.Psi - finer.Psi) * 16.0 / 15.0
    assert np.all(np.abs(fast.Psi - adaptive.Psi) <= 2.0 * step_error + 1e-9 * np.max(adaptive.Psi))


def test_fast_path_converges_to_the_adaptive_reference_at_fourth_order(paper):
    """With a delay (two holds a period) and an actuator lag the held torque is smooth
    inside every step, so the RKMK4 path keeps its order 4: halving the step divides the
    distance to the adaptive run by ~16 (a rate-limit or saturation corner inside a step
    would lower that step's order; none here)."""
    sc = _step(
        paper, 1.5 * CRITICAL_HZ, delay=0.3 / (1.5 * CRITICAL_HZ), actuator=Actuator(bandwidth_hz=3000.0)
    )
    dur = 40.0 / sc.implementation.sample_rate
    adaptive = simulate_sampled_adaptive(sc, duration=dur)
    errs = [
        np.max(np.abs(simulate_sampled(sc, duration=dur, steps_per_sample=m).omega - adaptive.omega))
        for m in (24, 48, 96)
    ]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def test_pdav_simulate_runs_the_sampled_loop_of_a_scenario_with_hardware(tmp_path):
    """`pdav simulate` on a scenario with [implementation] reports the sampled loop (its
    numbers those of simulate_sampled), and writes its data and figure with --out."""
    import json

    from typer.testing import CliRunner

    from pdav.analysis.sampled.sampled_summary import sampled_summary
    from pdav.cli import app
    from pdav.cli.simulate import apply_overrides
    from pdav.io.scenario import load_scenario

    f = tmp_path / "hw.toml"
    f.write_text("[implementation]\nsample_rate = 3000.0\ndelay = 1e-4\n[actuator]\nbandwidth_hz = 900.0\n")
    out = tmp_path / "out"
    argv = ["simulate", "--scenario", str(f), "--segment-duration", "0.2", "--json", "--out", str(out)]
    r = CliRunner().invoke(app, argv)
    assert r.exit_code == 0, r.output
    got = json.loads(r.stdout)
    sc = apply_overrides(load_scenario(f), segment_duration=0.2)
    want = sampled_summary(simulate_sampled(sc)).to_dict()
    assert got["loop"] == "sampled" and got["sample_rate_hz"] == 3000.0
    for k in ("max_pointing_error_percent", "max_spin_error", "max_torque_components", "samples"):
        assert got[k] == want[k], k
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "sampled.nc",
        "sampled_run.png",
        "summary.json",
    ]


def test_torque_peak_sees_the_extreme_between_samples(paper):
    """With a delay the held command switches at t_k + f: without an actuator lag the
    torque there is the newer command, so the per-period peak is max(|u_{k-1}|, |u_k|) and
    exceeds the torque recorded at t_k wherever the command grows."""
    sc = dataclasses.replace(paper, implementation=Implementation(2000.0, delay=2e-4))
    r = simulate_sampled(sc, duration=0.05)
    u_prev = np.vstack([np.zeros((1, 3)), r.u[:-1]])  # in force on [t_k, t_k + f)
    np.testing.assert_array_equal(r.torque, u_prev)
    np.testing.assert_array_equal(r.torque_peak, np.maximum(np.abs(u_prev), np.abs(r.u)))
    assert np.max(r.torque_peak - np.abs(r.torque)) > 0.0


@pytest.mark.parametrize("kind", ["lag", "slew", "lag+slew"])
def test_actuator_closed_form_solves_its_differential_equation(kind):
    """actuator_axis (the one source every engine evaluates) against scipy's DOP853 on
    z' = clip(w_b (c - z), +-rate) itself, from random states and commands, through the
    slew-to-lag corner: to 1e-9 of the command's scale (the integrator's tolerance is
    1e-12; the corner is a kink in z', which DOP853 resolves by step rejection)."""
    from scipy.integrate import solve_ivp

    from pdav.model.backends import numpy_backend

    nb = numpy_backend()
    lag, slew = "lag" in kind, "slew" in kind
    rng = np.random.default_rng(7)
    for _ in range(30):
        w_b = rng.uniform(50.0, 5000.0) if lag else np.inf
        rate = rng.uniform(1.0, 200.0) if slew else np.inf
        z0, c = rng.uniform(-1.0, 1.0, 2)
        dur = rng.uniform(1e-4, 3e-2)

        if not lag:  # a pure slew: z' = +-rate until z reaches c (after that z' is 0)
            dur = min(dur, abs(c - z0) / rate)

        def rhs(s, z, w_b=w_b, rate=rate, c=c, z0=z0):
            v = w_b * (c - z[0]) if lag else np.sign(c - z0) * np.inf
            return [np.clip(v, -rate, rate)]

        sol = solve_ivp(rhs, (0.0, dur), [z0], method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
        for s in np.linspace(0.0, dur, 7):
            want = sol.sol(s)[0]
            got = float(nb.actuator_axis(z0, c, s, w_b, rate, lag, slew))
            assert abs(got - want) <= 1e-9 * max(abs(c), abs(z0), 1e-3), (kind, s, got, want)
