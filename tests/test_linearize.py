"""eq:mat against the paper's printed eigen-structure and against autodiff of eq:cld."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from pdav import so3
from pdav.analysis.linear.linearize import autodiff_A, clean, frozen_eigen, jacobian_check, paper_A
from pdav.errors import ParameterError
from pdav.io.scenario import paper_scenario
from pdav.model.arrays import GainArrays
from pdav.model.control import commanded_omega_dot, errors
from pdav.model.equilibria import equilibrium
from pdav.model.reference import ReferenceState

# Sec. des and Sec. anti, as printed: (value in units of 1e3 /s, decimals printed)
PRINTED = {
    "desired": {
        "eigenvalues": [
            (-0.0141 + 1.0055j, 4),
            (-2.5693 + 0.0055j, 4),
            (0.0, 4),
            (-0.5, 1),
        ],
        "vectors": [
            [0.0007j, 0.0007, 0, -0.7071, 0.7071j, 0],
            [-0.0003j, 0.0003, 0, 0.7071j, -0.7071, 0],
            [0, 0, 1, 0, 0, 0],
            [0, 0, 0, 0, 0, 1],
        ],
        "classification": "asymptotically stable focus",
    },
    "antipodal": {
        "eigenvalues": [
            (-0.7836 + 0.7513j, 4),
            (2.3670 + 0.2487j, 4),
            (0.0, 4),
            (-0.5, 1),
        ],
        "vectors": [
            [-0.0005 + 0.0005j, 0.0005 + 0.0005j, 0, -0.7071j, 0.7071, 0],
            [0.0003, -0.0003j, 0, 0.7071, 0.7071j, 0],
            [0, 0, 1, 0, 0, 0],
            [0, 0, 0, 0, 0, 1],
        ],
        "classification": "saddle",
    },
}


def _same_digits(x: float, printed: float, decimals: int) -> bool:
    return abs(round(float(x), decimals) - printed) < 0.5 * 10.0**-decimals * 1e-6


@pytest.fixture(scope="module")
def frozen():
    sc = paper_scenario()
    return {w: frozen_eigen(equilibrium(sc, w)) for w in ("desired", "antipodal")}


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_printed_eigenvalues_every_digit(frozen, which):
    es = frozen[which]
    lam = es.eigenvalues / 1e3
    for k, (p, dec) in enumerate(PRINTED[which]["eigenvalues"]):
        p = complex(p)
        assert _same_digits(lam[k].real, p.real, dec), (k, lam[k], p)
        assert _same_digits(lam[k].imag, p.imag, dec), (k, lam[k], p)
    # lambda_5, lambda_6 are the conjugates of lambda_1, lambda_2 (exactly, by construction
    # of a real matrix's spectrum)
    assert lam[4] == np.conj(lam[0]) and lam[5] == np.conj(lam[1])


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_printed_eigenvectors_every_digit(frozen, which):
    es = frozen[which]
    for k, printed in enumerate(PRINTED[which]["vectors"]):
        v = es.eigenvectors[:, k]
        assert abs(np.linalg.norm(v) - 1.0) < 1e-14
        for i, p in enumerate(printed):
            p = complex(p)
            assert _same_digits(v[i].real, p.real, 4), (which, k, i, v[i], p)
            assert _same_digits(v[i].imag, p.imag, 4), (which, k, i, v[i], p)
    np.testing.assert_array_equal(es.eigenvectors[:, 4], np.conj(es.eigenvectors[:, 0]))
    np.testing.assert_array_equal(es.eigenvectors[:, 5], np.conj(es.eigenvectors[:, 1]))
    # they are eigenvectors of the (cleaned) A to rounding
    assert es.residual < 1e-14


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_constraint_null_space_and_classification(frozen, which):
    es = frozen[which]
    # eq:null; q = R e3 itself carries the 1.2e-16 of exp(pi S(e1)) at the antipodal one
    np.testing.assert_allclose(es.null_space, np.eye(6)[:, [0, 1, 3, 4, 5]], rtol=0, atol=2e-16)
    assert np.max(np.abs(es.constraint @ es.null_space)) < 1e-30
    # the paper's argument: v3 = e3 is not in N(C), every other mode is
    np.testing.assert_array_equal(es.admissible, [True, True, False, True, True, True])
    assert es.classification == PRINTED[which]["classification"]
    if which == "desired":
        assert (es.n_stable, es.n_unstable, es.n_center) == (5, 0, 0)
    else:
        assert (es.n_stable, es.n_unstable, es.n_center) == (3, 2, 0)


def test_antipodal_stable_basis_is_re_im_v1_and_v4(frozen):
    es = frozen["antipodal"]
    assert es.stable_modes == (0, 3)
    b = es.stable_basis
    v1, v4 = es.eigenvectors[:, 0], es.eigenvectors[:, 3]
    np.testing.assert_array_equal(b, np.column_stack([v1.real, v1.imag, v4.real]))
    # an invariant subspace of A inside the constraint, with exactly the stable spectrum
    assert np.allclose(es.constraint @ b, 0.0)
    m, *_ = np.linalg.lstsq(b, es.A @ b, rcond=None)
    assert np.max(np.abs(es.A @ b - b @ m)) < 1e-12 * np.max(np.abs(es.A))
    expect = np.sort_complex(es.eigenvalues[[0, 3, 4]])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(m)), expect, rtol=1e-12)


def test_rounding_in_antipodal_A_defeats_plain_lapack_but_not_frozen_eigen(frozen):
    eq = equilibrium(paper_scenario(), "antipodal")
    raw = np.asarray(paper_A(eq.R, eq.omega, eq.ref_state, eq.gains))
    tiny = (raw != 0.0) & (np.abs(raw) < 1e-12 * np.abs(raw).max())
    assert tiny.any()  # sin(pi) residues exist ...
    assert not (clean(raw) != 0.0)[tiny].any()  # ... and are removed
    # the eigenvalues do not care: clean and raw agree to rounding
    lam_raw = np.sort_complex(np.linalg.eigvals(raw))
    np.testing.assert_allclose(lam_raw, np.sort_complex(frozen["antipodal"].eigenvalues), atol=1e-9)
    # frozen_eigen's vectors are eigenvectors of the raw A too
    es = frozen["antipodal"]
    res = np.abs(raw @ es.eigenvectors - es.eigenvectors * es.eigenvalues)
    assert res.max() < 1e-12 * np.abs(raw).max()


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_zeta_family_has_the_same_spectrum(frozen, which):
    es = frozen_eigen(equilibrium(paper_scenario(), which, zeta=0.7))
    np.testing.assert_allclose(es.eigenvalues, frozen[which].eigenvalues, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_autodiff_matches_printed_A_at_equilibria(which):
    eq = equilibrium(paper_scenario(), which)
    jc = jacobian_check(eq.R, eq.omega, eq.ref_state, eq.gains)
    assert jc.max_rel_error < 1e-14


def _random_state(rng):
    R = so3.expm_so3(jnp.asarray(rng.normal(size=3) * 2.0))
    Rd = so3.expm_so3(jnp.asarray(rng.normal(size=3) * 2.0))
    qd = Rd[:, 2]
    ref = ReferenceState(
        R_d=Rd,
        q_d=qd,
        q_d_dot=so3.cross(jnp.asarray(rng.normal(size=3)), qd),
        omega_d=jnp.asarray(rng.normal(size=3) * 300.0),
        omega_d_dot=jnp.asarray(rng.normal(size=3) * 50.0),
    )
    w = jnp.asarray(rng.normal(size=3) * 500.0)
    g = GainArrays(
        jnp.asarray(10 ** rng.uniform(4, 8)),
        jnp.asarray(10 ** rng.uniform(2, 4)),
        jnp.asarray(10 ** rng.uniform(1, 3)),
    )
    return R, w, ref, g


def test_autodiff_matches_printed_A_off_equilibrium():
    """Random attitudes, rates, references (any R_d, omega_d, nonzero q_d_dot and
    omega_d_dot) and gains: eq:mat is the exact Jacobian, block by block."""
    rng = np.random.default_rng(20261213)
    blocks = [(slice(0, 3), slice(0, 3)), (slice(0, 3), slice(3, 6)),
              (slice(3, 6), slice(0, 3)), (slice(3, 6), slice(3, 6))]  # fmt: skip
    for _ in range(8):
        R, w, ref, g = _random_state(rng)
        jc = jacobian_check(R, w, ref, g)
        assert jc.max_rel_error < 1e-14, jc
        ap, ad = np.asarray(paper_A(R, w, ref, g)), np.asarray(autodiff_A(R, w, ref, g))
        for rows, cols in blocks:
            scale = np.abs(ad[rows, cols]).max()
            assert np.abs(ap[rows, cols] - ad[rows, cols]).max() <= 1e-13 * scale


def test_xi_row_keeps_the_tangency_constraint():
    """eq:Ddelqint_3 keeps q . xi = 0: d/dt (q . xi) = q_dot . xi + q . xi_dot = 0."""
    rng = np.random.default_rng(7)
    R, w, ref, g = _random_state(rng)
    A = np.asarray(autodiff_A(R, w, ref, g))
    q = np.asarray(R[:, 2])
    q_dot = np.asarray(R @ so3.hat(w) @ jnp.array([0.0, 0.0, 1.0]))
    xi = np.cross(q, rng.normal(size=3))
    x = np.concatenate([xi, rng.normal(size=3)])
    assert abs(q_dot @ xi + q @ (A[:3] @ x)) < 1e-12 * np.linalg.norm(A[:3] @ x)


def test_bad_equilibrium_name_is_a_parameter_error():
    with pytest.raises(ParameterError, match="desired"):
        equilibrium(paper_scenario(), "upside-down")
    with pytest.raises(ParameterError, match="spin"):
        equilibrium(paper_scenario(), spin=float("nan"))


def test_equilibria_are_relative_equilibria_of_eq_cld():
    sc = paper_scenario()
    for which, sign in (("desired", 1.0), ("antipodal", -1.0)):
        eq = equilibrium(sc, which, zeta=0.3)
        err = errors(eq.R, eq.omega, eq.ref_state, eq.gains)
        assert np.max(np.abs(np.asarray(err.e_q))) < 1e-12
        assert np.max(np.abs(np.asarray(err.e_omega))) < 1e-12
        np.testing.assert_allclose(np.asarray(eq.q), [0.0, 0.0, sign], atol=1e-15)
        assert eq.inertial_rate == pytest.approx(1000.0, rel=1e-14)
        wdot = commanded_omega_dot(err, eq.gains)
        assert np.max(np.abs(np.asarray(wdot))) < 1e-9
