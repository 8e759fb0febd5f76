"""What ``pdav linearize`` computes at one equilibrium, as one result object.

:func:`linearize_report` evaluates the paper's frozen eq:mat
(:func:`pdav.analysis.linear.linearize.frozen_eigen`),
checks it against automatic differentiation, and computes the true exponents of the spinning
equilibrium two ways (time-invariant linearization in body coordinates and Floquet
multipliers over one spin period, :mod:`pdav.analysis.linear.floquet`). ``to_dict()`` is exactly
the ``--json`` object of ``pdav linearize``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pdav.model.params import Scenario

__all__ = ["LinearizeReport", "linearize_report", "multiplier_error", "MULTIPLIER_GUARD", "EQUILIBRIA"]

#: the equilibria of eq:cle pdav analyses
EQUILIBRIA = ("desired", "antipodal")

#: Multipliers below this fraction of the largest are compared on this scale, not their own.
MULTIPLIER_GUARD = math.sqrt(np.finfo(float).eps)


def _pairs(z) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in np.ravel(z)]


def multiplier_error(multipliers, exponents_t) -> float:
    """``max_k |mu_k - exp(lambda_k T)| / max(|exp(lambda_k T)|, g)``, ``g`` the guard.

    A relative error per mode, with the guard ``g = MULTIPLIER_GUARD * max_k |exp(lambda_k
    T)|``: a multiplier far below the largest one (``exp(lambda T)`` underflows at low
    spins, where ``T = 2 pi / omega_d`` is long, and the monodromy resolves it only to
    rounding) is compared on that scale instead of being divided by its own (zero) size.
    Computed in logarithms shifted by the largest ``Re(lambda T)``, so that neither side
    underflows nor overflows: no RuntimeWarning and no ``inf``.
    """
    lam_t = np.asarray(exponents_t, dtype=complex)
    mu = np.asarray(multipliers, dtype=complex)
    shift = float(np.max(lam_t.real))
    with np.errstate(all="ignore"):  # log(0) = -inf and exp(-inf) = 0 are intended here
        ref = np.exp(lam_t - shift)  # the largest has modulus 1
        got = np.exp(np.log(mu) - shift)
        err = float(np.max(np.abs(got - ref) / np.maximum(np.abs(ref), MULTIPLIER_GUARD)))
    return err if math.isfinite(err) else math.nan


@dataclass(frozen=True)
class LinearizeReport:
    """Frozen (paper) against true eigen-structure of one equilibrium (rates in 1/s).

    ``frozen``: :class:`pdav.analysis.linear.linearize.EigenStructure` of eq:mat at ``t = 0``;
    ``body`` / ``inertial``: :class:`pdav.analysis.linear.floquet.TrueLinearization`; ``floquet``:
    :class:`pdav.analysis.linear.floquet.Floquet` (``None`` when not asked for: its ``to_dict()``
    values are then ``None`` with a note); ``jacobian``: the printed A against autodiff;
    ``closed_form``: the true exponents in closed form
    (:func:`pdav.analysis.linear.floquet.closed_form_exponents`), a check on ``body``.
    """

    which: str
    equilibrium: Any  # pdav.model.equilibria.Equilibrium
    frozen: Any
    body: Any
    inertial: Any
    floquet: Any
    jacobian: Any
    multiplier_vs_body_rel_error: float
    #: ``frame -> LinearModel`` (:func:`pdav.analysis.linear.linear_model.linear_model`): x_dot = A x + B d,
    #: y = C x + D d in the frozen and the body chart
    state_space: Any = None
    closed_form: Any = None  # np.ndarray of the closed-form exponents, paper order

    @property
    def spin(self) -> float:
        return self.equilibrium.spin

    @property
    def classification(self) -> str:
        """The true classification (from the body-frame linearization)."""
        return self.body.classification

    def to_dict(self) -> dict[str, Any]:
        eq, fe, body, jc = self.equilibrium, self.frozen, self.body, self.jacobian
        return {
            "equilibrium": {
                "which": self.which,
                "omega_d": eq.spin,
                "q": np.asarray(eq.q),
                "omega": np.asarray(eq.omega),
                "R": np.asarray(eq.R),
                "period": eq.period,
                "gains": {
                    "Lambda": float(eq.gains.Lambda),
                    "eta": float(eq.gains.eta),
                    "gamma": float(eq.gains.gamma),
                },
            },
            "frozen": {
                "label": "paper (eq:mat frozen at t = 0)",
                "eigenvalues": _pairs(fe.eigenvalues),
                "eigenvectors": [_pairs(fe.eigenvectors[:, k]) for k in range(6)],
                "admissible": fe.admissible.tolist(),
                "classification": fe.classification,
                "n_stable": fe.n_stable,
                "n_unstable": fe.n_unstable,
                "residual": fe.residual,
            },
            "floquet": self._floquet_dict(),
            **({} if self.closed_form is None else {"closed_form": self._closed_form_dict()}),
            "body": {
                "eigenvalues": _pairs(body.eigenvalues),
                "eigenvectors": [_pairs(body.eigenvectors[:, k]) for k in range(6)],
                "admissible": body.admissible.tolist(),
                "trivial_mode": body.trivial,
                "classification": body.classification,
                "n_stable": body.n_stable,
                "n_unstable": body.n_unstable,
            },
            "inertial": {"eigenvalues": _pairs(self.inertial.eigenvalues)},
            "jacobian_check": {"max_abs_error": jc.max_abs_error, "max_rel_error": jc.max_rel_error},
            "classification": body.classification,
            **(
                {}
                if self.state_space is None
                else {
                    "state_space": {
                        f: {k: v for k, v in m.to_dict().items() if k in _SS_KEYS}
                        for f, m in self.state_space.items()
                    }
                }
            ),
        }

    def _floquet_dict(self) -> dict[str, Any]:
        fl = self.floquet
        if fl is None:
            keys = ("steps", "multipliers", "exponents", "fd_rel_error", "expm_rel_error")
            return {
                **dict.fromkeys(keys),
                "multiplier_vs_body_rel_error": None,
                "computed": False,
                "note": "not computed: pass --floquet for the monodromy of the nonlinear flow",
            }
        return {
            "steps": fl.steps,
            "multipliers": _pairs(fl.multipliers),
            "exponents": _pairs(fl.exponents),
            "fd_rel_error": fl.fd_rel_error,
            "expm_rel_error": fl.expm_rel_error,
            "multiplier_vs_body_rel_error": self.multiplier_vs_body_rel_error,
            "computed": True,
        }

    @property
    def closed_form_error(self) -> float:
        """``max |lambda_body - lambda_closed|`` (1/s), both sorted."""
        got = np.sort_complex(np.asarray(self.body.eigenvalues, dtype=complex))
        return float(np.max(np.abs(got - np.sort_complex(np.asarray(self.closed_form, dtype=complex)))))

    def _closed_form_dict(self) -> dict[str, Any]:
        err = self.closed_form_error
        return {
            "label": "0, -gamma (x3), -Lambda/eta (x2) desired; +(Lambda + 2)/eta (x2) antipodal",
            "eigenvalues": _pairs(self.closed_form),
            "body_max_abs_error": err,
            "body_max_rel_error": err / max(float(np.max(np.abs(self.closed_form))), 1.0),
        }


_SS_KEYS = ("A", "B", "C", "D", "states", "inputs", "outputs", "state_units", "input_units", "output_units")


def linearize_report(
    scenario: Scenario, which: str, spin: float | None = None, with_floquet: bool = True
) -> LinearizeReport:
    """Frozen and true eigen-structure of the equilibrium ``which`` (``spin`` overrides omega_d).

    ``with_floquet=False`` skips the monodromy (a JAX compilation through the integrator,
    seconds per process); the true exponents are still checked against their closed form.
    """
    from pdav.analysis.linear.floquet import closed_form_exponents, floquet, true_linearization
    from pdav.analysis.linear.linear_model import linear_model
    from pdav.analysis.linear.linearize import frozen_eigen, jacobian_check
    from pdav.model.equilibria import equilibrium

    eq = equilibrium(scenario, which, spin=spin)
    fe = frozen_eigen(eq)
    body = true_linearization(eq, "body")
    inertial = true_linearization(eq, "inertial")
    jc = jacobian_check(eq.R, eq.omega, eq.ref_state, eq.gains)
    fl, mult_err = None, math.nan
    if with_floquet:
        with np.errstate(all="ignore"):  # a long period over- or underflows exp(lambda T) inside
            fl = floquet(eq)
        mult_err = multiplier_error(fl.multipliers, body.eigenvalues * eq.period)
    return LinearizeReport(
        which=which,
        equilibrium=eq,
        frozen=fe,
        body=body,
        inertial=inertial,
        floquet=fl,
        jacobian=jc,
        multiplier_vs_body_rel_error=mult_err,
        state_space={f: linear_model(scenario, which, f, spin=spin) for f in ("frozen", "body")},
        closed_form=closed_form_exponents(eq),
    )
