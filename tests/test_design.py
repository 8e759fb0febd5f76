"""Gains for the user's hardware (issue 24): ``pdav design``.

Independent checks of the answer:

- the reduction to ``(a, gamma) = (Lambda / eta, gamma)``: the autodiff gain ``K`` at other
  points equals the bilinear form, and scaling ``Lambda`` and ``eta`` together leaves it;
- the spectral radius of a grid point two ways: the design's affine ZOH map against finite
  differences of the nonlinear one-sample map (:func:`exact_jacobian_fd`, the sampled loop
  integrated by RKMK4) at points of each family;
- the decay of the designed gains: a 0.1-degree step simulated by the nonlinear sampled loop
  decays at the predicted worst-case rate (within 5 %), and the manoeuvre converges at each
  family's worst value;
- the infeasible answer: no gains at 1 kHz with a 0.2 ms delay (+0.1 ms, 6 dB, 20 %), and
  the minimum rate it reports is the feasibility boundary (feasible there, not 2 % below).
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from _cli import run_pdav

from pdav.analysis.robustness.design import _best_sigma, design
from pdav.analysis.robustness.design_confirm import at_point
from pdav.analysis.robustness.gain_design import design_problem, gain_basis
from pdav.analysis.sampled.sampled_map import LoopPoint, controller_gain, exact_jacobian_fd, loop_point
from pdav.analysis.sampled.zoh import spectral_radius
from pdav.errors import ScenarioError
from pdav.io.scenario import load_scenario, parse_scenario
from pdav.model.design_spec import DesignSpec
from pdav.model.params import Gains

SPEC = {"gain_margin_db": 6.0, "delay_margin_s": 5e-5, "inertia_uncertainty": 0.2}


def paper_at(fs: float, delay: float = 0.0, spec: dict | None = None):
    return parse_scenario({"implementation": {"sample_rate": fs, "delay": delay}, "design": spec or SPEC})


@pytest.fixture(scope="module")
def five_khz():
    return design(paper_at(5000.0))


def test_the_gain_depends_on_a_and_gamma_bilinearly():
    sc = paper_at(5000.0)
    K0, Ka, Kg, Kag = gain_basis(sc, 1000.0)
    rng = np.random.default_rng(3)
    for _ in range(3):
        a, g, eta = rng.uniform(10, 5000), rng.uniform(10, 5000), rng.uniform(1e3, 1e5)
        gains = Gains(Lambda=a * eta, eta=eta, gamma=g)
        K = controller_gain(LoopPoint(dataclasses.replace(sc, gains=gains), 1000.0, 1.0))
        np.testing.assert_allclose(
            K0 + a * Ka + g * Kg + a * g * Kag, K, rtol=0, atol=1e-12 * np.abs(K).max()
        )


def test_spectral_radius_two_ways_at_each_family(five_khz):
    """The design's linear map against finite differences of the nonlinear one-sample map."""
    sc = dataclasses.replace(paper_at(5000.0), gains=five_khz.gains)
    prob = design_problem(sc)
    a, g = five_khz.gains.Lambda / five_khz.gains.eta, five_khz.gains.gamma
    radii = prob.radii(np.array(a), np.array(g))
    for kind in ("gain", "delay", "inertia"):
        i = max((j for j, p in enumerate(prob.points) if p.kind == kind), key=lambda j: radii[j])
        M = exact_jacobian_fd(loop_point(at_point(sc, prob.points[i])))
        assert spectral_radius(M) == pytest.approx(radii[i], rel=1e-6), kind


def test_paper_vehicle_at_5_khz(five_khz):
    d = five_khz.to_dict()
    assert d["feasible"] and not d["optimum_on_boundary"]
    # robust gains several times faster than the paper's under the same spec
    assert d["scenario_feasible"] and d["decay_rate"] > 3 * d["scenario_decay_rate"]
    assert d["gains"]["eta"] == 12000.0  # eta kept, Lambda = a eta
    assert d["gains"]["Lambda"] == pytest.approx(d["a"] * 12000.0)
    assert d["worst_case"]["kind"] in ("gain", "delay", "inertia") and d["worst_case"]["spectral_radius"] < 1
    assert d["decay_rate"] == pytest.approx(-math.log(d["worst_case"]["spectral_radius"]) * 5000.0)
    # the optimum to 1 %: no point of a fine grid around it is 1 % better
    prob = design_problem(paper_at(5000.0))
    g_opt = d["gains"]["gamma"]
    aa, gg = np.meshgrid(
        np.geomspace(d["a"] / 1.3, d["a"] * 1.3, 25), np.geomspace(g_opt / 1.3, g_opt * 1.3, 25)
    )
    assert np.nanmax(prob.decay(aa, gg)[0]) <= 1.01 * d["decay_rate"]
    # the feasible set is a sliver of the plane searched
    share = float(np.mean(five_khz.plane[2] > 0))
    assert 0.0 < share < 0.2
    # the minimum rate is below 5 kHz and is the boundary
    fmin = d["min_feasible_sample_rate_hz"]
    assert 1000.0 < fmin < 5000.0
    assert _best_sigma(paper_at(fmin), fmin, DesignSpec(**SPEC)) > 0
    assert _best_sigma(paper_at(fmin), 0.98 * fmin, DesignSpec(**SPEC)) <= 0


def test_designed_gains_confirmed_by_the_nonlinear_loop(five_khz):
    c = five_khz.confirmation
    assert c is not None and c.converged
    assert c.measured_decay_rate == pytest.approx(c.predicted_decay_rate, rel=0.05)
    assert c.predicted_decay_rate == pytest.approx(five_khz.decay_rate)
    assert 0.1 < c.peak_torque < 0.3  # the manoeuvre's torque (Fig. 2: about 0.2 N m)


def test_no_gains_at_1_khz_with_a_0_2_ms_delay():
    sc = paper_at(1000.0, 2e-4, {"gain_margin_db": 6.0, "delay_margin_s": 1e-4, "inertia_uncertainty": 0.2})
    d = design(sc, confirm=False).to_dict()
    assert not d["feasible"] and d["decay_rate"] < 0 and d["confirmation"] is None
    assert not d["scenario_feasible"] and d["scenario_decay_rate"] is None
    fmin = d["min_feasible_sample_rate_hz"]
    assert fmin is not None and fmin > 1000.0
    spec = DesignSpec(gain_margin_db=6.0, delay_margin_s=1e-4, inertia_uncertainty=0.2)
    assert _best_sigma(sc, fmin, spec) > 0 >= _best_sigma(sc, fmin / 1.02, spec)
    assert "nan" not in json.dumps(d).lower()


def test_design_spec_validation():
    for bad, word in (
        ({"gain_margin_db": -1}, "zero or positive"),
        ({"inertia_uncertainty": 1.0}, "below 1"),
    ):
        with pytest.raises(ScenarioError, match=word):
            parse_scenario({"design": bad})
    with pytest.raises(ScenarioError, match="unknown key"):
        parse_scenario({"design": {"margin": 1}})


def test_cli_design_on_a_slow_heavy_head(tmp_path):
    """A radar head far from the paper's: 0.05 kg m^2, 60 rad/s, 200 Hz, 1 ms of delay."""
    f = tmp_path / "radar.toml"
    f.write_text(
        "[plant]\ninertia = [[0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [0.0, 0.0, 0.08]]\n"
        'inertia_about = "centre_of_mass"\nmass = 8.0\narm = 0.05\n'
        "[gains]\nLambda = 400.0\neta = 20.0\ngamma = 10.0\n"
        "[reference]\nspin = 60.0\nhold = 0.5\n"
        "segments = [{axis = [1, 0, 0], angle_deg = 20, duration = 1.0}]\n"
        "[integrator]\nstep = 1e-4\nsample_rate = 1000.0\n"
        "[implementation]\nsample_rate = 200.0\ndelay = 1e-3\n"
        "[design]\ngain_margin_db = 6\ndelay_margin_s = 1e-3\ninertia_uncertainty = 0.2\n"
    )
    out = tmp_path / "d"
    r = run_pdav("design", "--scenario", str(f), "--out", str(out), "--no-check", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["feasible"] and d["decay_rate"] > 0 and not d["optimum_on_boundary"]
    assert sorted(d["files"]) == [
        "design.json",
        "design.nc",
        "design.toml",
        "design_plane.png",
        "design_rates.png",
    ]
    again = load_scenario(out / "design.toml")
    assert again.gains.gamma == pytest.approx(d["gains"]["gamma"]) and again.gains.eta == 20.0
    assert "nan" not in r.stdout.lower()
    # no [implementation]: one line, exit 2
    r = run_pdav("design")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "implementation" in r.stderr
