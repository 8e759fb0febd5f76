"""Hardening, third pass (issue 27), item 2: the studies of a sampled scenario that
``pdav sampling`` handles never fail in ``pdav reproduce``.

The fuzz pass found three: a rate below the critical one, a torque limit that passes no
torque (1e-300 N m: every error exactly 0, so a log-log slope divided by zero), and a legal
1 ms delay at 4 kHz on the paper vehicle, where the critical-rate scan had shortened the
delay to fit 8 sample periods, found a "boundary" near 10.5 kHz for hardware that does not
exist, and the confirmation at 1.2 times it refused the real delay.
"""

from __future__ import annotations

import dataclasses
import math
import time
from importlib.resources import files

import numpy as np
import pytest
from _cli import run_pdav
from matplotlib.figure import Figure

from pdav.analysis.robustness.design import max_search_rate
from pdav.analysis.robustness.gain_design import design_problem
from pdav.analysis.sampled.critical import critical_sample_rate
from pdav.analysis.sampled.implementing import implementing_pdav
from pdav.analysis.sampled.sampled_map import exact_jacobian, loop_point
from pdav.analysis.sampled.saturation import NoiseEffect
from pdav.analysis.sampled.zoh import spectral_radius
from pdav.errors import ParameterError
from pdav.io.output import dumps_json
from pdav.io.scenario import paper_scenario
from pdav.model.design_spec import DesignSpec
from pdav.model.implementation import (
    MAX_DELAY_PERIODS,
    MAX_STEPS_PER_SAMPLE,
    Actuator,
    Implementation,
    max_modelled_rate,
)
from pdav.plots._common import caption
from pdav.plots.implementing import noise_figure

PAPER_TOML = files("pdav.scenarios").joinpath("paper.toml").read_text()


def _paper_at(rate: float, delay: float):
    return dataclasses.replace(paper_scenario(), implementation=Implementation(sample_rate=rate, delay=delay))


def _radius(sc, rate: float) -> float:
    return spectral_radius(exact_jacobian(loop_point(sc, sample_rate=rate))[0])


def test_the_highest_rate_a_delay_allows():
    assert max_modelled_rate(0.0) == math.inf
    top = max_modelled_rate(1e-3)
    assert top < MAX_DELAY_PERIODS / 1e-3 and top == pytest.approx(8000.0, rel=1e-8)
    Implementation(sample_rate=top, delay=1e-3)  # accepted: the analyses may go this high


def test_a_boundary_is_found_with_the_delay_the_hardware_has():
    # 0.1 ms: a boundary exists below the 80 kHz the delay allows; either side of it the
    # one-sample map with exactly that delay is unstable / stable
    sc = _paper_at(5000.0, 1e-4)
    crit = critical_sample_rate(loop_point(sc), rtol=1e-4)
    assert math.isfinite(crit) and 0.0 < crit < max_modelled_rate(1e-4)
    assert _radius(sc, 0.995 * crit) > 1.0 > _radius(sc, 1.005 * crit)


def test_no_boundary_where_no_rate_the_delay_allows_is_stable():
    # paper gains with 1 ms: unstable at 4 kHz (pdav sampling: radius 1.195) and at the
    # highest rate the delay allows; the scan used to shorten the delay above 8 kHz
    sc = _paper_at(4000.0, 1e-3)
    assert _radius(sc, 4000.0) == pytest.approx(1.195, abs=1e-3)
    assert _radius(sc, max_modelled_rate(1e-3)) > 1.0
    assert math.isnan(critical_sample_rate(loop_point(sc)))
    # the gain design's rate search stops there too: its problem at that rate is built with
    # the real delay (the search used to double on to 16 kHz, where the delay was refused)
    top = max_search_rate(sc, 4000.0)
    assert top == pytest.approx(8000.0, rel=1e-8)
    assert design_problem(sc, top, DesignSpec()).sample_rate == pytest.approx(top)
    with pytest.raises(ParameterError, match="sample periods"):
        design_problem(sc, 2.0 * top, DesignSpec())


def test_an_unstable_loop_skips_what_only_a_stable_one_shows():
    r = implementing_pdav(_paper_at(4000.0, 1e-3), [1000.0])
    assert r.basin is None and r.noise is None
    assert "unstable at 4000 Hz" in r.skipped and "1.195" in r.skipped
    assert math.isnan(r.at_spin.critical_sample_rate_hz) and r.sweep.confirmed is None
    text = dumps_json(r.to_dict())
    assert "NaN" not in text and "Infinity" not in text
    # the delay margin says why: well under the scenario's 1 ms
    assert 0.0 < r.max_delay_s < 1e-3


def test_a_noise_figure_with_every_error_exactly_zero():
    # a 1e-300 N m torque limit holds the body still: Psi = 0 at every density
    d = np.array([0.0, 1e-3, 1e-2])
    ne = NoiseEffect(d, np.zeros(3), np.zeros(3), np.linspace(0, 50, 11), np.zeros((3, 11)), 1.0, 100.0, 0)
    fig = noise_figure(ne)
    assert isinstance(fig, Figure)
    assert "exactly 0 at every gyro noise density" in caption(fig)


# --------------------------------------------------------------------------------------
# Item 8: the work an analysis does per sample is bounded
# --------------------------------------------------------------------------------------


def test_a_lag_too_fast_to_resolve_is_refused_at_once(tmp_path):
    sc = dataclasses.replace(_paper_at(5000.0, 0.0), actuator=Actuator(bandwidth_hz=1e12))
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match="ideal actuator: remove bandwidth_hz"):
        loop_point(sc).steps()
    assert time.perf_counter() - t0 < 1.0
    # at most MAX_STEPS_PER_SAMPLE: 16384 steps of h 2 pi f_b <= 0.2 at 5 kHz is 2.6e6 Hz
    loop_point(dataclasses.replace(sc, actuator=Actuator(bandwidth_hz=2.5e6))).steps()
    f = tmp_path / "lag.toml"
    f.write_text(PAPER_TOML + "[implementation]\nsample_rate = 5000.0\n[actuator]\nbandwidth_hz = 1e12\n")
    r = run_pdav("sampling", "--scenario", str(f), "--json", timeout=120)  # ran for minutes
    assert r.returncode == 2 and "ideal actuator" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_rate_too_slow_to_resolve_is_refused_with_the_least_that_is():
    # the paper loop's fastest rate is Lambda/eta = 2083 1/s: 0.5 Hz would take 2e5 steps a sample
    with pytest.raises(ParameterError, match=r"give at least 6\.36 Hz"):
        loop_point(paper_scenario(), sample_rate=0.5).steps()
    pt = loop_point(paper_scenario(), sample_rate=6.4)
    assert pt.steps() <= MAX_STEPS_PER_SAMPLE and pt.min_rate() == pytest.approx(6.358, rel=1e-3)
