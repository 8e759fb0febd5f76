"""Stability margins of the PDAV loop broken at the plant input (issue 15 item 3).

The loop (docs/linear_models.md, Sec. 3). At the desired equilibrium, in the co-rotating
body chart of :func:`pdav.analysis.linear.linear_model.broken_loop`, the plant eq:eom with the
torque as its input is ``x_dot = A_p x + B_p u`` and the control law eq:u, which has no
state of its own, is the static state feedback ``u = K x``; both come from ``jax.jacfwd``
of pdav's plant and control law. Broken at the plant input the loop transfer is

    ``L(s) = -K (s I - A_p)^-1 B_p``   (3x3, torque in -> torque out, N m / N m)

in python-control's negative-feedback convention (``I + L`` singular <=> a closed-loop
pole). The state ``eta_3`` (a turn about the pointing axis) is removed first: its columns
in ``A_p`` and ``K`` vanish by the symmetry ``R -> Rz(a) R`` (the loop neither sees nor
acts on it), so it carries the closed loop's zero exponent at every gain; the margins are
those of the remaining five states, whose closed-loop poles are ``-Lambda/eta`` x2 and
``-gamma`` x3.

- Per channel ``i`` (loop ``i`` broken, the others closed): gain and phase margins by
  ``control.stability_margins``, the exact range of a real gain on ``u_i`` that keeps the
  five poles in the left half plane (root-finding on the eigenvalues, an independent
  check), the delay margin ``PM / w_c``, and the SISO disk margin ``control.disk_margins``.
- Multi-loop disk margin (skew 0, simultaneous independent perturbations of all three
  channels): ``alpha = 1 / max_w mu(S(jw) - I/2)``, ``S = (I + L)^-1``. python-control's
  ``disk_margins`` needs slycot (not a dependency) for MIMO loops, so ``mu`` is computed
  here once: its D-scaled upper bound ``min_D sigma_max(D M D^-1)``, which equals ``mu``
  for three complex scalar blocks; checked against a brute-force scan, ``mu = max_U rho(M
  U)`` over diagonal unitary ``U``, and against the unstructured bound ``sigma_max``.
- Every margin is confirmed by a nonlinear simulation of pdav's plant and control law
  (:func:`check_margins`): the torque deviation ``u - u_eq`` passes through a perturbation
  ``F(s)`` (a real gain, a first-order all-pass for phase, the worst-case disk
  perturbation) set just inside and just outside the margin, and the distance from the
  equilibrium converges or diverges at the rate the linear model predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial
from typing import Any, NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

from pdav.analysis.linear.linear_model import broken_loop
from pdav.errors import ParameterError
from pdav.integrate.lie_rk import rkmk4_step
from pdav.model import plant as plant_mod
from pdav.model.arrays import plant_arrays
from pdav.model.control import control_torque
from pdav.model.equilibria import Equilibrium, equilibrium
from pdav.model.params import Scenario

__all__ = [
    "CHANNELS",
    "LoopModel",
    "loop_model",
    "ChannelMargin",
    "DiskMargin",
    "Perturbation",
    "MarginCheck",
    "Margins",
    "channel_margins",
    "disk_margin",
    "mu_upper",
    "mu_brute_force",
    "perturbed_rate",
    "perturbed_flow",
    "perturbed_flows",
    "check_margins",
    "margins",
]

CHANNELS = ("u1", "u2", "u3")
#: The five states the loop sees (``eta_3`` removed, see the module docstring).
REDUCED_STATES = ("eta1", "eta2", "dw1", "dw2", "dw3")
_KEEP = (0, 1, 3, 4, 5)


# --------------------------------------------------------------------------------------
# The loop model
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LoopModel:
    """Plant ``(A_p, B_p)`` and controller gain ``K`` on the five reduced body states.

    Units: ``A_p`` 1/s and 1/s^2 blocks, ``B_p`` rad/s^2 per N m, ``K`` N m per rad and
    per rad/s. ``u_eq`` the torque at the equilibrium (N m, body).
    """

    A_p: np.ndarray
    B_p: np.ndarray
    K: np.ndarray
    u_eq: np.ndarray
    omega_d: float
    gains: tuple[float, float, float]
    states: tuple[str, ...] = REDUCED_STATES

    def loop(self):
        """``L(s) = -K (sI - A_p)^-1 B_p`` as a ``control.StateSpace`` (3 in, 3 out)."""
        import control

        return control.ss(self.A_p, self.B_p, -self.K, np.zeros((3, 3)), states=list(self.states),
                          inputs=list(CHANNELS), outputs=[c + "_fb" for c in CHANNELS], name="L")  # fmt: skip

    def channel_loop(self, i: int):
        """SISO loop of channel ``i`` broken, the other two closed (``control.StateSpace``)."""
        import control

        o = [j for j in range(3) if j != i]
        a = self.A_p + self.B_p[:, o] @ self.K[o, :]
        return control.ss(a, self.B_p[:, [i]], -self.K[[i], :], 0.0, name=f"L_{CHANNELS[i]}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: matrices as nested lists, the state names, spin and gains."""
        return {
            "A_p": self.A_p.tolist(), "B_p": self.B_p.tolist(), "K": self.K.tolist(),
            "u_eq": self.u_eq.tolist(), "states": list(self.states), "omega_d": self.omega_d,
            "gains": dict(zip(("Lambda", "eta", "gamma"), self.gains, strict=True)),
        }  # fmt: skip

    def closed_loop_poles(self, gains: np.ndarray | None = None) -> np.ndarray:
        """Poles (1/s) of ``A_p + B_p diag(gains) K`` (nominal: ``gains = 1``)."""
        k = np.ones(3) if gains is None else np.asarray(gains, dtype=float)
        return np.linalg.eigvals(self.A_p + self.B_p @ np.diag(k) @ self.K)


def loop_model(scenario: Scenario, *, spin: float | None = None) -> LoopModel:
    """The broken loop at the scenario's desired equilibrium (body chart, reduced).

    Only the desired equilibrium has margins: the antipodal one is unstable in closed loop
    (exponents ``+(Lambda+2)/eta``), and a margin measures the distance to instability.
    """
    eq = equilibrium(scenario, "desired", spin=spin)
    bl = broken_loop(eq, scenario, "body")
    k = np.ix_(_KEEP, _KEEP)
    # the symmetry: the eta_3 columns are zero (to rounding) in the plant and the controller
    scale_a, scale_k = np.max(np.abs(bl.A_p)), np.max(np.abs(bl.K))
    if np.max(np.abs(bl.A_p[:, 2])) > 1e-9 * scale_a or np.max(np.abs(bl.K[:, 2])) > 1e-9 * scale_k:
        raise ParameterError("scenario", "plant", "the loop is not symmetric about the pointing axis")
    g = eq.gains
    return LoopModel(
        A_p=bl.A_p[k], B_p=bl.B_p[list(_KEEP)], K=bl.K[:, list(_KEEP)], u_eq=bl.u_eq,
        omega_d=eq.spin, gains=(float(g.Lambda), float(g.eta), float(g.gamma)),
    )  # fmt: skip


# --------------------------------------------------------------------------------------
# Per-channel margins
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ChannelMargin:
    """Margins of one torque channel (loop broken at ``u_i``, the others closed).

    ``gain_lower``/``gain_upper``: the factors on ``u_i`` at which a closed-loop pole
    reaches the imaginary axis (0 and ``inf`` where none), from the eigenvalues;
    ``gain_*_frequency`` the crossing frequency there (rad/s). ``python_control_gm`` and
    ``python_control_wg`` what ``control.stability_margins`` reports (one margin, the
    nearer in dB). ``phase_margin`` (deg) at the gain crossover ``crossover`` (rad/s), as
    ``control.stability_margins`` reports it (negative where a phase *lead* destabilizes,
    which an open-loop unstable loop allows). ``crossovers``: every gain crossover (rad/s);
    ``lag_margin``/``lead_margin`` (deg): the smallest constant phase lag/lead that puts
    ``L_i`` through -1 at one of them; ``delay_margin = min_c lag_c / w_c`` (s).
    ``phase_checkable``: one crossover and ``0 < lag_margin < 180`` deg, where a first-order
    all-pass tests the margin rigorously (Nyquist continuity: its lag grows with its
    parameter at the only frequency where ``|L_i| = 1``). ``disk_alpha``, ``disk_gain_db``,
    ``disk_phase`` (deg): the SISO disk margin of this loop (``control.disk_margins``).
    """

    channel: str
    gain_lower: float
    gain_lower_frequency: float
    gain_upper: float
    gain_upper_frequency: float
    python_control_gm: float
    python_control_wg: float
    phase_margin: float
    crossover: float
    crossovers: tuple[float, ...]
    lag_margin: float
    lead_margin: float
    delay_margin: float
    phase_checkable: bool
    disk_alpha: float
    disk_gain_db: float
    disk_phase: float

    def to_dict(self) -> dict[str, Any]:
        def conv(v):
            if isinstance(v, (str, bool)):
                return v
            if isinstance(v, tuple):
                return [float(x) for x in v]
            return float(v)

        return {k: conv(v) for k, v in self.__dict__.items()}


def _crossovers(li, omega: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every ``w`` with ``|L_i(jw)| = 1`` on the grid's span (sign changes of ``log |L|``,
    refined by Brent) and the phase lag (rad, in ``[0, 2 pi)``) that takes ``L_i(jw)`` to -1."""

    def logmag(lw):
        return math.log(abs(complex(li(1j * math.exp(lw)))))

    lw = np.log(omega)
    vals = np.array([logmag(x) for x in lw])
    ws = []
    for k in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        ws.append(math.exp(scipy.optimize.brentq(logmag, lw[k], lw[k + 1], xtol=1e-14, rtol=1e-14)))
    ws = np.array(ws)
    lags = np.array([(np.angle(complex(li(1j * w))) + math.pi) % (2 * math.pi) for w in ws])
    return ws, lags


def _max_re(lm: LoopModel, gains: np.ndarray) -> tuple[float, float]:
    lam = lm.closed_loop_poles(gains)
    k = int(np.argmax(lam.real))
    return float(lam[k].real), float(abs(lam[k].imag))


def _gain_boundary(lm: LoopModel, i: int, lo: float, hi: float) -> tuple[float, float]:
    """The gain on channel ``i`` between ``lo`` and ``hi`` where stability changes (Brent)."""

    def f(logk):
        g = np.ones(3)
        g[i] = math.exp(logk)
        return _max_re(lm, g)[0]

    logk = scipy.optimize.brentq(f, math.log(lo), math.log(hi), xtol=1e-14, rtol=1e-13)
    g = np.ones(3)
    g[i] = math.exp(logk)
    return math.exp(logk), _max_re(lm, g)[1]


def _gain_range(lm: LoopModel, i: int, decades: float = 6.0, n: int = 241):
    """Lower and upper stability boundaries of a real gain on channel ``i`` (around 1)."""
    ks = np.logspace(-decades, decades, n)
    stable = []
    for k in ks:
        g = np.ones(3)
        g[i] = k
        stable.append(_max_re(lm, g)[0] < 0.0)
    stable = np.array(stable)
    j1 = int(np.searchsorted(ks, 1.0))
    lower, w_lower, upper, w_upper = 0.0, math.nan, math.inf, math.nan
    below = np.nonzero(~stable[:j1])[0]
    if below.size:
        b = below[-1]
        lower, w_lower = _gain_boundary(lm, i, ks[b], ks[b + 1])
    above = np.nonzero(~stable[j1:])[0]
    if above.size:
        a = j1 + above[0]
        upper, w_upper = _gain_boundary(lm, i, ks[a - 1], ks[a])
    return lower, w_lower, upper, w_upper


def channel_margins(lm: LoopModel, omega: np.ndarray) -> tuple[ChannelMargin, ...]:
    """:class:`ChannelMargin` of each torque channel; ``omega`` (rad/s) the disk-margin grid."""
    import control

    out = []
    for i in range(3):
        li = lm.channel_loop(i)
        with np.errstate(all="ignore"):  # python-control divides by zero at w = 0 crossings
            gm, pm, _, wg, wc, _ = control.stability_margins(li)
        lower, w_lower, upper, w_upper = _gain_range(lm, i)
        dm, dgm, dpm = control.disk_margins(li, omega)
        ws, lags = _crossovers(li, omega)
        lag = float(np.degrees(np.min(lags))) if ws.size else math.inf
        lead = float(np.degrees(np.min(2 * math.pi - lags))) if ws.size else math.inf
        out.append(
            ChannelMargin(
                channel=CHANNELS[i], gain_lower=lower, gain_lower_frequency=w_lower,
                gain_upper=upper, gain_upper_frequency=w_upper,
                python_control_gm=float(gm), python_control_wg=float(wg),
                phase_margin=float(pm), crossover=float(wc), crossovers=tuple(float(w) for w in ws),
                lag_margin=lag, lead_margin=lead,
                delay_margin=float(np.min(lags / ws)) if ws.size else math.inf,
                phase_checkable=bool(ws.size == 1 and 0.0 < lag < 180.0),
                disk_alpha=float(dm), disk_gain_db=float(dgm), disk_phase=float(dpm),
            )
        )  # fmt: skip
    return tuple(out)


# --------------------------------------------------------------------------------------
# Multi-loop disk margin
# --------------------------------------------------------------------------------------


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
        d = np.exp(np.concatenate([[0.0], p]))
        return np.linalg.norm(d[:, None] * m / d[None, :], 2)

    r = scipy.optimize.minimize(f, x0, method="Nelder-Mead",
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
        d = {k: float(getattr(self, k)) for k in keys}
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


# --------------------------------------------------------------------------------------
# Perturbations F(s) at the plant input, linear and nonlinear
# --------------------------------------------------------------------------------------


class Perturbation(NamedTuple):
    """``F_i(s)`` on the torque deviation of each channel, first order: ``z_i' = -a_i z_i +
    v_i``, ``(F v)_i = c_i z_i + d_i v_i`` with ``v = u - u_eq`` (N m). ``F = I`` is
    ``a = 1, c = 0, d = 1``; it leaves pdav's loop exactly as it is."""

    a: np.ndarray
    c: np.ndarray
    d: np.ndarray

    @staticmethod
    def identity() -> Perturbation:
        return Perturbation(np.ones(3), np.zeros(3), np.ones(3))

    @staticmethod
    def gain(i: int, k: float) -> Perturbation:
        """A real gain ``k`` on channel ``i``."""
        p = Perturbation.identity()
        p.d[i] = k
        return p

    @staticmethod
    def phase_lag(i: int, lag_deg: float, w: float) -> Perturbation:
        """The all-pass ``(a - s)/(a + s)`` on channel ``i``: unit gain, ``lag_deg`` of phase
        lag at ``w`` rad/s (``a = w / tan(lag/2)``), ``(a - s)/(a + s) = -1 + 2a/(s + a)``."""
        p = Perturbation.identity()
        a = w / math.tan(math.radians(lag_deg) / 2.0)
        p.a[i], p.c[i], p.d[i] = a, 2.0 * a, -1.0
        return p

    @staticmethod
    def disk(delta: np.ndarray, w: float, scale: float, a_max: float) -> Perturbation:
        """``F_i = (1 + delta_i(s)/2)/(1 - delta_i(s)/2)`` with ``delta_i(s) = scale |delta_i|
        sgn_i (a_i - s)/(a_i + s)``, an all-pass (times a sign) that equals ``scale delta_i``
        at ``s = jw``: so ``||delta_i||_inf = scale |delta_i|``, inside the disk at every
        frequency when ``scale < 1``. A ``delta_i`` within 1e-2 rad of the real axis is
        taken as the static real ``scale |delta_i| sgn(Re delta_i)`` (same norm, so still
        inside for ``scale < 1``; an all-pass for so small a phase would need a pole far
        below or far above the loop's rates), and so is one whose ``a_i`` exceeds
        ``a_max`` (too fast for the integrator's step)."""
        p = Perturbation.identity()
        for i, dl in enumerate(np.asarray(delta, dtype=complex)):
            k = scale * abs(dl)
            ph = math.atan2(dl.imag, dl.real)  # (-pi, pi]
            if abs(math.sin(ph)) < 1e-2:
                kk = math.copysign(k, dl.real)
                p.d[i] = (1.0 + kk / 2.0) / (1.0 - kk / 2.0)
                continue
            sgn = 1.0
            if ph > 0.0:  # a sign flip adds pi: the all-pass then needs a lag of pi - ph
                sgn, ph = -1.0, ph - math.pi
            lag = -ph  # in [0, pi)
            a = w / math.tan(lag / 2.0)
            if not a <= a_max:  # static: delta = sgn k (the all-pass at s -> 0)
                kk = sgn * k
                p.d[i] = (1.0 + kk / 2.0) / (1.0 - kk / 2.0)
                continue
            kk = sgn * k
            b1 = (1.0 - kk / 2.0) / (1.0 + kk / 2.0)
            a0 = a * b1
            p.a[i], p.c[i], p.d[i] = a0, a - b1 * a0, b1
        return p

    def response(self, w: float) -> np.ndarray:
        """``F_i(jw)`` (complex, per channel)."""
        return self.c / (1j * w + self.a) + self.d


def perturbed_rate(lm: LoopModel, p: Perturbation) -> float:
    """Largest real part (1/s) of the linear loop with ``F`` at the plant input.

    ``x' = A_p x + B_p (C_z z + D_z K x)``, ``z' = K x - a z``; a static channel
    (``c_i = 0``) has no ``z_i`` (it would only add its own, unobservable pole ``-a_i``).
    """
    dyn = np.nonzero(np.asarray(p.c) != 0.0)[0]
    d = np.diag(p.d)
    top = np.hstack([lm.A_p + lm.B_p @ d @ lm.K, lm.B_p[:, dyn] * np.asarray(p.c)[dyn][None, :]])
    bottom = np.hstack([lm.K[dyn], -np.diag(np.asarray(p.a)[dyn])])
    return float(np.max(np.linalg.eigvals(np.vstack([top, bottom])).real))


def _field(eq: Equilibrium, plant, model, u_eq, p: Perturbation):
    """The closed loop with ``F`` between the control law and the plant (constant reference)."""

    def f(t, R, y):  # noqa: N803  (y = (omega, z): the rate and F's states)
        w, z = y
        u, _ = control_torque(model, eq.gains, R, w, eq.ref_state)  # eq:u
        v = u - u_eq
        applied = u_eq + p.c * z + p.d * v
        return (plant_mod.omega_dot(plant, R, w, applied), v - p.a * z), None  # eq:eom_1

    return f


def _flow(eq, plant, model, u_eq, p, x0, h, n_samples, steps_per_sample):
    from pdav.analysis.linear.floquet import coordinates, perturb

    f = _field(eq, plant, model, u_eq, p)
    R0, w0 = perturb(eq, x0, "body")

    def inner(carry, _):
        i, R, w, z = carry  # noqa: N806
        R1, (w1, z1), _ = rkmk4_step(f, i * h, R, (w, z), h, rate=lambda y: y[0])  # noqa: N806
        return (i + 1, R1, w1, z1), None

    def outer(carry, _):
        carry, _ = jax.lax.scan(inner, carry, None, length=steps_per_sample)
        i, R, w, _ = carry  # noqa: N806
        return carry, coordinates(eq, R, w, "body", i * h)

    init = (jnp.asarray(0, dtype=jnp.int64), R0, w0, jnp.zeros(3))
    _, x = jax.lax.scan(outer, init, None, length=n_samples)
    return x


@partial(jax.jit, static_argnames=("n_samples", "steps_per_sample"))
def _flows(eq, plant, model, u_eq, ps, x0, h, n_samples, steps_per_sample):
    """:func:`_flow` vmapped over a batch of perturbations (leading axis of ``ps``)."""

    def one(p):
        return _flow(eq, plant, model, u_eq, p, x0, h, n_samples, steps_per_sample)

    return jax.vmap(one)(ps)


def perturbed_flows(
    scenario: Scenario, ps: list[Perturbation], x0: np.ndarray, *, duration: float, step: float,
    n_samples: int, spin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Nonlinear closed loop near the desired equilibrium with ``F`` at the plant input.

    One run per perturbation in ``ps``, all from body-chart coordinates ``x0``
    (:func:`pdav.analysis.linear.floquet.perturb`) with ``z = 0``; returns the sample times (s)
    and the body-chart coordinates there (len(ps), n_samples, 6). pdav's plant
    (:func:`pdav.model.plant.omega_dot`) and control law
    (:func:`pdav.model.control.control_torque`), the constant reference of Sec. eig, RKMK4
    at ``step`` s. ``F = I`` reproduces pdav's loop (tests/test_margins.py).
    """
    eq = equilibrium(scenario, "desired", spin=spin)
    u_eq = np.asarray(broken_loop(eq, scenario, "body").u_eq)
    sps = max(1, round(duration / step / n_samples))
    stacked = Perturbation(*(jnp.asarray(np.array([q[k] for q in ps]), dtype=float) for k in range(3)))
    x = _flows(eq, plant_arrays(scenario.plant), plant_arrays(scenario.controller_plant), jnp.asarray(u_eq),
               stacked, jnp.asarray(x0, dtype=float), float(step), n_samples, sps)  # fmt: skip
    t = np.arange(1, n_samples + 1) * sps * step
    return t, np.asarray(x)


def perturbed_flow(
    scenario: Scenario, p: Perturbation, x0: np.ndarray, *, duration: float, step: float, n_samples: int,
    spin: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`perturbed_flows` for one perturbation: times (s) and coordinates (n, 6)."""
    t, x = perturbed_flows(scenario, [p], x0, duration=duration, step=step, n_samples=n_samples, spin=spin)
    return t, x[0]


# --------------------------------------------------------------------------------------
# Confirmation by nonlinear simulation
# --------------------------------------------------------------------------------------

#: Start of every check (body chart): 1e-6 rad of tilt and 2e-4 rad/s of rate error, in a
#: generic direction so that every mode is excited; small, so that a diverging run stays
#: linear over four decades of growth before :data:`DIVERGED`.
CHECK_X0 = np.array([1.0e-6, -0.6e-6, 0.0, 2e-4, 1.5e-4, -1e-4])
#: Beyond this distance from the equilibrium a run is taken as diverged (and the rate fit
#: stops there: the linear regime ends long before).
DIVERGED = 1e-2


@dataclass(frozen=True)
class MarginCheck:
    """One nonlinear run with the torque perturbed just inside or just outside a margin.

    ``margin`` (what is checked), ``side`` ("inside"/"outside"), ``setting`` (the factor,
    lag or disk radius applied, in the margin's unit), ``linear_rate`` (1/s, largest real
    part of the perturbed linear loop), ``measured_rate`` (1/s, slope of ``log`` distance
    over the second half of the run or until :data:`DIVERGED`), ``growth`` (distance at the
    end over at the start; the distance is ``|(eta1, eta2, dw / |omega_d|)|``), ``stable``
    (the verdict of the run: it converged), ``expected_stable``.
    """

    margin: str
    side: str
    setting: float
    unit: str
    linear_rate: float
    measured_rate: float
    growth: float
    stable: bool
    expected_stable: bool
    t: np.ndarray = field(repr=False)
    distance: np.ndarray = field(repr=False)

    @property
    def confirmed(self) -> bool:
        return self.stable == self.expected_stable

    def to_dict(self) -> dict[str, Any]:
        keys = ("margin", "side", "setting", "unit", "linear_rate", "measured_rate", "growth", "stable",
                "expected_stable")  # fmt: skip
        d = {k: getattr(self, k) for k in keys}
        d["confirmed"] = self.confirmed
        return d


def _distance(x: np.ndarray, spin: float) -> np.ndarray:
    return np.sqrt(x[:, 0] ** 2 + x[:, 1] ** 2 + np.sum(x[:, 3:] ** 2, axis=1) / spin**2)


def _rate(t: np.ndarray, dist: np.ndarray, d0: float) -> float:
    """Slope of ``log dist`` over the second half of the run's linear regime: from the start
    until the distance leaves ``(1e-6 d0, DIVERGED)`` (rounding of the chart's ``log`` below,
    the nonlinear regime above)."""
    ok = np.isfinite(dist) & (dist < DIVERGED) & (dist > 1e-6 * d0)
    n = int(np.argmin(ok)) if not ok.all() else ok.size
    lo = n // 2
    if n - lo < 3:
        return math.nan
    return float(np.polyfit(t[lo:n], np.log(dist[lo:n]), 1)[0])


def _verdict(dist: np.ndarray, rate: float, growth: float) -> bool:
    """Converged: stayed finite and below :data:`DIVERGED`, and the fitted rate of its linear
    regime is negative (where too few samples lie above the rounding floor to fit one, the
    run must have ended below its start)."""
    if not (np.all(np.isfinite(dist)) and np.max(dist) < DIVERGED):
        return False
    return bool(rate < 0.0) if math.isfinite(rate) else bool(growth < 1.0)


def _cases(lm: LoopModel, ch: tuple[ChannelMargin, ...], dm: DiskMargin, rel: float, a_max: float):
    """``(margin, side, setting, unit, Perturbation, expected_stable)`` for every check."""
    cases = []
    for i, c in enumerate(ch):
        name = c.channel
        if c.gain_lower > 0.0:
            cases.append((f"{name} lower gain", "inside", c.gain_lower * (1 + rel), "x",
                          Perturbation.gain(i, c.gain_lower * (1 + rel)), True))  # fmt: skip
            cases.append((f"{name} lower gain", "outside", c.gain_lower * (1 - rel), "x",
                          Perturbation.gain(i, c.gain_lower * (1 - rel)), False))  # fmt: skip
        else:  # no lower limit: a small gain still stabilizes
            cases.append((f"{name} lower gain", "inside", 0.05, "x", Perturbation.gain(i, 0.05), True))
        if math.isfinite(c.gain_upper):
            cases.append((f"{name} upper gain", "inside", c.gain_upper * (1 - rel), "x",
                          Perturbation.gain(i, c.gain_upper * (1 - rel)), True))  # fmt: skip
            cases.append((f"{name} upper gain", "outside", c.gain_upper * (1 + rel), "x",
                          Perturbation.gain(i, c.gain_upper * (1 + rel)), False))  # fmt: skip
        else:  # no upper limit: a large gain still stabilizes
            cases.append((f"{name} upper gain", "inside", 10.0, "x", Perturbation.gain(i, 10.0), True))
        if not c.phase_checkable:
            continue
        for side, f, stable in (("inside", 1 - rel, True), ("outside", 1 + rel, False)):
            lag = c.lag_margin * f
            if lag < 180.0:
                cases.append((f"{name} phase", side, lag, "deg",
                              Perturbation.phase_lag(i, lag, c.crossovers[0]), stable))  # fmt: skip
    for side, f, stable in (("inside", 1 - rel, True), ("outside", 1 + rel, False)):
        cases.append(("disk (all channels)", side, dm.alpha * f, "alpha",
                      Perturbation.disk(dm.worst_delta, dm.frequency, f, a_max), stable))  # fmt: skip
    return cases


def check_margins(
    scenario: Scenario, lm: LoopModel, ch: tuple[ChannelMargin, ...], dm: DiskMargin, *,
    rel: float = 0.1, duration: float | None = None, step: float | None = None, n_samples: int = 250,
    spin: float | None = None, progress=None,
) -> tuple[MarginCheck, ...]:  # fmt: skip
    """Run every margin just inside (``1 - rel`` of the way) and just outside (``1 + rel``).

    Gains are scaled by ``1 +- rel``, phase lags by ``1 -+ rel``, the disk radius by ``1 -+
    rel``; a margin that does not exist (infinite gain margin) is run at a gain well inside
    (10x, 0.05x) only. ``duration`` (s) and ``step`` (s) are shared by every run, so the
    flow compiles once. Defaults: ``step = min(1e-5, 0.1 / max(|lambda|, |omega_d|))`` over
    the nominal poles (RK4 needs ``|lambda| step`` well below 2.8, also for the 10x gains
    and the filters), ``duration = 2 / min |rate|`` over the perturbed loops' predicted
    rates (two e-foldings of the slowest, within 0.05 .. 1 s).
    """
    if step is None:
        fast = max(float(np.max(np.abs(lm.closed_loop_poles()))), abs(lm.omega_d))
        step = min(1e-5, 0.1 / fast)
    cases = _cases(lm, ch, dm, rel, a_max=0.2 / step)
    if duration is None:
        slowest = min(abs(perturbed_rate(lm, c[4])) for c in cases)
        duration = min(1.0, max(0.05, 2.0 / max(slowest, 1e-12)))
    d0 = float(_distance(CHECK_X0[None], lm.omega_d)[0])
    out = []
    # batches of a fixed size (the last padded with F = I), so the flow compiles once
    size = 6
    for b in range(0, len(cases), size):
        batch = cases[b : b + size]
        ps = [c[4] for c in batch] + [Perturbation.identity()] * (size - len(batch))
        t, xs = perturbed_flows(scenario, ps, CHECK_X0, duration=duration, step=step,
                                n_samples=n_samples, spin=spin)  # fmt: skip
        for (margin, side, setting, unit, p, expected), x in zip(batch, xs, strict=False):
            dist = _distance(x, lm.omega_d)
            final = dist[-1] if np.isfinite(dist[-1]) else math.inf
            growth = float(final / d0)
            rate = _rate(t, dist, d0)
            stable = _verdict(dist, rate, growth)
            out.append(MarginCheck(margin, side, float(setting), unit, perturbed_rate(lm, p),
                                   rate, growth, stable, expected, t, dist))  # fmt: skip
        if progress is not None:
            progress(len(out), len(cases))
    return tuple(out)


# --------------------------------------------------------------------------------------
# The whole study
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Margins:
    """Margins at the plant input of the desired equilibrium, with their nonlinear checks.

    ``omega`` (rad/s) the frequency grid; ``loop_response`` (3, n) ``L_i(jw)`` of each
    channel loop (others closed); ``channels``, ``disk``, ``checks`` as their classes say;
    ``nominal_poles`` the five closed-loop poles of the reduced loop (1/s).
    """

    omega_d: float
    gains: tuple[float, float, float]
    channels: tuple[ChannelMargin, ...]
    disk: DiskMargin
    checks: tuple[MarginCheck, ...]
    nominal_poles: np.ndarray
    omega: np.ndarray = field(repr=False)
    loop_response: np.ndarray = field(repr=False)

    @property
    def all_confirmed(self) -> bool:
        return all(c.confirmed for c in self.checks)

    def to_dict(self) -> dict[str, Any]:
        return {
            "equilibrium": "desired",
            "frame": "body",
            "break_point": "plant input (torque u, N m, body)",
            "omega_d": self.omega_d,
            "gains": dict(zip(("Lambda", "eta", "gamma"), self.gains, strict=True)),
            "nominal_poles": [[float(z.real), float(z.imag)] for z in self.nominal_poles],
            "channels": [c.to_dict() for c in self.channels],
            "disk": self.disk.to_dict(),
            "checks": [c.to_dict() for c in self.checks],
            "all_confirmed": self.all_confirmed,
        }

    def to_xarray(self):
        """Frequency responses, disk margin and the checks' distances as a Dataset."""
        import xarray as xr

        ds = xr.Dataset(
            {
                "L_re": (("channel", "omega"), self.loop_response.real),
                "L_im": (("channel", "omega"), self.loop_response.imag),
                "disk_alpha": (("omega",), self.disk.alpha_of_omega),
            },
            coords={"channel": list(CHANNELS), "omega": self.omega},
            attrs={
                "omega_d": self.omega_d,
                "Lambda": self.gains[0],
                "eta": self.gains[1],
                "gamma": self.gains[2],
                "disk_margin": self.disk.alpha,
            },  # fmt: skip
        )
        if self.checks:
            labels = [f"{c.margin} ({c.side})" for c in self.checks]
            ds["check_distance"] = (("check", "t"), np.array([c.distance for c in self.checks]))
            ds = ds.assign_coords(check=labels, t=self.checks[0].t)
            ds["check_linear_rate"] = (("check",), np.array([c.linear_rate for c in self.checks]))
            ds["check_stable"] = (("check",), np.array([c.stable for c in self.checks]))
        ds["omega"].attrs["units"] = "rad/s"
        return ds


def default_omega(lm: LoopModel, n: int = 400) -> np.ndarray:
    """Log grid from 1e-4 of the slowest to 1e3 of the fastest closed-loop rate (rad/s)."""
    lam = np.abs(lm.closed_loop_poles())
    lo, hi = max(float(np.min(lam)), 1e-6) * 1e-4, max(float(np.max(lam)), abs(lm.omega_d)) * 1e3
    return np.logspace(math.log10(lo), math.log10(hi), n)


def margins(scenario: Scenario, *, spin: float | None = None, check: bool = True, progress=None) -> Margins:
    """Gain, phase and disk margins at the plant input, each confirmed by simulation.

    ``spin`` (rad/s) overrides the scenario's ``omega_d``; ``check=False`` skips the
    nonlinear runs; ``progress(done, total)`` is called after each run.
    """
    lm = loop_model(scenario, spin=spin)
    nominal = lm.closed_loop_poles()
    if not np.max(nominal.real) < 0.0:
        raise ParameterError("gains", scenario.gains, "the nominal loop is not stable: no margins")
    omega = default_omega(lm)
    ch = channel_margins(lm, omega)
    dm = disk_margin(lm, omega)
    checks = check_margins(scenario, lm, ch, dm, spin=spin, progress=progress) if check else ()
    resp = np.array([lm.channel_loop(i)(1j * omega).ravel() for i in range(3)])
    return Margins(lm.omega_d, lm.gains, ch, dm, checks, nominal, omega, resp)
