"""Bearing friction ``-diag(c) omega`` end to end (issue 21): written once in the model
source (:func:`pdav.model.equations.external_torque`) and declared once (a field of
:class:`pdav.model.params.Plant`), it must reach every integrator, the linearization, the
sampled-data analysis, the scenario file, the report's table and Monte Carlo.

The expected values are closed forms, not runs of pdav:

- the controller's model knows the friction: eq:u compensates it exactly, so the tracking
  is what it is without friction and the torque that holds the spin is ``c3 omega_d``;
- it does not: on the hold (``q = q_d``, ``omega_d`` constant) ``e_q3 = 0`` and the spin
  row of eq:S is ``s3 = eta e_omega3``; the plant's extra acceleration ``d3 = -c3 omega_3 /
  J33`` (``J13 = J23 = 0``) enters as ``s3_dot = -gamma s3 + eta d3``, whose fixed point
  is the lag ``e_omega3 = -c3 omega_d / (gamma J33 + c3)``.
"""

from __future__ import annotations

import dataclasses
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest

from pdav.analysis.linear.linear_model import broken_loop
from pdav.analysis.sampled.sampling import (
    body_plant_model,
    controller_gain,
    exact_jacobian,
    loop_point,
    zoh_jacobian,
)
from pdav.errors import ParameterError, ScenarioError
from pdav.integrate import sample_flow
from pdav.integrate.compiled import flow_run, pack
from pdav.integrate.lgvi import closed_loop_torque, lgvi_flow
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.integrate.simulate import initial_state, simulate
from pdav.io.scenario import parse_scenario, scenario_to_dict, scenario_toml
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays
from pdav.model.dispersions import PARAMETERS
from pdav.model.equilibria import equilibrium
from pdav.model.implementation import Implementation
from pdav.model.params import Integrator, Plant, Reference, Scenario, Segment

C = (2e-7, 3e-7, 1e-6)  # N m s/rad: 1e-3 N m of drag on the spin axis at 1000 rad/s
SPIN, HOLD = 1000.0, 0.06  # rad/s, s (30 time constants 1/gamma of s3)


def _scenario(model_friction: tuple[float, float, float]) -> Scenario:
    """A short consistent manoeuvre (20 deg about E1, then about E3, 0.04 s each) and a
    hold, on the paper's body with friction ``C``; the controller's model has
    ``model_friction``. Two segments, as the paper's: the compiled programs of that shape
    are shared with the other tests."""
    plant = Plant(friction=C)
    segments = (Segment(axis=(1.0, 0.0, 0.0), angle_deg=20.0, duration=0.04),
                Segment(axis=(0.0, 0.0, 1.0), angle_deg=20.0, duration=0.04))  # fmt: skip
    return Scenario(
        plant=plant,
        controller_model=dataclasses.replace(plant, friction=model_friction),
        reference=Reference(kind="consistent", spin=SPIN, hold=HOLD, segments=segments),
        integrator=Integrator(step=5e-6, sample_rate=1000.0),
    )


KNOWN, UNKNOWN = _scenario(C), _scenario((0.0, 0.0, 0.0))
J33 = Plant().J[2, 2]
LAG = -C[2] * SPIN / (500.0 * J33 + C[2])  # rad/s, the closed form of the module doc


def _field(la, t, R, w):
    return closed_loop_rhs(la, t, R, w), jnp.zeros(())


def _final_rates(sc: Scenario) -> dict[str, np.ndarray]:
    """The final body rate of ``sc``'s run in every integrator pdav has (the JAX LGVI in its
    torque form; its stepper form is pinned to it by tests/test_lgvi.py)."""
    out = {}
    for m in ("rkmk4", "adaptive"):
        integ = dataclasses.replace(sc.integrator, method=m)
        out[m] = simulate(dataclasses.replace(sc, integrator=integ)).omega[-1]
    la = loop_arrays(sc)
    R0, w0 = initial_state(sc)
    h, n = sc.integrator.step, int(round(sc.reference.duration / sc.integrator.step))
    R0j, w0j = jnp.asarray(R0), jnp.asarray(w0)
    out["jax rkmk4"] = np.asarray(sample_flow(_field, la, 0.0, R0j, w0j, h, 1, n)[2][-1])
    out["jax lgvi"] = np.asarray(lgvi_flow(closed_loop_torque, la, la.plant.J, 0.0, R0j, w0j, h, 1, n).w[-1])
    for method in ("rkmk4", "lgvi"):  # the compiled batched kernels (basin, manifold)
        _, w, *_ = flow_run(R0[None], w0[None], 0.0, h, 1e-9, n, pack(la), integrator=method)
        out[f"numba {method}"] = w[0]
    return out


def test_every_integrator_shows_the_spin_lag_the_closed_loop_predicts():
    """The controller that does not know the friction holds the spin ``|LAG|`` = 0.033 rad/s
    low. After 30 time constants the transient is ``e^-30`` of it; the pointing error of the
    manoeuvre couples into the spin row at second order (~1e-8 relative): 1e-6 relative."""
    rates = _final_rates(UNKNOWN)
    assert len(rates) == 6
    for name, w in rates.items():
        assert w[2] - SPIN == pytest.approx(LAG, rel=1e-6), name
        assert np.all(np.abs(w[:2]) < 1e-6), name


def test_a_known_friction_is_compensated():
    """With the friction in the controller's model, eq:u cancels it: the consistent
    reference is tracked exactly and the spin error stays at the integrator's floor
    (RKMK4, h = 5e-6 s: 2.3e-11 rad/s measured, 1e-9 asserted) all along the manoeuvre."""
    res = simulate(KNOWN)
    assert np.abs(res.e_omega[:, 2]).max() < 1e-9
    assert abs(res.omega[-1, 2] - SPIN) < 1e-9


def test_the_torque_that_holds_the_spin_rises_by_c3_omega_d():
    base = dataclasses.replace(KNOWN, plant=Plant(), controller_model=None)
    u_base, u = simulate(base).u[-1], simulate(KNOWN).u[-1]
    np.testing.assert_allclose(u - u_base, [0.0, 0.0, C[2] * SPIN], rtol=0, atol=1e-12)


def test_sampled_loop_sees_the_friction_in_both_engines():
    """The sampled loop at 4 kHz. The paper's body hangs 20 deg off vertical on the hold, so
    the held command lags the gravity torque that turns with the spin and the spin error
    ripples by ~1e-8 rad/s with or without friction: the runs are compared with the same
    loop without friction. Unknown friction adds the continuous lag (at a constant state the
    held command is constant), known friction adds ``diag(c) omega`` to the command."""
    impl = Implementation(sample_rate=4000.0)
    bare = dataclasses.replace(KNOWN, plant=Plant(), controller_model=None, implementation=impl)
    for engine in ("numba", "jax"):
        ref = simulate_sampled(bare, steps_per_sample=20, engine=engine)
        res = simulate_sampled(
            dataclasses.replace(UNKNOWN, implementation=impl), steps_per_sample=20, engine=engine
        )
        assert res.e_omega[-1, 2] - ref.e_omega[-1, 2] == pytest.approx(LAG, rel=1e-6), engine
        res = simulate_sampled(
            dataclasses.replace(KNOWN, implementation=impl), steps_per_sample=20, engine=engine
        )
        assert abs(res.e_omega[-1, 2] - ref.e_omega[-1, 2]) < 1e-11, engine
        # eq:u adds diag(c) omega at the sample: c3 omega_d, and c_i times the in-plane
        # ripple. The held compensation misses how far that ripple (turning at the spin)
        # moves within a period: at most max(c) |omega_perp| omega_d T
        w = res.omega[-1]
        du = res.u[-1] - ref.u[-1]
        assert du[2] == pytest.approx(C[2] * SPIN, rel=1e-9)
        bound = max(C) * np.hypot(w[0], w[1]) * SPIN * impl.period
        assert np.all(np.abs(du[:2] - np.asarray(C[:2]) * w[:2]) < bound), engine


def test_linearization_gains_minus_J_inverse_diag_c():
    """The plant's ``A_p`` gains ``-J^-1 diag(c)`` in its rate block, the controller's
    ``K`` the compensating ``+diag(c)``: the closed loop ``A_p + B_p K`` is unchanged and
    the torque at the equilibrium is ``c3 omega_d`` (body chart, desired equilibrium)."""
    eq = equilibrium(KNOWN)
    bare = broken_loop(eq, dataclasses.replace(KNOWN, plant=Plant(), controller_model=None))
    fr = broken_loop(eq, KNOWN)
    Ji = np.linalg.inv(Plant().J)
    expected = np.zeros((6, 6))
    expected[3:, 3:] = -Ji @ np.diag(C)
    np.testing.assert_allclose(fr.A_p - bare.A_p, expected, rtol=0, atol=1e-9 * np.abs(expected).max())
    np.testing.assert_allclose(fr.K[:, 3:] - bare.K[:, 3:], np.diag(C), rtol=0, atol=1e-15)
    np.testing.assert_allclose(fr.A, bare.A, rtol=0, atol=1e-9 * np.abs(bare.A).max())
    np.testing.assert_allclose(fr.u_eq, [0.0, 0.0, C[2] * SPIN], rtol=0, atol=1e-15)
    with pytest.raises(ParameterError, match="no equilibrium"):  # the lag moves it
        broken_loop(eq, UNKNOWN)


def _hand_written_plant(plant: Plant, spin: float) -> tuple[np.ndarray, np.ndarray]:
    """eq:eom_1 linearized by hand in the body chart (independent of the model code)."""
    J = plant.J
    Ji = np.linalg.inv(J)
    e3 = np.array([0.0, 0.0, 1.0])

    def hat(v):
        return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])

    w_e = spin * e3
    A = np.zeros((6, 6))
    A[:3, :3], A[:3, 3:] = -hat(w_e), np.eye(3)
    A[3:, :3] = Ji @ (plant.mass * plant.gravity * plant.arm * (np.eye(3) - np.outer(e3, e3)))
    A[3:, 3:] = Ji @ (hat(J @ w_e) - hat(w_e) @ J - np.diag(plant.friction))
    return A, np.vstack([np.zeros((3, 3)), Ji])


@pytest.mark.parametrize("spin", [1000.0, -300.0])
def test_body_plant_model_is_the_hand_written_linear_plant(spin):
    """The sampled analysis' linear plant (autodiff of the model source) against eq:eom_1
    linearized by hand, with gravity, an asymmetric inertia and friction on every axis."""
    plant = Plant(  # eq:Ji as the centre-of-mass inertia of a 0.3 kg body 2 cm out
        mass=0.3,
        arm=0.02,
        friction=(1e-6, 2e-6, 5e-7),
        propeller_torque=(0.0, 0.0, 1e-3),
        inertia_about="centre_of_mass",
    )
    A, B = body_plant_model(plant, spin)
    Ah, Bh = _hand_written_plant(plant, spin)
    np.testing.assert_allclose(A, Ah, rtol=0, atol=1e-12 * np.abs(Ah).max())
    np.testing.assert_allclose(B, Bh, rtol=0, atol=1e-12 * np.abs(Bh).max())


def test_sampled_map_and_zoh_agree_with_friction():
    """The exact one-sample map (autodiff through RKMK4 and the model) and the ZOH of the
    linear plant closed by ``K``: the same to the integrator's error, friction included."""
    sc = dataclasses.replace(KNOWN, reference=Reference(spin=SPIN, segments=()))
    pt = loop_point(sc, sample_rate=2500.0)
    M, residual = exact_jacobian(pt)
    assert residual < 1e-12
    s = np.ones(M.shape[0])
    s[3:6] = SPIN
    s[6:] = 1.0 / np.abs(controller_gain(pt)).max()
    Z = zoh_jacobian(pt, "expm")
    np.testing.assert_allclose(M * s[None, :] / s[:, None], Z * s[None, :] / s[:, None], rtol=0, atol=1e-6)


def test_scenario_file_round_trip_report_row_and_dispersion():
    text = '[plant]\nfriction = [1e-7, 1e-7, 2e-7]\n[dispersions]\n"plant.friction" = ' \
           '{ distribution = "uniform", low = 0.0, high = 1e-7, apply = "offset" }\n'  # fmt: skip
    sc = parse_scenario(tomllib.loads(text))
    assert sc.plant.friction == (1e-7, 1e-7, 2e-7)
    assert sc.controller_plant.friction == sc.plant.friction  # the model defaults to the plant
    assert parse_scenario(tomllib.loads(scenario_toml(sc))) == sc
    assert list(scenario_to_dict(sc)["plant"]["friction"]) == [1e-7, 1e-7, 2e-7]
    assert PARAMETERS["plant.friction"].size == 3 and PARAMETERS["plant.friction"].unit == "N m s/rad"
    from pdav.report.scenario_text import parameter_rows

    rows = [r for r in parameter_rows(sc) if r[1].startswith("bearing friction")]
    assert [r[0] for r in rows] == ["plant"] and rows[0][3] == "N m s/rad" and "2e-07" in rows[0][2]
    with pytest.raises(ScenarioError, match=r"\[plant\] friction .*zero or positive"):
        parse_scenario({"plant": {"friction": [0, 0, -1e-7]}})
    with pytest.raises(ScenarioError, match=r"\[plant\] friction .*3 real numbers"):
        parse_scenario({"plant": {"friction": 1e-7}})


def test_monte_carlo_disperses_friction_and_redraws_negative_values():
    """A normal offset about 0 is negative on some axis 7 times in 8: each such draw is an
    unphysical bearing, refused by Plant's own validation and redrawn (counted)."""
    from pdav.analysis.robustness.campaign import draw_sample, parse_campaign

    camp = parse_campaign(tomllib.loads(
        '[campaign]\nsamples = 8\n[dispersions]\n"plant.friction" = '
        '{ distribution = "normal", std = 1e-7, apply = "offset" }\n[specification]\nmax_spin_error = 0.1\n'
    ))  # fmt: skip
    draws = [draw_sample(camp, i) for i in range(8)]
    for d in draws:
        assert min(d.scenario.plant.friction) >= 0.0 and max(d.scenario.plant.friction) > 0.0
        np.testing.assert_array_equal(d.values, d.scenario.plant.friction)
        assert d.scenario.controller_plant.friction == (0.0, 0.0, 0.0)  # the nominal model
    assert sum(d.rejections for d in draws) > 8


def test_torque_lines_carry_the_friction():
    """The torque-line prediction states eq:eom_1 in closed form (a harmonic split), so the
    friction is written there by hand: here it is checked against the model. The split is
    exact (``diag(c) w = (c1 + c2)/2 w + (c1 - c2)/2 conj(w)`` in-plane, ``c3 omega_3`` on
    the axis); with the friction known the controller tracks the consistent reference
    exactly and the simulated torque is the prediction to the integrator's error (1e-10 of
    it measured, 1e-9 asserted); unknown, the first-order response's error is of the order
    of the lag relative to the spin, 3.3e-5 (measured 5.5e-7 of the peak torque)."""
    from pdav.analysis.tracking import torque_lines as tl

    for sc, tol in ((KNOWN, 1e-9), (UNKNOWN, 3.3e-5)):
        res = simulate(sc)
        p = tl.predict_torque(sc, res.t)
        scale = np.abs(res.u).max()
        assert np.abs(p.u - res.u).max() < tol * scale
        if sc is KNOWN:
            m = tl.ideal_motion(sc, res.t)
            _, kappa, j33 = tl.inplane_asymmetry(sc.plant.J)
            assert np.abs(p.u[:, 0] + 1j * p.u[:, 1] - (p.co + p.counter)).max() <= 1e-12 * scale
            w = m.omega[:, 0] + 1j * m.omega[:, 1]
            u3 = np.imag(kappa * np.conj(w) ** 2) + j33 * m.omega_dot[:, 2] + C[2] * m.omega[:, 2]
            assert np.abs(p.u[:, 2] - u3).max() <= 1e-12 * scale
