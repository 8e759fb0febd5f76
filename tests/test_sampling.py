"""The sampled loop (issue 14): scenario sections, the exact one-sample map against an
independent ZOH discretization, and the simulation of the sampled loop."""

from __future__ import annotations

import dataclasses
import math

from pdav._jax import jit

import jax.numpy as jnp
import numpy as np
import pytest

from pdav.analysis.linear.floquet import full_A, true_linearization
from pdav.analysis.sampled.sampling import (
    body_plant_model,
    controller_gain,
    critical_sample_rate,
    exact_jacobian,
    exact_jacobian_fd,
    loop_point,
    reduced,
    spectral_radius,
    symmetry_residual,
    zoh_jacobian,
)
from pdav.errors import ParameterError, ScenarioError
from pdav.integrate.sampled import actuator_arrays, held_flow, hold_layout
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.io.scenario import paper_scenario, parse_scenario, scenario_digest, scenario_to_dict
from pdav.model.arrays import plant_arrays
from pdav.model.equilibria import equilibrium
from pdav.model.implementation import Actuator, Implementation, implementation_warnings
from pdav.model.params import Gains, Initial, Plant


@pytest.fixture(scope="module")
def paper():
    return paper_scenario()


# --------------------------------------------------------------------------- sections


def test_sections_parse_and_absent_sections_leave_the_scenario_unchanged(paper):
    sc = parse_scenario(
        {
            "implementation": {"sample_rate": 2000.0, "delay": 1e-4},
            "actuator": {"torque_limit": [0.3, 0.3, 0.1], "rate_limit": 50.0, "bandwidth_hz": 400.0},
            "sensors": {
                "gyro_noise_density": 1e-4,
                "gyro_bias": [0.01, 0, 0],
                "gyro_range": 2000.0,
                "seed": 7,
            },
        }
    )
    assert sc.implementation.delay_periods == (0, pytest.approx(1e-4))
    assert sc.actuator.torque_limit == (0.3, 0.3, 0.1)
    assert sc.sensors.seed == 7 and implementation_warnings(sc) == []
    # no section: the dict (hence the digest and every cache key and figure) is as before
    assert set(scenario_to_dict(paper)) == {"plant", "gains", "reference", "integrator", "initial"}
    bare = dataclasses.replace(sc, implementation=None, actuator=None, sensors=None)
    assert scenario_to_dict(bare) == scenario_to_dict(parse_scenario({}))
    assert scenario_digest(bare) == scenario_digest(parse_scenario({}))
    assert "implementation" in scenario_to_dict(sc)


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"implementation": {"sample_rate": 1000.0, "delay": 0.5}}, "sample periods"),
        ({"implementation": {"delay": 1e-3}}, "needs sample_rate"),
        ({"implementation": {"sample_rate": -1.0}}, "must be positive"),
        ({"implementation": {"sample_rate": 1e3}, "actuator": {"bandwidth_hz": -3.0}}, "bandwidth_hz"),
        ({"implementation": {"sample_rate": 1e3}, "sensors": {"gyro_range": -1.0}}, "gyro_range"),
        ({"implementation": {"sample_rate": 1e3}, "sensors": {"seed": 1.5}}, "seed"),
        ({"implementation": {"sample_rate": 1e3}, "actuator": {"torque_limit": [1, 0, 1]}}, "positive"),
        ({"actuator": {"bandwidth_hz": 100.0}}, "needs an [implementation]"),
        ({"implementation": {"sample_rate": 1e3, "jitter": 1.0}}, "unknown key"),
    ],
)
def test_bad_sections_give_one_clear_line(data, needle):
    with pytest.raises(ScenarioError) as e:
        parse_scenario(data)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_gyro_range_below_the_spin_is_flagged():
    sc = parse_scenario({"implementation": {"sample_rate": 1e3}, "sensors": {"gyro_range": 34.9}})
    (w,) = implementation_warnings(sc)
    assert w.startswith("WARNING") and "34.9" in w and "1000" in w


# --------------------------------------------------------------------------- linear map


def test_body_plant_model_closed_by_the_gain_is_the_true_linearization(paper):
    """The hand-written plant (A, B) with K = du/dx reproduces floquet's autodiff of the
    continuous closed loop (body chart), and with the chart rotation dropped, eq:mat frozen
    at t = 0 in the full chart (floquet.full_A): independent derivations, equal to rounding."""
    for spin in (1000.0, 350.0):
        pt = loop_point(paper, spin=spin, sample_rate=1e3)
        A, B = body_plant_model(paper.plant, spin)
        K = controller_gain(pt)
        eq = equilibrium(paper, spin=spin)
        ref = true_linearization(eq, "body").A
        np.testing.assert_allclose(A + B @ K, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
        A[:3, :3] = 0.0
        fro = np.asarray(full_A(eq.R, eq.omega, eq.ref_state, eq.gains))
        np.testing.assert_allclose(A + B @ K, fro, rtol=0, atol=1e-9 * np.abs(fro).max())


@pytest.mark.parametrize(("delay", "bw"), [(0.0, None), (6.5e-4, 800.0), (8e-4, None)])
def test_exact_jacobian_autodiff_fd_and_zoh_agree(paper, delay, bw):
    """Autodiff of the exact map against central differences (error ~ rounding/step +
    step^2, about 1e-8 here) and against the ZOH of the linear model (RK4 error, about
    1e-10): 1e-6 leaves room for both and still fails on any modelling slip (a wrong
    sign or frame changes entries at order 1). The delays: none; 1.625 periods with a lag
    (split, two commands in flight: ``c_a`` the oldest, ``c_b`` the next); exactly 2
    periods (no split, ``c_b`` the oldest): the autodiff Jacobian is assembled from the
    inputs a period reads, the differences are of the whole map."""
    pt = loop_point(paper, sample_rate=2500.0, delay=delay, bandwidth_hz=bw)
    M, residual = exact_jacobian(pt)
    assert residual < 1e-12  # the equilibrium is a fixed point of the sampled loop
    assert symmetry_residual(M) < 1e-9  # eta_3 is mapped to itself: the neutral mode
    s = np.ones(M.shape[0])
    s[3:6] = 1000.0  # compare in (eta, dw / omega_d, commands) so entries are commensurate
    s[6:] = 1.0 / np.abs(controller_gain(pt)).max()

    def scaled(X):
        return X * s[None, :] / s[:, None]

    for other in (exact_jacobian_fd(pt), zoh_jacobian(pt, "control"), zoh_jacobian(pt, "expm")):
        err = np.abs(scaled(other) - scaled(M)).max() / np.abs(scaled(M)).max()
        assert err < 1e-6


def test_continuous_limit_multipliers_are_exp_lambda_t(paper):
    """At a high rate the reduced multipliers tend to exp(lambda T) with lambda the true
    exponents -Lambda/eta (twice) and -gamma (three times) (DESIGN items 6 and 7); the ZOH
    error of log(mu)/T is first order in T, so it must halve when T halves."""
    g = paper.gains
    lam = np.sort([-g.Lambda / g.eta] * 2 + [-g.gamma] * 3)
    errs = []
    for fs in (1e5, 2e5):
        M, _ = exact_jacobian(loop_point(paper, sample_rate=fs))
        got = np.sort(np.log(np.abs(np.linalg.eigvals(reduced(M)))) * fs)
        errs.append(np.abs(got - lam).max() / np.abs(lam).max())
    assert errs[0] < 0.02
    assert 1.8 < errs[0] / errs[1] < 2.2


@pytest.mark.parametrize(
    ("gains", "spin"),
    [
        (None, 1000.0),
        (Gains(Lambda=4e6, eta=5e3, gamma=200.0), 300.0),
        (Gains(Lambda=4e6, eta=5e3, gamma=200.0), 3000.0),
    ],
)
def test_critical_rate_agrees_with_python_control_zoh(paper, gains, spin):
    """Acceptance (issue 14, issue 15 item 4): the critical ZOH rate of the exact map
    agrees with python-control's sample_system of the body-frame model to 0.5 %."""
    sc = paper if gains is None else dataclasses.replace(paper, gains=gains)
    pt = loop_point(sc, spin=spin, sample_rate=1e3)
    exact = critical_sample_rate(pt, "exact", rtol=1e-6)
    zoh = critical_sample_rate(pt, "control", rtol=1e-6)
    assert exact > 0.0 and abs(exact - zoh) / zoh < 5e-3
    # and it is a boundary: unstable just below, stable just above
    assert spectral_radius(zoh_jacobian(dataclasses.replace(pt, sample_rate=0.99 * exact))) > 1.0
    assert spectral_radius(zoh_jacobian(dataclasses.replace(pt, sample_rate=1.01 * exact))) < 1.0


def test_the_boundary_is_bisected_on_the_fast_radius_and_confirmed_by_the_exact_one():
    """``critical._boundary`` with a fast radius: where the two agree on every midpoint's
    side, exactly the value of the bisection on the exact radius alone, for at most 4 exact
    evaluations (the scan's bracket and the bisection's last); where the fast one's boundary
    lies 0.3 % off (outside ``rtol``), its last bracket fails the check and the exact
    bisection gives its own value."""
    from pdav.analysis.sampled.critical import _boundary

    calls: list[float] = []

    def exact(x: float) -> float:  # unstable at 3 and below
        calls.append(x)
        return 3.0 / x

    def down(x: float) -> float:
        return 0.85 * x

    alone = _boundary(exact, 10.0, down, 1e-3, 1e-5)
    n_alone = len(calls)
    # the scan 10, 8.5, ... 2.72 (9 calls), then the bisection (14)
    assert alone == pytest.approx(3.0, rel=1e-5) and n_alone == 9 + 14
    calls.clear()
    assert _boundary(exact, 10.0, down, 1e-3, 1e-5, fast=lambda x: 3.0 / x * (1.0 + 1e-12)) == alone
    assert len(calls) == 4
    calls.clear()
    assert _boundary(exact, 10.0, down, 1e-3, 1e-5, fast=lambda x: 3.01 / x) == alone
    assert len(calls) == 4 + 14  # the failed check, then the exact bisection


# --------------------------------------------------------------------------- simulation


def test_held_flow_is_fourth_order_in_the_step(paper):
    """One sample period of the plant under a held command through a lag (smooth torque):
    halving the step divides the error by ~16 (RK4), errors against 512 steps."""
    impl = Implementation(sample_rate=500.0)
    act = Actuator(bandwidth_hz=300.0)
    acts = actuator_arrays(act)
    p = plant_arrays(Plant(inertia=paper.plant.inertia, mass=0.05, arm=0.01))
    R0 = jnp.asarray(np.eye(3))
    w0 = jnp.asarray([3.0, -2.0, 1000.0])
    z0 = jnp.asarray([0.0, 0.0, 0.0])
    c = jnp.asarray([0.02, -0.01, 0.005])

    ms = (16, 32, 64, 512)

    @jit
    def run(R0, w0, z0, c):  # noqa: N803 - one compilation for every step count
        out = []
        for m in ms:
            R, w, _ = held_flow(p, R0, w0, z0, c, impl.period, m, acts, hold_layout(impl, act, m))
            out.append(jnp.concatenate([R.ravel(), w / 1000.0]))
        return out

    *runs, ref = (np.asarray(x) for x in run(R0, w0, z0, c))
    errs = [np.abs(x - ref).max() for x in runs]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.7) & (orders < 4.3)), orders


def _step_scenario(paper, fs, degrees):
    """A tilt of ``degrees`` from the spinning equilibrium with a long hold at ``fs`` Hz."""
    ref = dataclasses.replace(paper.reference, segments=(), hold=10.0)
    return dataclasses.replace(
        paper,
        reference=ref,
        initial=Initial(
            rotation_vector=(math.radians(degrees), 0.0, 0.0), omega=(0.0, 0.0, paper.reference.spin)
        ),
        implementation=Implementation(sample_rate=fs),
    )


def test_one_degree_step_diverges_below_and_converges_above_the_critical_rate(paper):
    """Acceptance: at 0.85x the critical rate the simulated 1-degree step diverges, at 1.5x
    it converges; in the linear range sqrt(Psi) ~ |eta| / sqrt(2) grows/decays per sample
    by the spectral radius of the exact map (within 5 %: the fit skips 8 samples, after
    which the other modes' share, decaying as (|mu_2|/|mu_1|)^k, is small)."""
    crit = critical_sample_rate(loop_point(paper, sample_rate=1e3), "zoh")
    for factor in (0.85, 1.5):
        fs = factor * crit
        res = simulate_sampled(_step_scenario(paper, fs, 1.0), duration=40.0 / fs, steps_per_sample=48)
        rho = spectral_radius(exact_jacobian(loop_point(paper, sample_rate=fs))[0])
        if factor < 1.0:
            assert rho > 1.0 and res.diverged and np.nanmax(res.Psi) > 1e3 * res.Psi[0]
        else:
            assert rho < 1.0 and res.Psi[-1] < 1e-8 * res.Psi[0] and not res.diverged
        # the same run from a 1e-3 degree tilt stays linear for 40 samples (same compilation)
        amp = np.sqrt(
            simulate_sampled(_step_scenario(paper, fs, 1e-3), duration=40.0 / fs, steps_per_sample=48).Psi
        )
        k = np.arange(8, 24)
        rate = np.exp(np.polyfit(k, np.log(amp[k]), 1)[0])
        assert abs(rate / rho - 1.0) < 0.05, (factor, rate, rho)


def test_sampled_loop_needs_an_implementation(paper):
    with pytest.raises(ParameterError):
        simulate_sampled(paper, duration=0.01)


# --------------------------------------------------------------------------- command line


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["sampling", "--omega-d", "1:2"], "START:STOP:N"),
        (["sampling", "--omega-d", "-5:5:3"], "omega_d = 0"),
    ],
)
def test_cli_bad_input_is_one_line_and_exit_2(capsys, argv, needle):
    from pdav.cli import main

    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err
    assert e.value.code == 2 and needle in err and err.count("\n") == 1


def test_cli_rejects_a_bad_section_before_any_work(capsys, tmp_path):
    from pdav.cli import main

    f = tmp_path / "bad.toml"
    f.write_text("[implementation]\nsample_rate = 1000.0\n[actuator]\nbandwidth_hz = -5.0\n")
    with pytest.raises(SystemExit) as e:
        main(["sampling", "--scenario", str(f), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "bandwidth_hz" in err and not (tmp_path / "o").exists()


# --------------------------------------------------------------------------- semantics


def _short(paper, **hardware):
    """A 0.3 s quarter turn and a 0.1 s hold at 2 kHz: cheap runs of the sampled loop."""
    seg = dataclasses.replace(paper.reference.segments[0], duration=0.3)
    ref = dataclasses.replace(paper.reference, segments=(seg,), hold=0.1)
    return dataclasses.replace(
        paper, reference=ref, implementation=Implementation(sample_rate=2000.0), **hardware
    )


def test_delay_holds_each_command_from_t_k_plus_delay(paper):
    """delay = 1.5 T: on [t_k, t_k + T/2) the torque is u_{k-2} (zero for k < 2)."""
    sc = _short(paper)
    sc = dataclasses.replace(sc, implementation=Implementation(sample_rate=2000.0, delay=1.5 / 2000.0))
    res = simulate_sampled(sc, duration=0.02, steps_per_sample=8)
    np.testing.assert_array_equal(res.torque[:2], 0.0)
    np.testing.assert_array_equal(res.torque[2:], res.u[:-2])


def test_saturation_bounds_the_torque_and_is_inactive_above_the_peak(paper):
    sc = _short(paper)
    free = simulate_sampled(sc, steps_per_sample=8)
    peak = np.abs(free.u).max(axis=0)
    lim = tuple(0.5 * peak)
    sat = simulate_sampled(dataclasses.replace(sc, actuator=Actuator(torque_limit=lim)), steps_per_sample=8)
    assert np.all(np.abs(sat.torque) <= np.asarray(lim))
    assert np.any(np.isclose(np.abs(sat.torque), np.asarray(lim)[None, :], rtol=0, atol=0))
    loose = Actuator(torque_limit=tuple(1.01 * peak))
    same = simulate_sampled(dataclasses.replace(sc, actuator=loose), steps_per_sample=8)
    np.testing.assert_array_equal(same.omega, free.omega)


def test_gyro_reading_is_bias_plus_seeded_noise_clipped_to_the_range(paper):
    from pdav.model.implementation import Sensors, noise_samples

    sens = Sensors(gyro_noise_density=1e-3, gyro_bias=(0.01, -0.02, 0.0), seed=11)
    sc = _short(paper, sensors=sens)
    res = simulate_sampled(sc, duration=0.01, steps_per_sample=8)
    n = noise_samples(sens, res.u.shape[0])
    sigma = 1e-3 * math.sqrt(2000.0)  # density * sqrt(sample_rate)
    expect = res.omega[:-1] + np.asarray(sens.gyro_bias) + sigma * n[:, :3]
    np.testing.assert_allclose(res.omega_meas, expect, rtol=0, atol=1e-12)
    again = simulate_sampled(sc, duration=0.01, steps_per_sample=8)
    np.testing.assert_array_equal(again.omega_meas, res.omega_meas)  # reproducible from the seed
    clipped = dataclasses.replace(sens, gyro_range=35.0)
    res2 = simulate_sampled(dataclasses.replace(sc, sensors=clipped), duration=0.01, steps_per_sample=8)
    np.testing.assert_array_equal(res2.omega_meas[:, 2], 35.0)  # a 2000 deg/s gyro at 1000 rad/s


def test_torque_margin_brackets_a_failure(paper):
    """The bisection's two bracketing runs: the smaller limit fails, the larger succeeds,
    within rtol; the unlimited run succeeds with the peak demand above the found limit."""
    from pdav.analysis.sampled.saturation import torque_margin

    tm = torque_margin(_short(paper), steps_per_sample=8, rtol=0.02)
    assert tm.unlimited_error_deg <= tm.max_error_deg <= tm.tolerance_deg < tm.failing_error_deg
    assert tm.failing_limit[0] < tm.min_limit[0] <= 1.02 * tm.failing_limit[0]
    assert tm.min_limit[0] <= max(tm.peak_torque) * 1.001


def test_noise_effect_is_zero_noise_exact_and_grows_with_the_density(paper):
    """Density 0 reproduces the noiseless run exactly; the error grows with the density."""
    from pdav.analysis.sampled.saturation import noise_effect, pointing_error_deg

    sc = _short(paper)
    ne = noise_effect(sc, [0.0, 1e-2], steps_per_sample=8)
    res = simulate_sampled(sc, steps_per_sample=8)
    err = pointing_error_deg(res.Psi)[res.t >= res.t[-1] - sc.reference.hold]
    assert ne.max_deg[0] == err.max()
    assert ne.rms_deg[1] > ne.rms_deg[0] and ne.psi_spectrum.shape == (2, ne.freq_hz.size)
    assert set(ne.to_xarray().data_vars) == {"max_deg", "rms_deg", "psi_spectrum"}


def test_steady_noise_effect_is_zero_without_noise_and_linear_in_the_density(paper):
    """steady=True: a hold at the desired equilibrium, which the sampled loop keeps exactly
    without noise (u_e = 0), so the error is 0; with noise the loop responds linearly, so a
    tenfold density gives a tenfold angle. The angles are below 1e-3 rad, where the
    nonlinear terms are that small relative to the linear ones: 1e-3 relative is room."""
    from pdav.analysis.sampled.saturation import noise_effect

    ne = noise_effect(_short(paper), [0.0, 1e-4, 1e-3], steps_per_sample=8, steady=True)
    assert ne.max_deg[0] == 0.0 and ne.rms_deg[0] == 0.0
    assert ne.rms_deg[2] / ne.rms_deg[1] == pytest.approx(10.0, rel=1e-3)
    assert np.radians(ne.max_deg[2]) < 1e-3
    assert ne.hold_s == 0.1
