"""Per-channel margins of the broken loop: gain, phase, delay and SISO disk margins, and the
exact stable range of a real gain (semantics: :mod:`pdav.analysis.robustness.margins`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import pdav._jax  # noqa: F401  (float64 before any JAX use)

import numpy as np
import scipy.optimize

from pdav.analysis.robustness.loop_model import CHANNELS, LoopModel

__all__ = ["ChannelMargin", "channel_margins"]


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
    found: list[float] = []
    for k in np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]:
        found.append(math.exp(scipy.optimize.brentq(logmag, lw[k], lw[k + 1], xtol=1e-14, rtol=1e-14)))
    ws = np.array(found)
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
    flags: list[bool] = []
    for k in ks:
        g = np.ones(3)
        g[i] = k
        flags.append(_max_re(lm, g)[0] < 0.0)
    stable = np.array(flags)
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
