"""The multi-loop disk margin: ``mu`` of ``S - I/2`` by its D-scaled upper bound, checked by a
brute-force scan (semantics: :mod:`pdav.analysis.robustness.margins`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np
import scipy.optimize

from pdav.analysis.robustness.loop_model import LoopModel

__all__ = ["mu_upper", "mu_brute_force", "DiskMargin", "disk_margin"]


# --------------------------------------------------------------------------------------
# Multi-loop disk margin
# --------------------------------------------------------------------------------------


#: the largest |log D_i| of the scaling search (a factor e^40 = 2.4e17 between channels)
LOG_SCALE_LIMIT = 40.0


def mu_upper(m: np.ndarray, start: np.ndarray | None = None) -> tuple[float, np.ndarray]:
    """``min_D sigma_max(D m D^-1)`` over positive diagonal ``D`` (``D_1 = 1``).

    The standard upper bound of the structured singular value for scalar complex blocks;
    it equals ``mu`` when there are at most three blocks (Doyle 1982). The minimisation is
    convex in ``log D``: Nelder-Mead over the ``n - 1`` free log-scalings from ``start``
    (the previous frequency's, along a grid). Returns the bound and the log-scalings.
    """
    n = m.shape[0]
    x0 = np.zeros(n - 1) if start is None else np.asarray(start, dtype=float)

    def f(p):
        # the scalings stay within e^+-40: where a channel barely couples, the optimum runs off
        # towards an infinite scaling and exp() would overflow into inf * 0 = NaN (seen with
        # the paper scenario's 1 cm arm)
        d = np.exp(np.concatenate([[0.0], np.clip(p, -LOG_SCALE_LIMIT, LOG_SCALE_LIMIT)]))
        scaled = d[:, None] * m / d[None, :]
        if not np.isfinite(scaled).all():
            return np.inf
        # the 2-norm as norm(., 2) computes it (the largest singular value from the same
        # LAPACK call, so the same number) without its axis handling: ~60 000 calls a margin
        return float(np.linalg.svd(scaled, compute_uv=False)[0])

    bounds = [(-LOG_SCALE_LIMIT, LOG_SCALE_LIMIT)] * (n - 1)
    start_at = np.clip(x0, -LOG_SCALE_LIMIT, LOG_SCALE_LIMIT)
    r = scipy.optimize.minimize(f, start_at, method="Nelder-Mead", bounds=bounds,
                                options={"xatol": 1e-9, "fatol": 1e-13, "maxiter": 4000})  # fmt: skip
    return float(r.fun), np.asarray(r.x)


def mu_brute_force(m: np.ndarray, n_phase: int = 90) -> tuple[float, np.ndarray]:
    """``max rho(m U)`` over diagonal unitary ``U`` (``U_1 = 1``): a grid of ``n_phase``
    phases per free entry, then a local refinement. ``mu = max_U rho(m U)`` exactly for
    complex blocks, so this is a lower bound that converges to ``mu``; returns it and the
    maximising ``U`` (diagonal entries)."""
    n = m.shape[0]
    th = np.linspace(0.0, 2.0 * np.pi, n_phase, endpoint=False)
    grids = np.meshgrid(*([th] * (n - 1)), indexing="ij")
    phases = np.stack([g.ravel() for g in grids], axis=1)
    u = np.concatenate([np.ones((phases.shape[0], 1)), np.exp(1j * phases)], axis=1)
    rho = np.max(np.abs(np.linalg.eigvals(m[None] * u[:, None, :])), axis=1)
    best = phases[int(np.argmax(rho))]

    def neg(p):
        uu = np.concatenate([[1.0], np.exp(1j * p)])
        return -float(np.max(np.abs(np.linalg.eigvals(m * uu[None, :]))))

    r = scipy.optimize.minimize(neg, best, method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-15})
    return -float(r.fun), np.concatenate([[1.0], np.exp(1j * r.x)])


@dataclass(frozen=True)
class DiskMargin:
    """Multi-loop disk margin (skew 0) at the plant input.

    ``alpha``: the largest radius such that every diagonal ``Delta`` with ``|delta_i| <
    alpha`` in ``u_i -> (1 + delta_i/2)/(1 - delta_i/2) u_i`` keeps the loop stable;
    ``frequency`` (rad/s) where ``mu`` peaks; ``gain_lower``/``gain_upper`` the simultaneous
    gain factors and ``phase`` (deg) the simultaneous phase it guarantees;
    ``alpha_brute_force`` from :func:`mu_brute_force` at the peak, ``alpha_unstructured``
    ``1 / max sigma_max(S - I/2)`` (a lower bound on ``alpha``); ``worst_delta`` the
    destabilizing ``delta_i`` (complex, ``|delta_i| = alpha`` to 1e-6) at
    ``check_frequency`` (rad/s): the lowest grid frequency where ``mu`` is within 1e-6 of
    its peak (a flat ``mu``, as PDAV's, is attained by a nearly static perturbation there,
    which a simulation realizes without a slow all-pass).
    """

    alpha: float
    frequency: float
    check_frequency: float
    gain_lower: float
    gain_upper: float
    phase: float
    alpha_brute_force: float
    alpha_unstructured: float
    worst_delta: np.ndarray
    omega: np.ndarray = field(repr=False)
    alpha_of_omega: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        keys = ("alpha", "frequency", "check_frequency", "gain_lower", "gain_upper", "phase",
                "alpha_brute_force", "alpha_unstructured")  # fmt: skip
        d: dict[str, float | list[list[float]]] = {k: float(getattr(self, k)) for k in keys}
        d["gain_db"] = 20.0 * math.log10(self.gain_upper)
        d["worst_delta"] = [[float(z.real), float(z.imag)] for z in self.worst_delta]
        return d


def _balanced_sensitivity(lm: LoopModel, w: np.ndarray) -> np.ndarray:
    """``S(jw) - I/2`` (n, 3, 3), ``S = (I + L)^-1``, from the state-space matrices."""
    a, b, c = lm.A_p, lm.B_p, -lm.K
    eye = np.eye(a.shape[0])
    out = np.empty((w.size, 3, 3), dtype=complex)
    for k, wk in enumerate(w):
        lw = c @ np.linalg.solve(1j * wk * eye - a, b)
        out[k] = np.linalg.inv(np.eye(3) + lw) - 0.5 * np.eye(3)
    return out


def disk_margin(lm: LoopModel, omega: np.ndarray) -> DiskMargin:
    """:class:`DiskMargin` over the grid ``omega`` (rad/s), the peak refined by Brent."""
    m = _balanced_sensitivity(lm, omega)
    mu, scal = np.empty(omega.size), np.empty((omega.size, 2))
    start = None
    for j, mj in enumerate(m):
        mu[j], start = mu_upper(mj, start)
        scal[j] = start
    k = int(np.argmax(mu))
    lo, hi = omega[max(k - 1, 0)], omega[min(k + 1, omega.size - 1)]
    r = scipy.optimize.minimize_scalar(
        lambda lw: -mu_upper(_balanced_sensitivity(lm, np.array([math.exp(lw)]))[0], scal[k])[0],
        bounds=(math.log(lo), math.log(hi)), method="bounded", options={"xatol": 1e-6},
    )  # fmt: skip
    w_star, mu_star = (math.exp(r.x), -float(r.fun)) if -r.fun > mu[k] else (float(omega[k]), float(mu[k]))
    rho, _ = mu_brute_force(_balanced_sensitivity(lm, np.array([w_star]))[0])
    j_check = int(np.argmax(mu >= (1.0 - 1e-6) * mu_star))
    w_check = float(omega[j_check])
    m_check = _balanced_sensitivity(lm, np.array([w_check]))[0]
    _, u = mu_brute_force(m_check)
    lam = np.linalg.eigvals(m_check * u[None, :])
    lam1 = lam[int(np.argmax(np.abs(lam)))]
    alpha = 1.0 / mu_star
    g_lo, g_hi = (1.0 - alpha / 2.0) / (1.0 + alpha / 2.0), (1.0 + alpha / 2.0) / (1.0 - alpha / 2.0)
    sigma = np.max(np.linalg.svd(m, compute_uv=False)[:, 0])
    return DiskMargin(
        alpha=alpha, frequency=w_star, check_frequency=w_check, gain_lower=g_lo, gain_upper=g_hi,
        phase=math.degrees(math.acos((1.0 + g_lo * g_hi) / (g_lo + g_hi))),
        alpha_brute_force=1.0 / rho, alpha_unstructured=1.0 / float(sigma),
        worst_delta=u / lam1, omega=np.asarray(omega), alpha_of_omega=1.0 / mu,
    )  # fmt: skip
