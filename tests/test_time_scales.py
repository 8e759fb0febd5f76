"""Every study's windows from the scenario's own rates (issue 25): the paper's windows for
the paper's gains, to the bit, and windows that show what their captions claim for a slow
sensor head (Lambda/eta = 10, gamma = 8 1/s at 40 rad/s), where the paper's 0.045 s had the
report say "after a median nan ms" and "t = nan s"."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pdav.analysis.flows import manifold as mf
from pdav.analysis.linear.floquet import true_linearization
from pdav.analysis.linear.stability import frozen_threshold, report_spins
from pdav.io.scenario import paper_scenario
from pdav.model.equilibria import equilibrium
from pdav.model.params import Gains, Plant, Reference
from pdav.model.time_scales import PAPER_GAINS, closed_loop_rate, time_scale
from pdav.report.studies import _relative


def _head():
    sc = paper_scenario()
    return dataclasses.replace(
        sc,
        plant=Plant(
            inertia=((0.08, 0, 0), (0, 0.09, 0), (0, 0, 0.12)),
            mass=12.0,
            arm=0.06,
            inertia_about="centre_of_mass",
        ),
        gains=Gains(Lambda=200.0, eta=20.0, gamma=8.0),
        reference=Reference(spin=40.0, hold=1.0, segments=()),
        integrator=dataclasses.replace(sc.integrator, step=1e-4, sample_rate=1000.0),
        initial=dataclasses.replace(sc.initial, omega=(0.0, 0.0, 40.0)),
    )


def test_the_paper_keeps_its_windows_to_the_bit():
    sc = paper_scenario()
    assert all(time_scale(sc.gains, w) == 1.0 for w in ("gamma", "sliding", "slowest", "fastest", "every"))
    assert mf.snapshot_times(sc, "antipodal") == mf.FIG3_TIMES
    assert mf.snapshot_times(sc, "desired") == mf.FIG5_TIMES
    assert report_spins(sc) == (200.0, 2000.0, 10)


def test_the_rates_are_the_true_exponents():
    # closed_loop_rate against an independent computation: the time-invariant body-frame
    # linearization's exponents, -Lambda/eta (x2) and -gamma (x3) at the desired equilibrium
    for g in (PAPER_GAINS, Gains(Lambda=200.0, eta=20.0, gamma=8.0)):
        sc = dataclasses.replace(paper_scenario(), gains=g)
        ev = np.sort(-true_linearization(equilibrium(sc, "desired"), "body").eigenvalues.real)
        ev = ev[ev > 1e-6]
        assert closed_loop_rate(g, "slowest") == pytest.approx(ev.min(), rel=1e-9)
        assert closed_loop_rate(g, "fastest") == pytest.approx(ev.max(), rel=1e-9)


def test_a_slow_head_gets_windows_in_its_own_time_constants():
    sc = _head()
    assert time_scale(sc.gains, "gamma") == pytest.approx(500.0 / 8.0)
    # backward from the focus both modes grow: the window keeps the paper's number of
    # gamma time constants (12.5), not the 52 of Lambda/eta that overflowed to inf
    assert time_scale(sc.gains, "every") == pytest.approx(500.0 / 8.0)
    assert mf.snapshot_times(sc, "antipodal")[-1] == pytest.approx(0.045 * 62.5)
    start, stop, _ = report_spins(sc)
    assert start < frozen_threshold(sc) < 40.0 < stop  # both the crossing and the spin inside


def test_the_slow_heads_saddle_flows_leave_within_the_window():
    run = mf.analyse(_head(), "antipodal", n_points=2)
    s = run.summary
    assert s.t_max == pytest.approx(2.8125) and s.t_forward == pytest.approx(2.8125 + 0.05 * 62.5)
    paper, true = s.comparison["paper"], s.comparison["true"]
    lim = s.precision_limit["max_time_near_saddle"]
    # the paper's points leave first; the true-subspace points stay longer, below the bound
    assert 0.0 < paper.median_time_leaving < true.median_time_leaving < lim < s.t_forward
    # the backward spiral's pitch near the saddle against the true prediction gamma/omega_d
    # (0.2); the fitted band mixes in the other modes by a few per cent (10 points: 0.205)
    pitch = np.nanmedian(s.observations["backward_spiral_pitch"])
    assert pitch == pytest.approx(8.0 / 40.0, rel=0.05)
    # the default step was shortened for the backward flow, which turns fastest
    assert s.step < 1e-4 / mf.LGVI_STEP_DIVISOR and s.max_angle_per_step <= mf.MAX_ANGLE_PER_STEP


def test_the_slow_heads_focus_flow_crosses_the_equator():
    s = mf.analyse(_head(), "desired", n_points=2).summary
    first = np.asarray(s.observations["backward_first_equator_time"], dtype=float)
    assert np.all(np.isfinite(first)) and np.all(np.abs(first) < s.t_max)


@pytest.mark.parametrize(
    ("x", "ref", "words"),
    [
        (40.0, 8.9443, "4.47 times it"),
        (1000.0, 1020.6, "2.0 % below it"),
        (1100.0, 1000.0, "10.0 % above it"),
    ],
)
def test_where_the_spin_lies_against_the_threshold(x, ref, words):
    assert _relative(x, ref) == words
