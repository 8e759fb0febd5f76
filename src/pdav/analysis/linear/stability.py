"""Frozen against true exponents over the spin ``omega_d``, checked by the nonlinear flow.

For each spin and each equilibrium of eq:cle the sweep records the paper's frozen
eigenvalues (:func:`pdav.analysis.linear.linearize.frozen_eigen`), the true exponents of the
time-invariant body-frame linearization (:func:`pdav.analysis.linear.floquet.true_linearization`),
optionally the Floquet exponents (:func:`pdav.analysis.linear.floquet.floquet`), and a measured rate of the
nonlinear closed loop: a perturbation of ``1e-7`` rad (less at the saddle) along the frozen
analysis's least stable admissible mode is integrated (RKMK4) and the slope of ``log`` of the pointing error
``angle(q, q_e)`` is fitted. Where the frozen analysis predicts an instability and the
measured rate is negative, the frozen analysis is wrong about the flow.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import pdav._jax  # noqa: F401  (float64 before any JAX use)
from pdav._jax import jit_traced_cache

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from pdav import so3
from pdav.analysis.linear.floquet import closed_loop_field, floquet, true_linearization
from pdav.analysis.linear.linearize import frozen_eigen
from pdav.errors import ParameterError
from pdav.integrate import sample_flow
from pdav.model.equilibria import EQUILIBRIA, Equilibrium, equilibrium
from pdav.model.params import Scenario

__all__ = [
    "nonlinear_rate",
    "measurement_window",
    "stability_sweep",
    "sweep_table",
    "critical_spins",
    "critical_brackets",
    "refine_critical_spin",
    "SweepWindow",
    "frozen_threshold",
    "report_spins",
]

#: the report's sweep: a fifth of the spin to twice it in N points (the paper's 200..2000
#: rad/s about 1000), widened where needed to half and 1.5 times the frozen threshold
#: sqrt(gamma Lambda/eta), so that the crossing the section is about lies inside (issue 25:
#: a 40 rad/s sensor head's threshold is 8.9 rad/s, which 200..2000 missed)
REPORT_SPAN = (0.2, 2.0, 10)


def frozen_threshold(sc: Scenario) -> float:
    """``sqrt(gamma Lambda / eta)`` (rad/s): above this spin the frozen eq:mat calls the
    desired equilibrium unstable (its Re lambda_1 crosses zero)."""
    g = sc.gains
    return math.sqrt(g.gamma * g.Lambda / g.eta)


def report_spins(sc: Scenario) -> tuple[float, float, int]:
    """``(start, stop, n)`` of the report's stability sweep (rad/s, 3 significant digits;
    :data:`REPORT_SPAN`): 200, 2000, 10 for the paper."""
    w, c = abs(float(sc.reference.spin)), frozen_threshold(sc)
    lo, hi, n = REPORT_SPAN
    return float(f"{min(lo * w, 0.5 * c):.3g}"), float(f"{max(hi * w, 1.5 * c):.3g}"), n


class SweepWindow(NamedTuple):
    """Times (s) between which a log-slope is fitted, and the RKMK4 step (s)."""

    t_start: float
    t_end: float
    step: float


def measurement_window(eqs: list[Equilibrium]) -> SweepWindow:
    """A window in which the slowest admissible true mode dominates, for all ``eqs``.

    Starts after ``8 / gap`` (the next-slower mode has decayed by e^-8 relative), lasts
    ``3 / |rate|`` of the dominant mode; the step keeps ``|lambda| h <= 0.01`` for every
    exponent and spin. Exponents closer than 1e-3 of the largest are one mode: with
    ``Lambda/eta = gamma`` the two decay rates coincide up to rounding, and a "gap" of 1e-7
    1/s had made a window of 8e7 s, which aborted the process allocating it.
    """
    t0, length, fastest = 0.0, 0.0, 0.0
    for eq in eqs:
        lam = true_linearization(eq).eigenvalues
        scale = float(np.max(np.abs(lam)))
        real = np.unique(np.round(np.asarray(lam.real)[np.abs(lam.real) > 1e-9 * scale], 6))
        modes = [float(real[0])]
        for a in real[1:]:
            if a - modes[-1] > 1e-3 * scale:
                modes.append(float(a))
        adm = np.asarray(modes)
        top = adm.max()
        rest = adm[adm < top]
        gap = top - rest.max() if rest.size else abs(top)
        t0 = max(t0, 8.0 / gap)
        length = max(length, 3.0 / abs(top))
        fastest = max(fastest, float(np.max(np.abs(lam))), abs(eq.spin))
    return SweepWindow(t0, t0 + length, 0.01 / fastest)


@jit_traced_cache(static_argnames=("n_fit",))  # traced once, on disk
def _batched_flow(R0, w0, ref_states, gains, h, first_steps, steps_per_sample, n_fit):
    """``R`` at ``n_fit`` samples ``steps_per_sample`` steps apart, the first after
    ``first_steps``. Both counts are data: one program serves every window (a static
    sample count had compiled one per scenario and equilibrium set, 1-2 s each)."""

    def one(r, w, ref):
        _, R, _, _ = sample_flow(
            closed_loop_field, (ref, gains), 0.0, r, w, h, n_fit, steps_per_sample, first_steps=first_steps
        )
        return R

    return jax.vmap(one)(R0, w0, ref_states)


def nonlinear_rate(
    eqs: list[Equilibrium],
    directions: np.ndarray,
    window: SweepWindow,
    amplitude: float = 1e-7,
    n_fit: int = 16,
) -> np.ndarray:
    """Measured growth rate (1/s) of the pointing error of the nonlinear closed loop.

    ``directions[i]`` (6,) is a perturbation in the paper's coordinates ``x = (xi, dw)``
    (scaled to ``amplitude`` in ``xi``, rad, or less where an unstable mode would grow past
    1e-5 rad by the window's end) of ``eqs[i]``; all equilibria must share the gains. The
    state ``R = exp(S(xi)) R_e(0)``, ``omega = omega_e + dw`` is integrated by
    RKMK4 and ``log angle(q(t), q_e)`` is fitted by a line over ``n_fit`` samples in the
    window. Returns one rate per equilibrium.
    """
    if not eqs:
        return np.zeros(0)
    d = np.asarray(directions, dtype=float)
    norm_xi = np.linalg.norm(d[:, :3], axis=1)
    if np.any(norm_xi == 0.0):
        raise ParameterError("directions", "xi = 0", "each perturbation must tilt the axis")
    # an unstable mode grows by exp(rate t_end): start small enough to stay linear
    lam_top = max(float(np.max(true_linearization(e).eigenvalues.real)) for e in eqs)
    amp = min(amplitude, 1e-5 * math.exp(-max(lam_top, 0.0) * window.t_end))
    x0 = amp * d / norm_xi[:, None]
    R0 = np.array(
        [np.asarray(so3.matmul(so3.expm_so3(jnp.asarray(x[:3])), e.R)) for x, e in zip(x0, eqs, strict=True)]
    )
    w0 = np.array([np.asarray(e.omega) + x[3:] for x, e in zip(x0, eqs, strict=True)])
    refs = jax.tree_util.tree_map(lambda *a: jnp.stack(a), *[e.ref_state for e in eqs])
    h = window.step
    m = max(1, round((window.t_end - window.t_start) / (h * (n_fit - 1))))
    n_start = max(1, round(window.t_start / (h * m)))
    R = np.asarray(
        _batched_flow(jnp.asarray(R0), jnp.asarray(w0), refs, eqs[0].gains, h, n_start * m, m, n_fit=n_fit)
    )
    t = np.arange(n_start, n_start + n_fit) * m * h
    rates = np.zeros(len(eqs))
    for i, e in enumerate(eqs):
        q = R[i, :, :, 2]
        qe = np.asarray(e.q)
        ang = np.arctan2(np.linalg.norm(np.cross(q, qe), axis=1), q @ qe)
        rates[i] = np.polyfit(t, np.log(ang), 1)[0]
    return rates


def _least_stable_direction(fe) -> np.ndarray:
    """Real direction of the frozen admissible mode with the largest real part."""
    lam = np.where(fe.admissible, fe.eigenvalues.real, -np.inf)
    k = int(np.argmax(lam))
    return np.real(fe.eigenvectors[:, k])


def stability_sweep(
    scenario: Scenario,
    spins: np.ndarray,
    *,
    with_floquet: bool = False,
    progress=None,
) -> xr.Dataset:
    """Frozen, true (and Floquet) exponents and measured nonlinear rates over ``spins``.

    ``spins`` (rad/s, nonzero) replaces the scenario's ``omega_d``; gains come from the
    scenario. ``progress(k, n)`` is called after each spin if given.
    """
    spins = np.asarray(spins, dtype=float)
    if spins.ndim != 1 or spins.size == 0 or not np.all(np.isfinite(spins)):
        raise ParameterError("omega_d", spins.tolist(), "needs one or more finite spins")
    if np.any(spins == 0.0):
        raise ParameterError("omega_d", 0.0, "a spin of 0 has no spin period; leave it out")
    n, ne = spins.size, len(EQUILIBRIA)
    fro = np.zeros((n, ne, 6), dtype=complex)
    tru = np.zeros((n, ne, 6), dtype=complex)
    flq = np.full((n, ne, 6), np.nan + 0j)
    flq_max = np.full((n, ne), np.nan)
    fro_max = np.zeros((n, ne))
    tru_max = np.zeros((n, ne))
    fro_cls = np.empty((n, ne), dtype=object)
    tru_cls = np.empty((n, ne), dtype=object)
    eqs, dirs = [], []
    for i, w in enumerate(spins):
        for j, which in enumerate(EQUILIBRIA):
            eq = equilibrium(scenario, which, spin=float(w))
            fe = frozen_eigen(eq)
            tl = true_linearization(eq)
            fro[i, j], tru[i, j] = fe.eigenvalues, tl.eigenvalues
            fro_max[i, j] = float(np.max(fe.eigenvalues.real[fe.admissible]))
            tru_max[i, j] = float(np.max(tl.eigenvalues.real[tl.admissible]))
            fro_cls[i, j], tru_cls[i, j] = fe.classification, tl.classification
            if with_floquet:
                flq[i, j] = floquet(eq, check_fd=False).exponents
                flq_max[i, j] = float(np.max(flq[i, j].real[tl.admissible]))
            eqs.append(eq)
            dirs.append(_least_stable_direction(fe))
        if progress is not None:
            progress(i + 1, n)
    rates = np.zeros((n, ne))
    windows = {}
    for j, which in enumerate(EQUILIBRIA):
        sel = [i * ne + j for i in range(n)]
        window = measurement_window([eqs[k] for k in sel])
        windows[which] = window
        rates[:, j] = nonlinear_rate([eqs[k] for k in sel], np.array([dirs[k] for k in sel]), window)
    false_alarm = (fro_max > 0.0) & (tru_max < 0.0) & (rates < 0.0)
    mode = np.arange(1, 7)
    ds = xr.Dataset(
        {
            "frozen_re": (("omega_d", "equilibrium", "mode"), fro.real),
            "frozen_im": (("omega_d", "equilibrium", "mode"), fro.imag),
            "true_re": (("omega_d", "equilibrium", "mode"), tru.real),
            "true_im": (("omega_d", "equilibrium", "mode"), tru.imag),
            "floquet_re": (("omega_d", "equilibrium", "mode"), flq.real),
            "floquet_im": (("omega_d", "equilibrium", "mode"), flq.imag),
            "frozen_max_re": (("omega_d", "equilibrium"), fro_max),
            "true_max_re": (("omega_d", "equilibrium"), tru_max),
            "floquet_max_re": (("omega_d", "equilibrium"), flq_max),
            "nonlinear_rate": (("omega_d", "equilibrium"), rates),
            "frozen_classification": (("omega_d", "equilibrium"), fro_cls.astype(str)),
            "true_classification": (("omega_d", "equilibrium"), tru_cls.astype(str)),
            "frozen_false_instability": (("omega_d", "equilibrium"), false_alarm),
        },
        coords={"omega_d": spins, "equilibrium": list(EQUILIBRIA), "mode": mode},
        attrs={
            "Lambda": float(scenario.gains.Lambda),
            "eta": float(scenario.gains.eta),
            "gamma": float(scenario.gains.gamma),
            **{
                f"{w}_{k}": float(getattr(windows[w], k))
                for w in EQUILIBRIA
                for k in ("t_start", "t_end", "step")
            },
            "perturbation": "Re v of the least stable admissible frozen mode, see amplitude",
            "units": "exponents and rates in 1/s, omega_d in rad/s",
        },
    )
    ds["omega_d"].attrs["units"] = "rad/s"
    return ds


def critical_brackets(ds: xr.Dataset, which: str = "desired") -> list[tuple[float, float, float]]:
    """``(lo, hi, spin)`` (rad/s) for each change of sign of the frozen max real part: the
    grid spins around it (a strict change between them, or ``lo = hi`` where the grid spin
    itself is the zero) and its linear interpolation."""
    w = ds["omega_d"].values
    f = ds["frozen_max_re"].sel(equilibrium=which).values
    out = []
    for k in range(w.size - 1):
        if f[k] == 0.0:
            out.append((float(w[k]), float(w[k]), float(w[k])))
        elif f[k] * f[k + 1] < 0.0:
            c = float(w[k] - f[k] * (w[k + 1] - w[k]) / (f[k + 1] - f[k]))
            out.append((float(w[k]), float(w[k + 1]), c))
    return out


def critical_spins(ds: xr.Dataset, which: str = "desired") -> list[float]:
    """Spins (rad/s) where the frozen max real part changes sign (linear interpolation)."""
    return [c for _, _, c in critical_brackets(ds, which)]


def refine_critical_spin(scenario: Scenario, lo: float, hi: float, which: str = "desired") -> float:
    """The spin (rad/s) in ``[lo, hi]`` where the frozen max real part crosses 0 (brentq)."""
    from scipy.optimize import brentq

    def f(w):
        fe = frozen_eigen(equilibrium(scenario, which, spin=float(w)))
        return float(np.max(fe.eigenvalues.real[fe.admissible]))

    return float(brentq(f, lo, hi, xtol=1e-9))


def sweep_table(ds: xr.Dataset) -> list[dict]:
    """One row per (spin, equilibrium): the CSV table."""
    rows = []
    for i, w in enumerate(ds["omega_d"].values):
        for which in ds["equilibrium"].values:
            s = ds.isel(omega_d=i).sel(equilibrium=which)
            row = {
                "omega_d": float(w),
                "equilibrium": str(which),
                "frozen_max_re": float(s["frozen_max_re"]),
                "frozen_classification": str(s["frozen_classification"].values),
                "true_max_re": float(s["true_max_re"]),
                "true_classification": str(s["true_classification"].values),
                "nonlinear_rate": float(s["nonlinear_rate"]),
                "frozen_false_instability": bool(s["frozen_false_instability"]),
            }
            row["floquet_max_re"] = float(s["floquet_max_re"])
            rows.append(row)
    return rows
