"""The time scales of a scenario's closed loop, to size each study's windows (issue 25).

The paper's windows were chosen for its gains: Fig. 3's backward flow runs 0.045 s, Fig. 5's
0.025 s, the forward checks 0.05 s longer, pdav's torque basin 0.25 s. What they contain is a
number of time constants of the loop, whose true exponents at the desired equilibrium are
``-Lambda/eta`` (x2) and ``-gamma`` (x3), at the antipodal saddle ``-gamma`` (x3) and
``+(Lambda + 2)/eta`` (x2) (docs/design.md item 2; :mod:`pdav.analysis.linear.floquet`):
2083 and 500 1/s for the paper. A study of another vehicle keeps the same number of time
constants: its window is the paper's times :func:`time_scale`, the paper's rate over the
scenario's for the rate the window is about. For the paper's gains the factor is exactly 1,
so the paper's windows are recovered to the bit.

A slow sensor head (``Lambda/eta = 10``, ``gamma = 8`` 1/s) gets a Fig. 3 window of
``0.045 * 500 / 8 = 2.81 s``; with the paper's 0.045 s its flows would not have left the
saddle's neighbourhood, and the report said "nan ms".
"""

from __future__ import annotations

from typing import Literal

from pdav.errors import ParameterError
from pdav.model.params import Gains

__all__ = ["PAPER_GAINS", "Rate", "closed_loop_rate", "time_scale"]

#: the gains of eq:gains, whose windows the paper's figures show
PAPER_GAINS = Gains()

#: which exponent a window is about: ``"gamma"`` (the spin and sliding modes, the saddle's
#: stable rate), ``"sliding"`` (``Lambda/eta``), ``"slowest"`` / ``"fastest"`` of the two;
#: ``"every"``: both, the window no longer than the paper's in the time constants of either
#: (for a flow that grows in both modes, as a backward flow from the focus does)
Rate = Literal["gamma", "sliding", "slowest", "fastest", "every"]


def closed_loop_rate(g: Gains, which: Rate) -> float:
    """The closed-loop rate ``which`` of gains ``g`` (1/s; the magnitude of a true exponent)."""
    a, c = g.Lambda / g.eta, g.gamma
    rates = {"gamma": c, "sliding": a, "slowest": min(a, c), "fastest": max(a, c)}
    if which not in rates:
        raise ParameterError("which", which, f"must be one of {', '.join(rates)}")
    return rates[which]


def time_scale(g: Gains, which: Rate) -> float:
    """How many of the paper's seconds one of this loop's equals for the rate ``which``:
    ``closed_loop_rate(PAPER_GAINS) / closed_loop_rate(g)`` (dimensionless; 1.0 exactly
    for the paper's gains)."""
    if which == "every":
        return min(time_scale(g, "gamma"), time_scale(g, "sliding"))
    mine, paper = closed_loop_rate(g, which), closed_loop_rate(PAPER_GAINS, which)
    return 1.0 if mine == paper else paper / mine
