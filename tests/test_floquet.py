"""True exponents of the spinning equilibria: Floquet monodromy, time-invariant charts, and
the nonlinear flow, against each other and against the frozen eq:mat."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from pdav import so3
from pdav.analysis.linear.floquet import coordinates, floquet, full_A, perturb, true_linearization
from pdav.analysis.linear.linearize import autodiff_A, clean, frozen_eigen
from pdav.analysis.linear.stability import measurement_window, nonlinear_rate
from pdav.errors import ParameterError
from pdav.io.scenario import paper_scenario
from pdav.model.equilibria import equilibrium
from pdav.model.params import Gains, Scenario

# One step count for every case keeps a single compiled monodromy (gains and spin are
# traced). With it max|lambda| h <= 0.01 in all cases below (RK4 error ~1e-9, see
# pdav.analysis.linear.floquet.default_steps).
STEPS = 1344

CASES = [
    ("paper", Gains(), None),
    ("soft gains, fast spin", Gains(Lambda=1e6, eta=1e3, gamma=100.0), 3000.0),
    ("paper gains, negative spin", Gains(), -700.0),
    ("stiff gamma", Gains(Lambda=4e6, eta=5e3, gamma=1500.0), 1500.0),
]


def _eq(gains, spin, which):
    return equilibrium(Scenario(gains=gains), which, spin=spin)


@pytest.fixture(scope="module")
def results():
    out = {}
    for name, gains, spin in CASES:
        for which in ("desired", "antipodal"):
            eq = _eq(gains, spin, which)
            out[name, which] = (eq, true_linearization(eq), floquet(eq, steps=STEPS))
    return out


@pytest.mark.parametrize("name", [c[0] for c in CASES])
@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_floquet_agrees_with_body_frame_eigenvalues(results, name, which):
    eq, tl, fl = results[name, which]
    lam = tl.eigenvalues
    scale = np.max(np.abs(lam))
    # multipliers against exp(lambda T), relative
    want = np.exp(lam * fl.period)
    # eig's backward error is eps ||M||: at the saddle ||M|| ~ 1e8, so the small multipliers
    # exp(-gamma T) ~ 1e-2 are known only to ~3e-8 absolute (2e-6 relative), whatever the
    # integrator; the bound adds that floor to the 1e-6 relative agreement
    floor = 10.0 * np.finfo(float).eps * np.linalg.norm(fl.monodromy, 2)
    assert np.all(np.abs(fl.multipliers - want) <= 1e-6 * np.abs(want) + floor)
    # exponents against lambda, relative (|lambda| for nonzero ones, max |lambda| for 0)
    err = np.abs(fl.exponents - lam) / np.maximum(np.abs(lam), scale * (np.abs(lam) == 0.0))
    assert np.max(err) < 1e-6
    # the monodromy is expm(A_body T): the body chart is time-invariant
    assert fl.expm_rel_error < 1e-6
    # jacfwd through RKMK4 against central differences of the same flow map
    assert fl.fd_rel_error < 1e-6


@pytest.mark.parametrize("name", [c[0] for c in CASES])
@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_trivial_multiplier_is_the_symmetry_mode(results, name, which):
    eq, tl, fl = results[name, which]
    k = tl.trivial
    assert k is not None and not tl.admissible[k]
    # exactly 1 for the discrete map too (RKMK4 commutes with R -> Rz(a) R); what is left
    # is the eigen-solver's rounding, eps * max|mu| (up to 1e8 at the saddle)
    assert abs(fl.multipliers[k] - 1.0) < 1e-15 * max(1.0, np.max(np.abs(fl.multipliers))) * 100
    # its direction: a turn about the pointing axis, eta = R_e(0)^T E3 = +-e3
    g = np.concatenate([np.asarray(eq.R).T @ [0.0, 0.0, 1.0], np.zeros(3)])
    assert abs(abs(np.vdot(g, tl.eigenvectors[:, k])) - 1.0) < 1e-12
    assert tl.residual < 1e-13 and not tl.defective


@pytest.mark.parametrize("name", [c[0] for c in CASES])
@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_three_charts_give_one_spectrum(results, name, which):
    """Body chart, co-rotating inertial chart, and the paper's own A(0) corrected by the
    frame rotation K = diag(W S(E3), 0): the same exponents."""
    eq, tl, _ = results[name, which]
    lam = np.sort_complex(tl.eigenvalues)
    scale = np.max(np.abs(lam))
    inert = np.sort_complex(true_linearization(eq, "inertial").eigenvalues)
    assert np.max(np.abs(inert - lam)) < 1e-9 * scale
    fe = frozen_eigen(eq)
    k = np.zeros((6, 6))
    k[:3, :3] = eq.inertial_rate * np.asarray(so3.hat(jnp.array([0.0, 0.0, 1.0])))
    rot = np.sort_complex(np.linalg.eigvals(fe.A - k))
    assert np.max(np.abs(rot - lam)) < 1e-7 * scale
    # and the full SO(3) Jacobian in the paper's chart (xi_dot = R dw), corrected by K
    full = np.asarray(full_A(eq.R, eq.omega, eq.ref_state, eq.gains))
    ad = np.asarray(autodiff_A(eq.R, eq.omega, eq.ref_state, eq.gains))
    # two autodiff Jacobians of one source, whose perturbation enters R along different
    # rounding paths (R exp(S(eta)) against exp(S(xi)) R): equal to a few ulps of max |A|
    np.testing.assert_allclose(full[3:], ad[3:], rtol=0, atol=8 * np.finfo(float).eps * np.max(np.abs(ad)))
    np.testing.assert_allclose(full[:3, 3:], np.asarray(eq.R), atol=1e-15)
    rot_full = np.sort_complex(np.linalg.eigvals(clean(full) - k))
    assert np.max(np.abs(rot_full - lam)) < 1e-7 * scale


def test_true_and_frozen_classification_for_the_paper(results):
    _, tl_d, _ = results["paper", "desired"]
    _, tl_a, _ = results["paper", "antipodal"]
    assert tl_d.classification == "asymptotically stable node"
    assert (tl_d.n_stable, tl_d.n_unstable) == (5, 0)
    assert tl_a.classification == "saddle"
    assert (tl_a.n_stable, tl_a.n_unstable) == (3, 2)
    # the true exponents are real here, the frozen ones complex: different numbers
    assert np.max(np.abs(tl_d.eigenvalues.imag)) < 1e-6
    fe = frozen_eigen(results["paper", "desired"][0])
    assert np.min(np.abs(fe.eigenvalues[[0, 1]].imag)) > 1.0


def test_stable_basis_is_invariant_and_stable(results):
    _, tl, _ = results["paper", "antipodal"]
    b = tl.stable_basis
    assert b.shape == (6, tl.n_stable)
    m, *_ = np.linalg.lstsq(b, tl.A @ b, rcond=None)
    assert np.max(np.abs(tl.A @ b - b @ m)) < 1e-10 * np.max(np.abs(tl.A))
    assert np.all(np.linalg.eigvals(m).real < 0.0)


def test_perturb_and_coordinates_are_inverse():
    rng = np.random.default_rng(3)
    for which in ("desired", "antipodal"):
        eq = equilibrium(paper_scenario(), which, zeta=0.4)
        for frame in ("body", "inertial"):
            x = rng.normal(size=6) * np.array([1e-2] * 3 + [5.0] * 3)
            R, w = perturb(eq, x, frame, t=1.3e-3)
            assert float(so3.orthogonality_error(R)) < 1e-14
            np.testing.assert_allclose(coordinates(eq, R, w, frame, t=1.3e-3), x, atol=1e-13)
    with pytest.raises(ParameterError, match="frame"):
        perturb(eq, np.zeros(6), "sideways")


def _pointing_rate_prediction(eq, tl, x_paper):
    """Slowest-decaying true exponent that x (paper chart at t = 0) excites in q."""
    x_body = np.concatenate([np.asarray(eq.R).T @ x_paper[:3], x_paper[3:]])
    c = np.linalg.solve(tl.eigenvectors, x_body.astype(complex))
    tilt = np.linalg.norm(tl.eigenvectors[:2] * c[None, :], axis=0)  # eta_1, eta_2 content
    excited = tl.admissible & (tilt > 1e-6 * tilt.max())
    return float(np.max(tl.eigenvalues.real[excited]))


def test_nonlinear_flow_decays_at_the_true_rate_not_the_frozen_one():
    """A 1e-7 rad perturbation along Re v1 of the frozen analysis, integrated by RKMK4:
    the pointing error follows the true exponents. At omega_d = 3000 rad/s the frozen
    analysis calls the desired equilibrium unstable; the flow still decays."""
    sc = paper_scenario()
    eqs = [equilibrium(sc, "desired"), equilibrium(sc, "desired", spin=3000.0)]
    fes = [frozen_eigen(e) for e in eqs]
    tls = [true_linearization(e) for e in eqs]
    dirs = np.array([np.real(fe.eigenvectors[:, 0]) for fe in fes])
    rates = nonlinear_rate(eqs, dirs, measurement_window(eqs))
    for rate, eq, fe, tl, d in zip(rates, eqs, fes, tls, dirs, strict=True):
        want = _pointing_rate_prediction(eq, tl, d)
        frozen_rate = fe.eigenvalues[0].real
        assert abs(rate - want) < 0.01 * abs(want), (rate, want)
        assert abs(rate - frozen_rate) > 0.5 * abs(want)
    assert fes[1].eigenvalues[0].real > 0.0 > rates[1]  # frozen: unstable; flow: decays


def test_nonlinear_growth_at_the_saddle_is_the_true_rate():
    sc = paper_scenario()
    eqs = [equilibrium(sc, "antipodal")]
    fe, tl = frozen_eigen(eqs[0]), true_linearization(eqs[0])
    d = np.real(fe.eigenvectors[:, 1])[None, :]  # the frozen unstable mode v2
    rate = nonlinear_rate(eqs, d, measurement_window(eqs))[0]
    want = _pointing_rate_prediction(eqs[0], tl, d[0])
    assert want > 0.0
    assert abs(rate - want) < 0.01 * want
    assert abs(rate - fe.eigenvalues[1].real) > 0.05 * want


def test_floquet_needs_a_spin():
    eq = equilibrium(paper_scenario(), spin=0.0)
    with pytest.raises(ParameterError, match="spin"):
        floquet(eq)


def test_frozen_stable_eigenvector_of_the_saddle_is_not_stable():
    """Sec. fcse builds E^s from the frozen v1, v5: the nonlinear flow started along Re v1
    leaves the saddle at the true unstable rate, not at the frozen Re(lambda_1) < 0 (this is
    why the paper's points from E^s_loc never reached the saddle). v4 = e6 is truly stable."""
    eq = equilibrium(paper_scenario(), "antipodal")
    fe, tl = frozen_eigen(eq), true_linearization(eq)
    v1, v4 = fe.eigenvectors[:, 0], fe.eigenvectors[:, 3]
    assert fe.eigenvalues[0].real < 0.0
    rate = nonlinear_rate([eq], np.real(v1)[None, :], measurement_window([eq]))[0]
    unstable = float(np.max(tl.eigenvalues.real))
    assert abs(rate - unstable) < 0.01 * unstable
    # v4 (no tilt, pure dw_3) has no component along the true unstable modes
    c = np.linalg.solve(tl.eigenvectors, v4)
    assert np.max(np.abs(c[tl.eigenvalues.real > 0.0])) < 1e-12


@pytest.mark.parametrize("name", [c[0] for c in CASES])
def test_true_exponents_follow_the_sliding_variable(results, name):
    """A fourth, analytic route: with a constant reference ds/dt = -gamma s holds exactly
    (s of eq:S, three modes at -gamma), and on s = 0 the tilt obeys eta e_omega =
    -(Lambda + Psi) e_q, which decays at -Lambda/eta at the desired equilibrium (Psi = 0)
    and grows at +(Lambda + 2)/eta at the antipodal one (Psi = 2, e_q flips sign)."""
    gains = dict((c[0], c[1]) for c in CASES)[name]
    lam_g, eta, gam = gains.Lambda, gains.eta, gains.gamma
    expect = {
        "desired": [0.0, -gam, -gam, -gam, -lam_g / eta, -lam_g / eta],
        "antipodal": [0.0, -gam, -gam, -gam, (lam_g + 2.0) / eta, (lam_g + 2.0) / eta],
    }
    for which, want in expect.items():
        lam = results[name, which][1].eigenvalues
        got = np.sort(lam.real)
        np.testing.assert_allclose(got, np.sort(want), rtol=1e-9, atol=1e-9 * max(map(abs, want)))
        assert np.max(np.abs(lam.imag)) < 1e-6


@pytest.mark.parametrize("gains", [Gains(), Gains(Lambda=1e6, eta=1e3, gamma=100.0)])
def test_frozen_instability_threshold_is_sqrt_gamma_lambda_over_eta(gains):
    """Frozen eq:mat at the desired equilibrium in complex form z = xi_1 + i xi_2 gives
    s^2 + (a + gamma - i w) s + (a gamma - w^2 - i w (a + gamma)) with a = Lambda/eta; a root
    s = i y needs y = w and w^2 = a gamma: the frozen analysis calls the desired equilibrium
    unstable for |omega_d| > sqrt(gamma Lambda / eta), the true exponents never do."""
    from pdav.analysis.linear.stability import refine_critical_spin

    sc = Scenario(gains=gains)
    wc = float(np.sqrt(gains.gamma * gains.Lambda / gains.eta))
    assert refine_critical_spin(sc, 0.5 * wc, 2.0 * wc) == pytest.approx(wc, rel=1e-9)
    above = equilibrium(sc, "desired", spin=1.2 * wc)
    assert frozen_eigen(above).classification == "saddle"
    assert true_linearization(above).classification == "asymptotically stable node"
