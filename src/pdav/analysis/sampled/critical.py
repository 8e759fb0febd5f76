"""Stability boundaries of the sampled loop: the critical sample rate, the largest delay and
the smallest actuator bandwidth, by a scan and a bisection of the spectral radius."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

from pdav.analysis.sampled.sampled_map import LoopPoint, exact_jacobian
from pdav.analysis.sampled.zoh import frozen_zoh_jacobian, spectral_radius, zoh_jacobian
from pdav.errors import ParameterError
from pdav.model.implementation import MAX_DELAY_PERIODS, max_modelled_rate

__all__ = ["critical_sample_rate", "max_delay", "min_actuator_bandwidth"]


def _radius_fn(kind: str) -> Callable[[LoopPoint], float]:
    if kind == "exact":
        return lambda pt: spectral_radius(exact_jacobian(pt)[0])
    if kind == "zoh":
        return lambda pt: spectral_radius(zoh_jacobian(pt, "expm"))
    if kind == "control":
        return lambda pt: spectral_radius(zoh_jacobian(pt, "control"))
    if kind == "frozen":
        return lambda pt: spectral_radius(frozen_zoh_jacobian(pt, "expm"))
    raise ParameterError("method", kind, "must be 'exact', 'zoh', 'control' or 'frozen'")


def _scan(radius: Callable[[float], float], start: float, step: Callable[[float], float], limit: float):
    """``(good, bad)``: the last stable and the first unstable value of ``x = start,
    step(start), ...`` (``bad = None`` if none is unstable before passing ``limit``);
    ``(None, None)`` if ``start`` is unstable."""
    if radius(start) >= 1.0:
        return None, None
    good, x = start, start
    down = step(start) < start
    while (down and x > limit) or (not down and x < limit):
        x = step(x)
        if radius(x) >= 1.0:
            return good, x
        good = x
    return good, None


def _bisect(radius: Callable[[float], float], good: float, bad: float, rtol: float) -> tuple[float, float]:
    """Halve ``[good, bad]`` (geometrically when both are positive) to ``rtol``, keeping
    ``radius(good) < 1 <= radius(bad)``."""
    while abs(bad - good) > rtol * abs(good):
        mid = math.sqrt(good * bad) if good > 0.0 and bad > 0.0 else 0.5 * (good + bad)
        if radius(mid) >= 1.0:
            bad = mid
        else:
            good = mid
    return good, bad


def _boundary(
    radius: Callable[[float], float],
    start: float,
    step: Callable[[float], float],
    limit: float,
    rtol: float,
    fast: Callable[[float], float] | None = None,
) -> float | None:
    """Scan from ``start`` while stable (radius < 1), then bisect between the last stable
    and the first unstable value to ``rtol`` (geometrically when both are positive).

    ``fast``: a cheaper radius (the ZOH of the linear model, which agrees with the exact map
    to 1e-9) for the scan and the bisection. Each bracket it gives is confirmed with
    ``radius`` at both ends: the scan's (else the scan is redone with ``radius``) and the
    bisection's last (else the bisection is redone with ``radius`` from the scan's). So the
    value returned always lies in a bracket of relative width ``rtol`` whose ends ``radius``
    itself calls stable and unstable, and where the two radii agree on the side of every
    midpoint it is the value the bisection with ``radius`` alone gives, for 4 evaluations
    of ``radius`` instead of about ``2 + log2(0.15 / rtol)`` (16 at ``rtol = 1e-5``).
    ``None`` if every value up to ``limit`` is stable, NaN if ``start`` is not.
    """
    good, bad = _scan(fast or radius, start, step, limit)
    if fast is not None and good is not None:
        if radius(good) >= 1.0 or (bad is not None and radius(bad) < 1.0):
            good, bad = _scan(radius, start, step, limit)
            fast = None
    if good is None:
        return math.nan
    if bad is None:
        return None
    if fast is not None:
        g, b = _bisect(fast, good, bad, rtol)
        # an end the scan gave is already confirmed by radius
        if (g == good or radius(g) < 1.0) and (b == bad or radius(b) >= 1.0):
            good, bad = g, b
    good, bad = _bisect(radius, good, bad, rtol)  # nothing left to halve once confirmed
    return math.sqrt(good * bad) if good > 0.0 and bad > 0.0 else 0.5 * (good + bad)


def _start_rate(pt: LoopPoint) -> float:
    return 50.0 * pt.max_rate() / (2.0 * math.pi)


def critical_sample_rate(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The critical ZOH rate (Hz): below it the loop is unstable, above it stable.

    Scans down from ``50 max_rate / (2 pi)`` by factors 0.85 until the radius reaches 1,
    then bisects; the boundary is the highest rate with an unstable neighbour below, so
    isolated stable islands at lower rates do not count. With a delay, the delay in seconds
    is held fixed while the rate changes, and the scan starts no higher than
    :func:`~pdav.model.implementation.max_modelled_rate` (the delay is never shortened to
    fit: a boundary found so would belong to other hardware). NaN if the loop is unstable
    even at the start rate, 0 if stable down to 1e-3 of it (or to the slowest rate an
    analysis resolves, :meth:`LoopPoint.min_rate`).
    """

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)
        return lambda fs: r(dataclasses.replace(pt, sample_rate=fs))

    start = min(_start_rate(pt), max_modelled_rate(pt.delay))
    fast = at("zoh") if method == "exact" else None
    out = _boundary(
        at(method), start, lambda x: 0.85 * x, max(1e-3 * start, pt.min_rate() / 0.85), rtol, fast
    )
    return 0.0 if out is None else out


def max_delay(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The largest delay (s) with the loop stable at ``pt``'s rate and actuator (bisection
    from zero up, in steps of T/20); ``MAX_DELAY_PERIODS T`` if stable throughout, NaN if
    unstable without delay."""
    T = pt.period

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)
        return lambda d: r(dataclasses.replace(pt, delay=d))

    fast = at("zoh") if method == "exact" else None
    top = MAX_DELAY_PERIODS * T * (1.0 - 1e-6)
    out = _boundary(at(method), 0.0, lambda d: min(d + T / 20.0, top), top - T / 40.0, rtol, fast)
    return top if out is None else out


def min_actuator_bandwidth(pt: LoopPoint, method: str = "exact", rtol: float = 1e-5) -> float:
    """The lowest lag corner (Hz) with the loop stable at ``pt``'s rate and delay; 0 if
    stable down to 1e-4 of the start, NaN if unstable even with the start's lag, whose time
    constant is ``T / 20`` (a corner of ``20 sample_rate / (2 pi)``, 3.2x the rate)."""

    def at(kind: str) -> Callable[[float], float]:
        r = _radius_fn(kind)
        return lambda bw: r(dataclasses.replace(pt, bandwidth_hz=bw))

    start = 20.0 * pt.sample_rate / (2.0 * math.pi)
    fast = at("zoh") if method == "exact" else None
    out = _boundary(at(method), start, lambda x: 0.8 * x, 1e-4 * start, rtol, fast)
    return 0.0 if out is None else out
