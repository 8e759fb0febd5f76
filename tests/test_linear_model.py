"""State-space export (issue 15 item 1): poles, input and output matrices, labels."""

from __future__ import annotations

import dataclasses
import json

import control
import numpy as np
import pytest

from pdav.analysis.linear.floquet import match_eigenvalues, perturb, true_linearization
from pdav.analysis.linear.linear_model import broken_loop, linear_model
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.errors import ParameterError
from pdav.io.scenario import paper_scenario
from pdav.model.control import errors
from pdav.model.equilibria import equilibrium
from pdav.model.params import Gains

# (Lambda, eta, gamma, omega_d): the paper's, soft.toml of docs/linearization.md, a stiff
# set with a negative spin, a slow set at a low spin
GAIN_SETS = [
    (25e6, 12e3, 500.0, 1000.0),
    (1e6, 1e3, 100.0, 1000.0),
    (4e6, 2e3, 300.0, -1500.0),
    (1e5, 50.0, 20.0, 400.0),
]


def _scenario(lam, eta, gam):
    return dataclasses.replace(paper_scenario(), gains=Gains(Lambda=lam, eta=eta, gamma=gam))


def _close(got, want, rel):
    """Each ``got`` (matched to ``want``) within ``rel`` of ``|want|``; a zero of ``want``
    within ``rel`` of the largest ``|want|`` (its own size is no scale)."""
    got = match_eigenvalues(np.asarray(want, dtype=complex), got)
    scale = np.where(np.abs(want) > 0, np.abs(want), np.max(np.abs(want)))
    return np.max(np.abs(got - want) / scale)


@pytest.mark.parametrize("which", ["desired", "antipodal"])
@pytest.mark.parametrize("gains", GAIN_SETS)
def test_frozen_poles_are_the_frozen_eigenvalues(which, gains):
    lam, eta, gam, spin = gains
    sc = _scenario(lam, eta, gam)
    poles = control.poles(linear_model(sc, which, "frozen", spin=spin).to_control())
    ref = frozen_eigen(equilibrium(sc, which, spin=spin)).eigenvalues
    # both from LAPACK on the same matrix (eq:mat, cleaned): only the state-space
    # round trip can differ, far below the acceptance 1e-6
    assert _close(poles, ref, 1e-6) < 1e-6


@pytest.mark.parametrize("which", ["desired", "antipodal"])
@pytest.mark.parametrize("gains", GAIN_SETS)
def test_body_poles_are_the_true_exponents(which, gains):
    lam, eta, gam, spin = gains
    sc = _scenario(lam, eta, gam)
    poles = control.poles(linear_model(sc, which, "body", spin=spin).to_control())
    tilt = -lam / eta if which == "desired" else (lam + 2.0) / eta  # docs/design.md item 6
    want = np.array([tilt, tilt, -gam, -gam, -gam, 0.0], dtype=complex)
    # closed form against LAPACK on the autodiff matrix; a double root loses at most
    # half the digits (sqrt(eps) ~ 1e-8), inside the 1e-6
    assert _close(poles, want, 1e-6) < 1e-6


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_body_matrix_is_floquets_true_linearization(which):
    sc = paper_scenario()
    eq = equilibrium(sc, which)
    lm = linear_model(sc, which, "body")
    ref = true_linearization(eq, "body").A
    # plant + controller (two autodiffs) against eq:cld (one): rounding only
    assert np.max(np.abs(lm.A - ref)) <= 1e-14 * np.max(np.abs(ref))
    loop = broken_loop(eq, sc)
    assert np.max(np.abs(loop.A_p + loop.B_p @ loop.K - ref)) <= 1e-14 * np.max(np.abs(ref))
    assert np.array_equal(np.array(json.loads(json.dumps(loop.to_dict()))["K"]), loop.K)


@pytest.mark.parametrize("frame", ["frozen", "body"])
def test_input_matrix_is_inverse_inertia(frame):
    sc = paper_scenario()
    lm = linear_model(sc, "desired", frame)
    j_inv = np.linalg.inv(sc.plant.J)  # independent of the autodiff of omega_dot
    assert np.allclose(lm.B[3:], j_inv, rtol=1e-13, atol=0.0)
    assert np.all(lm.B[:3] == 0.0)
    assert np.all(lm.D == 0.0)


@pytest.mark.parametrize("which", ["desired", "antipodal"])
def test_body_output_matrix_by_central_differences(which):
    """``C`` against central differences of the nonlinear errors through floquet.perturb."""
    sc = paper_scenario()
    eq = equilibrium(sc, which)
    lm = linear_model(sc, which, "body")
    h = 1e-6
    cols = []
    for i in range(6):
        e = np.zeros(6)
        e[i] = h
        ys = []
        for s in (1.0, -1.0):
            R, w = perturb(eq, s * e, "body")
            err = errors(R, w, eq.ref_state, eq.gains)
            ys.append(np.array([err.e_q[0], err.e_q[1], err.e_omega[2]]))
        cols.append((ys[0] - ys[1]) / (2 * h))
    # truncation O(h^2) ~ 1e-12, rounding ~ 1e-16 * spin / h ~ 1e-7 on the rate rows
    assert np.allclose(lm.C, np.array(cols).T, rtol=0.0, atol=1e-6)


def test_labels_units_and_dict():
    lm = linear_model(paper_scenario(), "antipodal", "body")
    sys = lm.to_control()
    assert sys.state_labels == ["eta1", "eta2", "eta3", "dw1", "dw2", "dw3"]
    assert sys.input_labels == ["d1", "d2", "d3"]
    assert sys.output_labels == ["e_q1", "e_q2", "e_omega3"]
    d = json.loads(json.dumps(lm.to_dict()))
    assert np.array_equal(np.array(d["A"]), lm.A)
    assert d["state_units"][:3] == ["rad"] * 3 and d["input_units"] == ["N m"] * 3
    assert len(d["poles"]) == 6
    with pytest.raises(dataclasses.FrozenInstanceError):
        lm.frame = "frozen"


def test_bad_arguments():
    sc = paper_scenario()
    with pytest.raises(ParameterError, match="equilibrium"):
        linear_model(sc, "sideways")
    with pytest.raises(ParameterError, match="frame"):
        linear_model(sc, "desired", "inertial-ish")
    with pytest.raises(ParameterError, match="spin"):
        linear_model(sc, spin=0.0)
    other = dataclasses.replace(sc.plant, inertia=((4e-5, 0, 0), (0, 8e-5, 0), (0, 0, 6e-5)))
    mism = dataclasses.replace(sc, controller_model=other)
    with pytest.raises(ParameterError, match="frame='body'"):
        linear_model(mism, "desired", "frozen")
    # the body frame linearizes the actual loop: e3 stays principal, so the equilibrium
    # holds, but the poles are no longer the eq:cld ones
    poles = linear_model(mism, "desired", "body").poles()
    exact = linear_model(sc, "desired", "body").poles()
    assert np.max(np.abs(match_eigenvalues(exact, poles) - exact)) > 1.0
