"""The paper's tracking metrics and one-sided amplitude spectra of a simulation.

Spectra: the mean is removed, a Hann window applied, and the one-sided amplitude
``2 |X_k| / sum(w)`` reported, so a sinusoid of amplitude ``a`` on a bin shows as ``a``.
The bin spacing ``fs / N`` is the stated resolution; peak frequencies and amplitudes are
refined below it from the three bins around each local maximum by the Hann main-lobe
ratio (:func:`hann_interpolate`, exact for an isolated tone), or optionally by a parabola
through the log-amplitudes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from pdav.integrate.simulate import SimulationResult

__all__ = [
    "Spectrum",
    "SpectralPeak",
    "amplitude_spectrum",
    "find_peaks",
    "hann_interpolate",
    "signals",
    "spectra",
    "tracking_summary",
    "TrackingSummary",
    "EULER_MIN_THETA_DEG",
]

#: Euler-rate spectra use only samples with theta above this (phi_dot divides by sin(theta)).
EULER_MIN_THETA_DEG = 5.0
#: a spectral maximum is reported as a line only this many times above its surroundings
#: (20 dB; see :func:`find_peaks`)
LINE_FLOOR_RATIO = 10.0
SIGNALS = ("theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3")


@dataclass(frozen=True)
class SpectralPeak:
    hz: float
    amplitude: float


@dataclass(frozen=True)
class Spectrum:
    """One-sided amplitude spectrum of one signal over a window ``[t0, t1]`` (s).

    The one spectrum type of pdav (tracking metrics and the frequency analysis alike):
    Hann window, bin width ``resolution_hz`` = ``fs / N``, peaks strongest first and
    refined below the bin by :func:`hann_interpolate`.
    """

    name: str
    freqs: np.ndarray  # Hz
    amplitude: np.ndarray  # signal units
    resolution_hz: float
    window_s: tuple[float, float]
    peaks: tuple[SpectralPeak, ...]
    description: str = ""

    def amplitude_at(self, hz: float) -> float:
        """Spectrum amplitude (signal units) at the bin nearest ``hz``."""
        return float(self.amplitude[int(np.argmin(np.abs(self.freqs - hz)))])

    def to_dict(self) -> dict:
        return {
            "peaks_hz": [p.hz for p in self.peaks],
            "peaks": [{"hz": p.hz, "amplitude": p.amplitude} for p in self.peaks],
            "resolution_hz": self.resolution_hz,
            "window_s": list(self.window_s),
            "window": "hann",
            "interpolation": "hann three-bin ratio",
            "description": self.description,
        }

    def to_xarray(self):
        """The spectrum as an xarray DataArray over ``frequency`` (Hz)."""
        import xarray as xr

        return xr.DataArray(
            self.amplitude,
            coords={"frequency": ("frequency", self.freqs, {"units": "Hz"})},
            dims=("frequency",),
            name=self.name,
            attrs={
                "long_name": f"Hann amplitude spectrum of {self.description or self.name}",
                "resolution_hz": self.resolution_hz,
                "window_s": list(self.window_s),
            },
        )


def amplitude_spectrum(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Hann-windowed one-sided amplitude spectrum of ``x`` sampled at ``fs`` Hz."""
    x = np.asarray(x, dtype=float)
    w = np.hanning(len(x))
    X = np.fft.rfft((x - x.mean()) * w)
    amp = 2.0 * np.abs(X) / w.sum()
    return np.fft.rfftfreq(len(x), 1.0 / fs), amp


def hann_interpolate(a_minus: float, a0: float, a_plus: float) -> tuple[float, float]:
    """Sub-bin offset (bins) and amplitude of a tone from three Hann-window bin magnitudes.

    For a Hann window (large N) a tone at bin ``k + d`` gives ``|X_{k+1}|/|X_k| = (1+d)/(2-d)``
    and ``|X_{k-1}|/|X_k| = (1-d)/(2+d)``, so ``d = 2 (a+ - a-) / (a- + 2 a0 + a+)`` exactly,
    and the main-lobe shape ``sinc(d) / (1 - d^2)`` gives the amplitude ``a0 (1 - d^2) / sinc(d)``.
    """
    den = a_minus + 2.0 * a0 + a_plus
    d = 2.0 * (a_plus - a_minus) / den if den > 0.0 else 0.0
    d = float(np.clip(d, -0.5, 0.5))
    return d, float(a0 * (1.0 - d * d) / np.sinc(d))


def _local_floor(
    a: np.ndarray, idx: np.ndarray, half: int, *, padded: np.ndarray | None = None
) -> np.ndarray:
    """Median of ``a`` over ``idx +- half`` bins, the main lobe (``idx +- 2``) left out.

    ``padded``: ``a`` edge-padded by ``half`` bins, if the caller has it (it is the same
    for every batch of ``idx``)."""
    pad = np.pad(np.asarray(a, dtype=float), half, mode="edge") if padded is None else padded
    win = np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1)[idx]
    keep = np.r_[0 : half - 2, half + 3 : 2 * half + 1]
    return np.median(win[:, keep], axis=1)


def _strongest_first(a: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """``idx`` by falling ``a[idx]``; equal amplitudes in rising frequency (a stable sort,
    so the order never depends on the sort's internals)."""
    return idx[np.argsort(-a[idx], kind="stable")]


def _above_floor(a: np.ndarray, idx: np.ndarray, ratio: float, half: int, n: int) -> np.ndarray:
    """The maxima of ``idx`` (strongest first) standing ``ratio`` times above their local
    floor, up to the first ``n`` that do.

    The floor (a median over ``2 half`` bins) is what a spectrum's peak search spends its
    time on: a 45,000-sample signal has ~15,000 local maxima, 0.05 s of medians. Taken
    strongest first, the search stops once ``n`` have passed: every later one is weaker
    than those ``n``, so it could neither be among the ``n`` strongest reported nor change
    the strongest, which sets the ``rel`` threshold. The result equals filtering all.
    """
    pad = np.pad(np.asarray(a, dtype=float), half, mode="edge")
    kept: list[np.ndarray] = []
    found, start, block = 0, 0, max(4 * n, 16)
    while start < idx.size and found < n:
        blk = idx[start : start + block]
        ok = blk[a[blk] >= ratio * _local_floor(a, blk, half, padded=pad)]
        kept.append(ok)
        found += ok.size
        start += block
        block *= 2
    return np.concatenate(kept)[:n] if kept else idx[:0]


def find_peaks(
    freqs: np.ndarray,
    amp: np.ndarray,
    *,
    n: int = 5,
    min_hz: float = 5.0,
    rel: float = 1e-3,
    method: str = "hann",
    max_hz: float | None = None,
    floor_ratio: float | None = None,
    floor_bins: int = 100,
) -> tuple[SpectralPeak, ...]:
    """The ``n`` strongest local maxima in ``[min_hz, max_hz]`` and above ``rel`` times the largest.

    ``method = "hann"`` (default) refines each peak by :func:`hann_interpolate`, exact for an
    isolated tone under the Hann window of :func:`amplitude_spectrum`; ``"parabolic"`` fits a
    parabola through the log-amplitudes of the bin and its two neighbours (exact for a
    Gaussian lobe, biased by up to a few percent of a bin for Hann).

    ``floor_ratio``: keep only maxima that stand this many times above the local floor (the
    median over ``floor_bins`` bins on either side, the main lobe left out). A line does;
    the ripple of a broad low-frequency spectrum's leakage and the rounding noise of a
    short run (local maxima a few times their surroundings, down to 1e-15 of the signal)
    do not, so they are not reported as lines.
    """
    if method not in ("hann", "parabolic"):
        raise ValueError(f"method = {method!r}: must be 'hann' or 'parabolic'")
    a = np.asarray(amp)
    if len(a) < 3:
        return ()
    df = freqs[1] - freqs[0]
    inside = freqs[1:-1] >= min_hz
    if max_hz is not None:
        inside &= freqs[1:-1] <= max_hz
    idx = np.where((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & inside)[0] + 1
    idx = _strongest_first(a, idx)
    if idx.size and floor_ratio is not None:
        idx = _above_floor(a, idx, floor_ratio, floor_bins, n)
    if idx.size == 0:
        return ()
    idx = idx[a[idx] >= rel * a[idx[0]]][:n]  # a[idx[0]]: the strongest line
    peaks = []
    tiny = np.finfo(float).tiny
    for i in idx:
        if method == "hann":
            p, height = hann_interpolate(float(a[i - 1]), float(a[i]), float(a[i + 1]))
            peaks.append(SpectralPeak(float(freqs[i] + p * df), height))
            continue
        la, lb, lc = np.log(np.maximum(a[i - 1 : i + 2], tiny))
        den = la - 2.0 * lb + lc
        p = 0.5 * (la - lc) / den if den < 0 else 0.0
        peaks.append(SpectralPeak(float(freqs[i] + p * df), float(np.exp(lb - 0.25 * (la - lc) * p))))
    return tuple(peaks)


def signals(res: SimulationResult) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The spectral signals as ``name -> (t, x)``; Euler rates only where theta is clear of 0."""
    angles, rates = res.euler, res.euler_rates
    theta = angles[:, 1]
    ok = np.sin(theta) > np.sin(np.deg2rad(EULER_MIN_THETA_DEG))
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if ok.sum() >= 16:
        # the longest run of consecutive valid samples
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
        starts, ends = edges[::2], edges[1::2]
        k = int(np.argmax(ends - starts))
        sl = slice(starts[k], ends[k])
        out["theta_dot"] = (res.t[sl], rates[sl, 1])
        out["phi_dot"] = (res.t[sl], rates[sl, 0])
    out["omega1"] = (res.t, res.omega[:, 0])
    out["omega2"] = (res.t, res.omega[:, 1])
    for i in range(3):
        out[f"u{i + 1}"] = (res.t, res.u[:, i])
    return out


def spectra(res: SimulationResult, *, n_peaks: int = 5, min_hz: float = 5.0) -> dict[str, Spectrum]:
    """Amplitude spectra and dominant peaks of every signal in :data:`SIGNALS`."""
    fs = res.scenario.integrator.sample_rate
    out = {}
    for name, (t, x) in signals(res).items():
        f, a = amplitude_spectrum(x, fs)
        out[name] = Spectrum(
            name=name,
            freqs=f,
            amplitude=a,
            resolution_hz=fs / len(x),
            window_s=(float(t[0]), float(t[-1])),
            peaks=find_peaks(f, a, n=n_peaks, min_hz=min_hz, floor_ratio=LINE_FLOOR_RATIO),
        )
    return out


@dataclass(frozen=True)
class TrackingSummary:
    """The paper's tracking metrics of one run (maxima over every integration step).

    Psi% = 100 Psi / 2 (%), spin error |e_omega3| (rad/s), torque |u| and per-axis
    maxima (N m), SO(3) drift max |R^T R - I|; step (s), duration (s), wall time (s),
    sample rate (Hz); ``spectra``: the :data:`SIGNALS` (``None`` where a signal has too
    few valid samples).
    """

    max_pointing_error_percent: float
    max_spin_error: float
    max_torque: float
    max_torque_components: tuple[float, float, float]
    orthogonality_error: float
    steps: int
    step: float
    duration: float
    wall_time: float
    method: str
    reference: str
    sample_rate: float
    spectra: Mapping[str, Spectrum | None]

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "spectra"}
        d["max_torque_components"] = list(self.max_torque_components)
        d["spectra"] = {n: None if s is None else s.to_dict() for n, s in self.spectra.items()}
        return d

    def to_xarray(self):
        """The spectra (one variable per signal, each on its own frequency axis, Hz) with the
        metrics as attributes."""
        import xarray as xr

        data = {
            n: s.to_xarray().rename({"frequency": f"frequency_{n}"})
            for n, s in self.spectra.items()
            if s is not None
        }
        attrs = {k: v for k, v in self.to_dict().items() if k != "spectra"}
        attrs["max_torque_components"] = list(self.max_torque_components)
        return xr.Dataset(data, attrs=attrs)


def tracking_summary(res: SimulationResult, spec: dict[str, Spectrum] | None = None) -> TrackingSummary:
    """The summary ``pdav simulate`` reports (maxima over every integration step)."""
    m = res.step_max
    spec = spectra(res) if spec is None else spec
    u1, u2, u3 = (float(v) for v in m[:, 2:5].max(axis=0))
    return TrackingSummary(
        max_pointing_error_percent=float(100.0 * m[:, 0].max() / 2.0),  # Psi% = 100 Psi / 2
        max_spin_error=float(m[:, 1].max()),
        max_torque=float(m[:, 5].max()),
        max_torque_components=(u1, u2, u3),
        orthogonality_error=float(res.orthogonality_error),
        steps=int(res.steps),
        step=float(res.step),
        duration=float(res.duration),
        wall_time=float(res.wall_time),
        method=res.method,
        reference=res.scenario.reference.kind,
        sample_rate=float(res.scenario.integrator.sample_rate),
        spectra={name: spec.get(name) for name in SIGNALS},
    )
