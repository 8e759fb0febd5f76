"""Loop margins at the plant input (issue 15 item 3), each confirmed by simulation."""

from __future__ import annotations

import dataclasses
import itertools
import json

import jax.numpy as jnp
import numpy as np
import pytest

from pdav.analysis.linear.floquet import coordinates, perturb, true_linearization
from pdav.analysis.robustness import margins as mg
from pdav.analysis.robustness.disk_margin import _balanced_sensitivity
from pdav.analysis.robustness.loop_model import _KEEP
from pdav.cli import main
from pdav.integrate import sample_flow
from pdav.io.scenario import paper_scenario
from pdav.model import plant as plant_mod
from pdav.model.arrays import plant_arrays
from pdav.model.control import control_torque
from pdav.model.equilibria import equilibrium
from pdav.model.params import Gains


@pytest.fixture(scope="module")
def result():
    return mg.margins(paper_scenario())


@pytest.fixture(scope="module")
def lm():
    return mg.loop_model(paper_scenario())


def _rate_at(lm, p):
    return mg.perturbed_rate(lm, p)


def test_loop_model_is_the_reduced_true_linearization(lm):
    sc = paper_scenario()
    a_true = true_linearization(equilibrium(sc, "desired"), "body").A
    keep = list(_KEEP)
    ref = a_true[np.ix_(keep, keep)]
    # the removed eta_3 is the symmetry: its column of the closed loop vanishes
    assert np.max(np.abs(a_true[:, 2])) == 0.0
    assert np.max(np.abs(lm.A_p + lm.B_p @ lm.K - ref)) <= 1e-14 * np.max(np.abs(ref))
    lam, eta, gam = 25e6, 12e3, 500.0
    got = np.sort(lm.closed_loop_poles().real)
    assert np.allclose(got, [-lam / eta] * 2 + [-gam] * 3, rtol=1e-9)
    d = json.loads(json.dumps(lm.to_dict()))
    assert np.array_equal(np.array(d["K"]), lm.K) and d["states"] == list(mg.REDUCED_STATES)


def test_gain_margins_python_control_against_eigenvalues(result, lm):
    """stability_margins' gm (frequency response) against the eigenvalue root (Brent)."""
    u1, u2, u3 = result.channels
    for c in (u1, u2):
        assert c.gain_lower > 0.0 and c.gain_upper == np.inf
        assert abs(c.python_control_gm - c.gain_lower) <= 1e-9 * c.gain_lower
        assert abs(c.python_control_wg - c.gain_lower_frequency) <= 1e-6 * max(1.0, c.gain_lower_frequency)
    # the spin loop is gamma/s: no gain margin either way, 90 deg at gamma
    assert u3.gain_lower == 0.0 and u3.gain_upper == np.inf
    assert abs(u3.phase_margin - 90.0) < 1e-9 and abs(u3.crossover - 500.0) < 1e-9
    for i, c in enumerate((u1, u2)):
        # the closed-loop rate changes sign at the margin (1e-6 either side)
        assert _rate_at(lm, mg.Perturbation.gain(i, c.gain_lower * (1 + 1e-6))) < 0.0
        assert _rate_at(lm, mg.Perturbation.gain(i, c.gain_lower * (1 - 1e-6))) > 0.0


def test_phase_margins_by_all_pass_eigenvalues(result, lm):
    """An all-pass of exactly the phase margin's lag at the crossover puts a pole on the
    axis: eigenvalues of the augmented loop, independent of stability_margins."""
    for i, c in enumerate(result.channels):
        # one crossover each: the lag margin is python-control's phase margin
        assert c.phase_checkable and len(c.crossovers) == 1
        assert abs(c.lag_margin - c.phase_margin) < 1e-6 and abs(c.crossovers[0] - c.crossover) < 1e-6
        inside = mg.Perturbation.phase_lag(i, c.phase_margin * (1 - 1e-6), c.crossover)
        outside = mg.Perturbation.phase_lag(i, c.phase_margin * (1 + 1e-6), c.crossover)
        assert _rate_at(lm, inside) < 0.0 < _rate_at(lm, outside)
        assert abs(c.delay_margin - np.radians(c.phase_margin) / c.crossover) < 1e-15


def test_mu_against_known_cases():
    rng = np.random.default_rng(3)
    d = np.diag(rng.normal(size=3) + 1j * rng.normal(size=3))
    assert abs(mg.mu_upper(d)[0] - np.max(np.abs(d))) < 1e-9
    a, b = rng.normal(size=3) + 1j * rng.normal(size=3), rng.normal(size=3) + 1j * rng.normal(size=3)
    rank1 = np.outer(a, b.conj())
    want = float(np.sum(np.abs(a * b)))  # mu of a rank-one matrix, in closed form
    assert abs(mg.mu_upper(rank1)[0] - want) < 1e-7 * want
    assert abs(mg.mu_brute_force(rank1)[0] - want) < 1e-9 * want
    full = rng.normal(size=(3, 3)) + 1j * rng.normal(size=(3, 3))
    lower, upper = mg.mu_brute_force(full)[0], mg.mu_upper(full)[0]
    # for three complex scalar blocks the D-scaled bound is mu itself
    assert lower <= upper * (1 + 1e-9) and upper - lower < 1e-6 * upper


def test_disk_margin_checks(result, lm):
    d = result.disk
    # D-scaled upper bound and brute-force lower bound of mu agree; sigma_max bounds it
    assert abs(d.alpha - d.alpha_brute_force) <= 1e-6 * d.alpha
    assert d.alpha_unstructured <= d.alpha * (1 + 1e-12)
    assert np.allclose(np.abs(d.worst_delta), d.alpha, rtol=1e-5)
    assert abs(d.gain_lower * d.gain_upper - 1.0) < 1e-12  # skew 0: symmetric in dB
    # the worst perturbation makes I + L F singular at its frequency
    m = _balanced_sensitivity(lm, np.array([d.check_frequency]))[0]
    assert abs(np.linalg.det(np.eye(3) - m @ np.diag(d.worst_delta))) < 1e-6
    # every static gain combination inside the disk's gain range is stable (the theorem),
    # the realized worst case just outside is not
    for g in itertools.product(*[[d.gain_lower * 1.001, 1.0, d.gain_upper * 0.999]] * 3):
        assert np.max(lm.closed_loop_poles(np.array(g)).real) < 0.0
    a_max = 0.2 / 1e-5
    assert _rate_at(lm, mg.Perturbation.disk(d.worst_delta, d.check_frequency, 1.001, a_max)) > 0.0
    assert _rate_at(lm, mg.Perturbation.disk(d.worst_delta, d.check_frequency, 0.999, a_max)) < 0.0


def test_every_margin_confirmed_by_nonlinear_simulation(result):
    assert len(result.checks) >= 14
    assert result.all_confirmed
    sides = {(c.margin, c.side) for c in result.checks}
    for c in result.channels:
        assert (f"{c.channel} phase", "outside") in sides
    assert ("disk (all channels)", "outside") in sides
    for c in result.checks:
        # the nonlinear rate is the linear model's: the fit window still holds some of the
        # faster modes' residue on the decaying side, hence 15 % (+1 /s)
        assert abs(c.measured_rate - c.linear_rate) <= 0.15 * abs(c.linear_rate) + 1.0, c
        assert (c.linear_rate < 0.0) == c.expected_stable


def test_unperturbed_flow_is_pdavs_loop(result):
    """With F = I the augmented RKMK4 run equals pdav's sample_flow (rkmk4_step) on the
    same plant + control law: the second form of the stepper, pinned to the first."""
    sc = paper_scenario()
    eq = equilibrium(sc, "desired")
    x0 = mg.CHECK_X0 * 1e3
    # the checks' batch shape, so the flow compiled for `result` is reused
    t, xs = mg.perturbed_flows(sc, [mg.Perturbation.identity()] * 6, x0, duration=0.25, step=1e-5,
                               n_samples=250)  # fmt: skip
    p, m = plant_arrays(sc.plant), plant_arrays(sc.controller_plant)

    def field(args, t, R, w):  # noqa: N803
        u, _ = control_torque(m, eq.gains, R, w, eq.ref_state)
        return plant_mod.omega_dot(p, R, w, u), jnp.zeros(())

    R0, w0 = perturb(eq, x0, "body")
    tt, R, w, _ = sample_flow(field, None, 0.0, R0, w0, 1e-5, 10, 100)
    ref = np.array([np.asarray(coordinates(eq, R[k], w[k], "body", tt[k])) for k in range(10)])
    assert np.allclose(t[:10], np.asarray(tt), rtol=1e-15)
    # same arithmetic in both steppers: agreement to rounding over the first 1000 steps
    assert np.max(np.abs(xs[0, :10] - ref)) <= 1e-12 * np.max(np.abs(ref))
    assert np.all(xs == xs[0])


def test_other_gains_two_crossovers_and_checks():
    """soft.toml's gains at omega_d = 1000: u2 crosses 0 dB twice and a phase *lead* of 42 deg
    destabilizes it (python-control reports PM = -42); every other margin is still
    confirmed by the nonlinear runs."""
    sc = dataclasses.replace(paper_scenario(), gains=Gains(Lambda=1e6, eta=1e3, gamma=100.0))
    m = mg.margins(sc, spin=1000.0)
    assert np.allclose(np.sort(m.nominal_poles.real), [-1000] * 2 + [-100] * 3)
    u2 = m.channels[1]
    assert len(u2.crossovers) == 2 and not u2.phase_checkable
    assert abs(u2.phase_margin + u2.lead_margin) < 1e-6 and u2.lead_margin < u2.lag_margin
    assert np.isfinite(u2.gain_upper)  # this loop also has an upper gain limit
    assert abs(m.channels[2].crossover - 100.0) < 1e-9  # the spin loop crosses at gamma
    assert m.all_confirmed and not any(c.margin == "u2 phase" for c in m.checks)
    assert ("u2 upper gain", "outside") in {(c.margin, c.side) for c in m.checks}
    d = json.loads(json.dumps(m.to_dict(), default=str))
    assert d["disk"]["alpha"] == pytest.approx(m.disk.alpha)


def test_cli_margins_json_and_files(tmp_path, capsys):
    out = tmp_path / "m"
    main(["margins", "--no-check", "--json", "--out", str(out)])
    d = json.loads(capsys.readouterr().out)
    assert d["channels"][0]["channel"] == "u1" and d["channels"][0]["gain_upper"] is None  # inf
    assert sorted(d["files"]) == ["margins.json", "margins.nc", "margins.png"]
    for name in d["files"]:
        assert (out / name).stat().st_size > 0
    import xarray as xr

    with xr.open_dataset(out / "margins.nc") as ds:
        assert ds["L_re"].shape == (3, ds.sizes["omega"])


def test_cli_bad_spin_is_one_line(capsys):
    with pytest.raises(SystemExit) as e:
        main(["margins", "--omega-d", "0"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--omega-d" in err
