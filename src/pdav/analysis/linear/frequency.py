"""Nutation/precession frequencies: the paper's estimate eq:freqest, its derivation as code,
and the measured spectral lines of a tracking simulation.

Derivation (Sec. "Precession/Nutation Frequency Estimation"), each step a function so every
approximation can be compared with the full linear solution ``expm(A t) x0`` of eq:mat:

1. :func:`modal_coefficients` and :func:`linear_solution_modal`: eq:sol / eq:solre, the solution
   rebuilt from the eigen-decomposition of the frozen ``A`` and the initial coefficients.
2. :func:`linear_solution_solreexp`: eq:solreexp, the same in real cos/sin form. As printed
   eq:solreexp drops the factor ``exp(pi_k t)`` of the complex modes; ``literal=True`` keeps
   the printed form so the difference can be measured, the default restores the factor.
3. :func:`nutation_rate` / :func:`precession_numerator`: eq:omegaeuler with eq:psiaprox
   (``psi = omega_d t + psi0``) applied to ``delta omega_1, delta omega_2``; with
   :func:`nutation_rate_inprecest` this is eq:inprecest.
4. :func:`two_tone`: the approximation that keeps the slow pair ``k = 1`` only, written as
   tones at ``omega_d + mu_1`` and ``omega_d - mu_1`` by product-to-sum identities. The printed
   coefficients carry a sign slip (``C1 - D2`` where the identities give ``C1 + D2``, and
   ``C1 + D2`` for ``C1 - D2``); both are returned, and the corrected ones reproduce the
   ``k = 1`` term of eq:inprecest to rounding while the printed ones do not (a test checks).
   With the corrected coefficients the ``omega_d - mu_1`` tone vanishes identically for the
   circular eigenvector ``v1`` (``v1_5 = i v1_4``): that, not ``omega_d + mu_1 >> omega_d - mu_1``,
   is why the sum frequency is the only one left.
5. :func:`nutation_estimate`: eq:freqest ``f_n = (omega_d + mu_1) / (2 pi)``; the precession
   counterpart from the phi-row of eq:omegaeuler has the same carrier, ``sin(psi) dw1 +
   cos(psi) dw2`` mixes ``psi = omega_d t`` with ``mu_1`` the same way (its amplitude is divided
   by ``sin(theta)``, singular at the equilibrium itself, but not its frequency).

Measurement (:func:`measure`): Hann-windowed one-sided amplitude spectra
(:func:`pdav.analysis.tracking.metrics.amplitude_spectrum`), resolution ``fs / N`` stated with each, peaks
refined below the bin by the Hann three-bin interpolation of
:func:`pdav.analysis.tracking.metrics.find_peaks`.
Besides the issue's signals it measures theta_dot with psi's sign reversed (the reading
that puts a doublet at ``2 omega_d / (2 pi)``) and high-pass filtered Euler rates, so the
manoeuvre's low-frequency content cannot hide small lines. Euler convention: 3-1-3,
``R = Rz(phi) Rx(theta) Rz(psi)``, R body -> inertial (:func:`pdav.so3.euler313`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import scipy.linalg

from pdav._results import Result
from pdav.analysis.linear.linearize import EigenStructure, frozen_eigen
from pdav.analysis.tracking.metrics import (
    EULER_MIN_THETA_DEG,
    LINE_FLOOR_RATIO,
    SpectralPeak,
    Spectrum,
    amplitude_spectrum,
    find_peaks,
)
from pdav.errors import ParameterError
from pdav.integrate.simulate import SimulationResult
from pdav.model.equilibria import equilibrium
from pdav.model.params import Scenario

__all__ = [
    "PAPER_FFT_HZ",
    "PAPER_ESTIMATE_HZ",
    "EULER_CONVENTION",
    "NutationEstimate",
    "nutation_estimate",
    "modal_coefficients",
    "linear_solution_expm",
    "linear_solution_modal",
    "linear_solution_solreexp",
    "nutation_rate",
    "precession_numerator",
    "nutation_rate_inprecest",
    "derivation_errors",
    "TwoTone",
    "two_tone",
    "two_tone_signal",
    "measure_signal",
    "measured_signals",
    "measure",
    "line_near",
    "paper_line_report",
]

#: The paper's FFT line (Hz) in the nutation/precession rates (Sec. pdav, Sec. freq).
PAPER_FFT_HZ = 318.6454
#: The paper's eq:freqest value (Hz), printed with two decimals.
PAPER_ESTIMATE_HZ = 319.18
EULER_CONVENTION = "3-1-3, R = Rz(phi) Rx(theta) Rz(psi), R body->inertial, psi = atan2(R31, R32)"


@dataclass(frozen=True)
class NutationEstimate(Result):
    """eq:freqest at one spin. Frequencies in Hz, rates in rad/s.

    ``nutation_hz = (omega_d + mu_1) / (2 pi)``; ``precession_hz`` its precession-row
    counterpart (the same carrier); ``difference_hz = (omega_d - mu_1) / (2 pi)`` the other
    product-to-sum tone; ``mu_1 - mu_2``, which equals ``omega_d`` for the frozen A.
    """

    omega_d: float
    lambda_1: complex
    lambda_2: complex
    mu_1: float
    mu_2: float
    nutation_hz: float
    precession_hz: float
    difference_hz: float
    eigen: EigenStructure  # pdav.analysis.linear.linearize.frozen_eigen at eq:des


def _frozen(sc: Scenario, spin: float | None) -> tuple[float, EigenStructure]:
    eq = equilibrium(sc, "desired", spin=spin)
    return eq.spin, frozen_eigen(eq)  # eq:mat at eq:des, the paper's order and phase


def nutation_estimate(sc: Scenario, spin: float | None = None) -> NutationEstimate:
    """The paper's estimate eq:freqest from the frozen eq:mat at the desired equilibrium eq:des.

    ``spin`` (rad/s) overrides the scenario's ``omega_d``.
    """
    w, eig = _frozen(sc, spin)
    if w == 0.0:
        raise ParameterError("spin", w, "eq:freqest needs a nonzero omega_d")
    lam1, lam2 = complex(eig.eigenvalues[0]), complex(eig.eigenvalues[1])
    mu1, mu2 = lam1.imag, lam2.imag
    f_n = (w + mu1) / (2.0 * math.pi)  # eq:freqest
    return NutationEstimate(
        omega_d=w,
        lambda_1=lam1,
        lambda_2=lam2,
        mu_1=mu1,
        mu_2=mu2,
        nutation_hz=f_n,
        precession_hz=f_n,
        difference_hz=(w - mu1) / (2.0 * math.pi),
        eigen=eig,
    )


# --- the linear solution, three ways -------------------------------------------------------


def modal_coefficients(eig: EigenStructure, x0: np.ndarray) -> np.ndarray:
    """Coefficients of ``x0`` in the eigenvector basis: ``x0 = V c`` (eq:sol's ``a_k, c_k``)."""
    return np.linalg.solve(eig.eigenvectors, np.asarray(x0, dtype=complex))


def linear_solution_expm(A: np.ndarray, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``x(t) = expm(A t) x0`` (n, 6): the full solution of eq:mat, the reference for the rest."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    # one batched call: scipy runs the same Pade/scaling per matrix (bitwise the results of
    # one call per time), without 2,000 Python-level calls (1.6x faster for 2001 times)
    return scipy.linalg.expm(np.asarray(A)[None] * t[:, None, None]) @ np.asarray(x0)


def linear_solution_modal(eig: EigenStructure, x0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """eq:sol / eq:solre: ``sum_k a_k e^{lambda_k t} v_k + 2 Re sum_{k=1,2} c_k e^{lambda_k t} v_k``."""
    c = modal_coefficients(eig, x0)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    lam, V = eig.eigenvalues, eig.eigenvectors
    # np.asarray: sum() is typed as possibly its start value 0; over these two terms it is an array
    real = np.asarray(sum(np.outer(np.exp(lam[k].real * t), (c[k] * V[:, k]).real) for k in (2, 3)))
    cplx = np.asarray(sum(np.exp(np.outer(t, [lam[k]])) * (c[k] * V[:, k])[None, :] for k in (0, 1)))
    return real + 2.0 * cplx.real  # eq:solre


def _modal_real_form(c: complex, v: np.ndarray, mu: float, t: np.ndarray) -> np.ndarray:
    """The brace of eq:solreexp: ``Re c (cos Re v - sin Im v) - Im c (cos Im v + sin Re v)``."""
    cs, sn = np.cos(mu * t)[:, None], np.sin(mu * t)[:, None]
    return c.real * (cs * v.real - sn * v.imag) - c.imag * (cs * v.imag + sn * v.real)


def linear_solution_solreexp(
    eig: EigenStructure, x0: np.ndarray, t: np.ndarray, *, literal: bool = False
) -> np.ndarray:
    """eq:solreexp: the real cos/sin form of eq:solre.

    ``literal=True`` evaluates it as printed, without the decay ``exp(pi_k t)`` of the complex
    modes (and with ``a_3 = 0`` as the paper sets it); the default restores ``exp(pi_k t)``
    and keeps ``a_3`` (zero for an ``x0`` satisfying eq:constr).
    """
    c = modal_coefficients(eig, x0)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    lam, V = eig.eigenvalues, eig.eigenvectors
    x = np.outer(np.exp(lam[3].real * t), (c[3] * V[:, 3]).real)  # a_4 e^{lambda_4 t} e6
    if not literal:
        x = x + np.outer(np.exp(lam[2].real * t), (c[2] * V[:, 2]).real)
    for k in (0, 1):
        decay = np.ones_like(t) if literal else np.exp(lam[k].real * t)
        x = x + 2.0 * decay[:, None] * _modal_real_form(complex(c[k]), V[:, k], lam[k].imag, t)
    return x


def nutation_rate(x: np.ndarray, t: np.ndarray, spin: float, psi0: float = 0.0) -> np.ndarray:
    """theta_dot of eq:omegaeuler with eq:psiaprox: ``cos(psi) dw1 - sin(psi) dw2``, rad/s."""
    psi = spin * np.asarray(t) + psi0  # eq:psiaprox
    return np.cos(psi) * x[:, 3] - np.sin(psi) * x[:, 4]


def precession_numerator(x: np.ndarray, t: np.ndarray, spin: float, psi0: float = 0.0) -> np.ndarray:
    """``sin(theta) phi_dot`` of eq:omegaeuler with eq:psiaprox: ``sin(psi) dw1 + cos(psi) dw2``."""
    psi = spin * np.asarray(t) + psi0
    return np.sin(psi) * x[:, 3] + np.cos(psi) * x[:, 4]


def nutation_rate_inprecest(
    eig: EigenStructure,
    x0: np.ndarray,
    t: np.ndarray,
    spin: float,
    psi0: float = 0.0,
    *,
    modes: tuple[int, ...] = (1, 2),
    literal: bool = False,
) -> np.ndarray:
    """eq:inprecest: theta_dot from the components e4, e5 of eq:solreexp, modes ``k`` in ``modes``.

    ``modes=(1,)`` is the paper's next step (the fast pair dropped). ``literal`` as in
    :func:`linear_solution_solreexp`.
    """
    c = modal_coefficients(eig, x0)
    t = np.atleast_1d(np.asarray(t, dtype=float))
    lam, V = eig.eigenvalues, eig.eigenvectors
    total = np.zeros((len(t), 6))
    for k in modes:
        decay = np.ones_like(t) if literal else np.exp(lam[k - 1].real * t)
        total += 2.0 * decay[:, None] * _modal_real_form(complex(c[k - 1]), V[:, k - 1], lam[k - 1].imag, t)
    psi = spin * t + psi0
    return np.cos(psi) * total[:, 3] - np.sin(psi) * total[:, 4]  # eq:inprecest


class TwoTone(NamedTuple):
    """theta_dot ~ a cos((w+mu)t) + b sin((w+mu)t) + c cos((w-mu)t) + d sin((w-mu)t) (k = 1).

    ``corrected``: (a, b, c, d) from the product-to-sum identities; ``printed``: the paper's
    coefficients ``(C1-D2, D1-C2, C1+D2, -(D1+C2))`` (with the breve, psi0-rotated C, D).
    Amplitudes ``sum_amp = hypot(a, b)``, ``difference_amp = hypot(c, d)``, both rad/s.
    """

    sum_rad_s: float
    difference_rad_s: float
    decay: float  # pi_1, 1/s (the tones decay as exp(pi_1 t); the paper drops it)
    corrected: tuple[float, float, float, float]
    printed: tuple[float, float, float, float]

    @property
    def sum_amp(self) -> float:
        a, b, _, _ = self.corrected
        return math.hypot(a, b)

    @property
    def difference_amp(self) -> float:
        _, _, c, d = self.corrected
        return math.hypot(c, d)


def two_tone(eig: EigenStructure, x0: np.ndarray, spin: float, psi0: float = 0.0) -> TwoTone:
    """The k = 1 approximation of eq:inprecest as two tones (the step before eq:freqest)."""
    c1 = complex(modal_coefficients(eig, x0)[0])
    v = eig.eigenvectors[:, 0]
    C = [c1.real * v[i].real - c1.imag * v[i].imag for i in (3, 4)]
    D = [-c1.real * v[i].imag - c1.imag * v[i].real for i in (3, 4)]
    cp, sp = math.cos(psi0), math.sin(psi0)
    C1, C2 = cp * C[0] - sp * C[1], cp * C[1] + sp * C[0]
    D1, D2 = cp * D[0] - sp * D[1], cp * D[1] + sp * D[0]
    mu = float(eig.eigenvalues[0].imag)
    return TwoTone(
        sum_rad_s=spin + mu,
        difference_rad_s=spin - mu,
        decay=float(eig.eigenvalues[0].real),
        corrected=(C1 + D2, D1 - C2, C1 - D2, -(D1 + C2)),
        printed=(C1 - D2, D1 - C2, C1 + D2, -(D1 + C2)),
    )


def two_tone_signal(tt: TwoTone, t: np.ndarray, *, printed: bool = False, decay: bool = True) -> np.ndarray:
    """Evaluate a :class:`TwoTone` (rad/s) at ``t``; ``decay`` multiplies by ``exp(pi_1 t)``."""
    a, b, c, d = tt.printed if printed else tt.corrected
    t = np.asarray(t, dtype=float)
    s, m = tt.sum_rad_s * t, tt.difference_rad_s * t
    x = a * np.cos(s) + b * np.sin(s) + c * np.cos(m) + d * np.sin(m)
    return x * np.exp(tt.decay * t) if decay else x


def derivation_errors(
    est: NutationEstimate, x0: np.ndarray | None = None, duration: float = 0.05, n: int = 2001
) -> dict[str, float]:
    """Each step of the derivation against the full linear solution ``expm(A t) x0``.

    Max absolute differences over ``t`` in ``[0, duration]`` (s), relative to the largest
    ``|x|`` (solutions) or ``|theta_dot|`` (rates); ``x0`` defaults to ``dw1 = 1 rad/s``
    (it satisfies eq:constr). ``*_after_10ms`` compares only ``t >= 0.01`` s, once the fast
    pair has decayed.
    """
    eig, w = est.eigen, est.omega_d
    x0 = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]) if x0 is None else np.asarray(x0, dtype=float)
    t = np.linspace(0.0, duration, n)
    full = linear_solution_expm(np.asarray(eig.A), x0, t)
    xs = np.abs(full).max()
    th = nutation_rate(full, t, w)
    ts = np.abs(th).max()
    slow = nutation_rate_inprecest(eig, x0, t, w, modes=(1,))
    tt = two_tone(eig, x0, w)
    late = t >= 0.01
    return {
        "eq:solre": float(np.abs(linear_solution_modal(eig, x0, t) - full).max() / xs),
        "eq:solreexp": float(np.abs(linear_solution_solreexp(eig, x0, t) - full).max() / xs),
        "eq:solreexp_as_printed": float(
            np.abs(linear_solution_solreexp(eig, x0, t, literal=True) - full).max() / xs
        ),
        "eq:inprecest": float(np.abs(nutation_rate_inprecest(eig, x0, t, w) - th).max() / ts),
        "slow_pair_only": float(np.abs(slow - th).max() / ts),
        "slow_pair_only_after_10ms": float(np.abs(slow - th)[late].max() / ts),
        "two_tone_corrected": float(np.abs(two_tone_signal(tt, t) - th)[late].max() / ts),
        "two_tone_as_printed": float(np.abs(two_tone_signal(tt, t, printed=True) - th)[late].max() / ts),
        "two_tone_without_decay": float(np.abs(two_tone_signal(tt, t, decay=False) - th)[late].max() / ts),
    }


# --- measurement ---------------------------------------------------------------------------


def measure_signal(
    name: str,
    t: np.ndarray,
    x: np.ndarray,
    fs: float,
    *,
    description: str = "",
    n_peaks: int = 5,
    min_hz: float = 5.0,
    max_hz: float | None = None,
) -> Spectrum:
    """Hann amplitude spectrum of ``x`` (sampled at ``fs`` Hz) and its ``n_peaks`` strongest lines."""
    f, a = amplitude_spectrum(x, fs)
    return Spectrum(
        name=name,
        description=description,
        freqs=f,
        amplitude=a,
        resolution_hz=fs / len(x),
        window_s=(float(t[0]), float(t[-1])),
        peaks=find_peaks(
            f, a, n=n_peaks, min_hz=min_hz, max_hz=max_hz, rel=1e-12, floor_ratio=LINE_FLOOR_RATIO
        ),
    )


def _valid_theta_run(theta: np.ndarray) -> slice:
    ok = np.sin(theta) > math.sin(math.radians(EULER_MIN_THETA_DEG))
    if ok.sum() < 16:
        return slice(0, 0)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    starts, ends = edges[::2], edges[1::2]
    k = int(np.argmax(ends - starts))
    return slice(int(starts[k]), int(ends[k]))


def measured_signals(res: SimulationResult, *, highpass_hz: float = 20.0) -> dict[str, tuple]:
    """``name -> (t, x, description)`` for every signal :func:`measure` analyses.

    Euler rates are taken over the longest run with theta above
    :data:`pdav.analysis.tracking.metrics.EULER_MIN_THETA_DEG` (phi_dot divides by sin(theta)).
    """
    fs = res.scenario.integrator.sample_rate
    eul = res.euler
    rates = res.euler_rates
    w = res.omega
    sl = _valid_theta_run(eul[:, 1])
    out: dict[str, tuple] = {}
    if sl.stop - sl.start >= 16:
        t = res.t[sl]
        psi = eul[sl, 2]
        from scipy import signal as sps  # imported here: scipy.signal costs ~0.8 s at import

        b, a = sps.butter(4, highpass_hz, "highpass", fs=fs)
        thd, phd = rates[sl, 1], rates[sl, 0]
        out["theta_dot"] = (t, thd, "theta_dot by eq:omegaeuler as printed")
        out["phi_dot"] = (t, phd, "phi_dot by eq:omegaeuler as printed")
        rev = np.cos(-psi) * w[sl, 0] - np.sin(-psi) * w[sl, 1]
        out["theta_dot_psi_reversed"] = (t, rev, "cos(-psi) w1 - sin(-psi) w2 (psi's sign reversed)")
        out["theta_dot_highpass"] = (
            t,
            sps.filtfilt(b, a, thd),
            f"theta_dot, 4th-order Butterworth high-pass {highpass_hz:g} Hz",
        )
        out["phi_dot_highpass"] = (
            t,
            sps.filtfilt(b, a, phd),
            f"phi_dot, 4th-order Butterworth high-pass {highpass_hz:g} Hz",
        )
    out["omega1"] = (res.t, w[:, 0], "body rate omega_1")
    out["omega2"] = (res.t, w[:, 1], "body rate omega_2")
    out["omega3"] = (res.t, w[:, 2], "body rate omega_3 (spin)")
    for i in range(3):
        out[f"u{i + 1}"] = (res.t, res.u[:, i], f"control torque u_{i + 1} (body), N m")
    return out


def measure(res: SimulationResult, *, n_peaks: int = 5, highpass_hz: float = 20.0) -> dict[str, Spectrum]:
    """The dominant lines of every signal of :func:`measured_signals` (strongest first)."""
    fs = res.scenario.integrator.sample_rate
    out = {}
    for name, (t, x, desc) in measured_signals(res, highpass_hz=highpass_hz).items():
        lo = 1.5 * highpass_hz if name.endswith("highpass") else 5.0
        out[name] = measure_signal(name, t, x, fs, description=desc, n_peaks=n_peaks, min_hz=lo)
    return out


def line_near(spec: Spectrum, hz: float, halfwidth_hz: float, *, above: float = 0.0) -> SpectralPeak | None:
    """The interpolated local maximum of ``spec`` nearest ``hz`` within ``hz +- halfwidth_hz``
    whose amplitude exceeds ``above`` (signal units); ``None`` if there is none."""
    found = find_peaks(
        spec.freqs, spec.amplitude, n=10_000, min_hz=hz - halfwidth_hz, max_hz=hz + halfwidth_hz, rel=0.0
    )
    pk = [p for p in found if p.amplitude > above]
    return min(pk, key=lambda p: abs(p.hz - hz)) if pk else None


def paper_line_report(
    spectra: dict[str, Spectrum], hz: float = PAPER_FFT_HZ, halfwidth_hz: float = 5.0
) -> dict:
    """Where the paper's line (318.6454 Hz) does or does not appear, signal by signal.

    For each signal: the band ``hz +- halfwidth_hz`` and its median level (the floor); the
    local maximum nearest ``hz`` that stands 100x above that floor (Hz, amplitude, distance in
    Hz and in bins, ratio to the signal's strongest line), ``present`` when it lies within one
    bin of ``hz``; and the strongest maximum in the band whatever its level.
    """
    out = {}
    for name, s in spectra.items():
        band = (s.freqs >= hz - halfwidth_hz) & (s.freqs <= hz + halfwidth_hz)
        floor = float(np.median(s.amplitude[band])) if band.any() else float("nan")
        top = s.peaks[0].amplitude if s.peaks else float("nan")
        strongest = find_peaks(
            s.freqs, s.amplitude, n=1, min_hz=hz - halfwidth_hz, max_hz=hz + halfwidth_hz, rel=0.0
        )
        entry = {
            "resolution_hz": s.resolution_hz,
            "band_hz": [hz - halfwidth_hz, hz + halfwidth_hz],
            "band_floor": floor,
            "strongest_in_band": (
                {"hz": strongest[0].hz, "amplitude": strongest[0].amplitude} if strongest else None
            ),
            "strongest_line": top,
        }
        pk = line_near(s, hz, halfwidth_hz, above=100.0 * floor)
        if pk is None:
            entry.update(nearest_hz=None, amplitude=None, offset_hz=None, offset_bins=None, present=False)
        else:
            entry.update(
                nearest_hz=pk.hz,
                amplitude=pk.amplitude,
                offset_hz=pk.hz - hz,
                offset_bins=(pk.hz - hz) / s.resolution_hz,
                relative_to_strongest=pk.amplitude / top if top > 0 else float("nan"),
                present=bool(abs(pk.hz - hz) <= s.resolution_hz),
            )
        out[name] = entry
    return out
