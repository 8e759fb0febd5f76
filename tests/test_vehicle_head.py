"""A slow heavy sensor head through every command and the report (issue 25).

12 kg, J about 0.1 kg m^2 about its centre of mass 6 cm above the pivot, bearing friction,
40 rad/s, gains 12 to 50 times slower than the paper's, a 400 Hz loop with a 1 ms delay. The
paper's windows (0.045 s of backward flow, a 0.25 s basin, spins 200..2000 rad/s) showed
nothing for it: "after a median nan ms", "t = nan s", "0 of 24 converge"."""

from __future__ import annotations

import json
import re

import pytest
import xarray as xr
from _report_page import MAX_HTML_BYTES, check_in_chromium, page_text
from _vehicle import check_vehicle, run_vehicle

from pdav.io.scenario import load_scenario, scenario_to_dict

HEAD = """
[plant]
inertia = [[0.08, 0.0, 0.0], [0.0, 0.09, 0.0], [0.0, 0.0, 0.12]]
inertia_about = "centre_of_mass"
mass = 12.0
arm = 0.06
friction = [1e-3, 1e-3, 1e-3]
[gains]
Lambda = 1600.0
eta = 40.0
gamma = 40.0
[reference]
spin = 40.0
hold = 0.3
segments = [{axis = [1, 0, 0], angle_deg = 20, duration = 0.5}]
[integrator]
step = 2e-4
sample_rate = 500.0
[initial]
omega = [0.0, 0.0, 40.0]
[implementation]
sample_rate = 400.0
delay = 1e-3
"""


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    return run_vehicle(HEAD, tmp_path_factory.mktemp("head"))


def test_the_head_goes_through_every_command_and_the_report(head):
    check_vehicle(head)


# ------------------------------------------------------------------ the report's page
# (the head's report stands for any scenario of one's own: what its page says and holds)


def test_the_summary_and_the_scenario_file_echo_the_scenario(head):
    rep = head["report"]
    sc = load_scenario(rep.parent / "vehicle.toml")
    summary = json.loads((rep / "summary.json").read_text())
    for key in ("simulate", "linearize", "frequency", "manifold", "implementing", "design"):
        assert key in summary
    assert summary["scenario"] == json.loads(json.dumps(scenario_to_dict(sc)))
    # the scenario file the "Shown by" commands read gives back the same scenario
    assert load_scenario(rep / "scenario.toml") == sc
    # the run after the first reused every study (the rerun rewrote summary.json)
    assert summary["cached"] == dict.fromkeys(summary["cached"], True) and len(summary["cached"]) == 6


def test_the_text_speaks_of_this_scenario_not_the_papers(head):
    text = page_text(head["report"])
    # the scenario's own values are stated ...
    assert "spin omega_d = 40 rad/s" in text and "20 deg about E1 (0.5 s)" in text
    assert "Scenario parameters" in text and "(0.08, 0, 0); (0, 0.09, 0); (0, 0, 0.12) kg m^2" in text
    # ... and never the paper's manoeuvre, spin or bounds as this scenario's
    for paper_claim in ("1000 rad/s", "2 s each", "90 deg about", "below 8e-5 %", "within the paper"):
        assert paper_claim not in text, paper_claim
    # every command that shows a result reads this scenario
    commands = r"pdav (?:simulate|linearize|frequency|manifold|stability-sweep|sampling|basin)[^;]*"
    found = re.findall(commands, text)
    assert found and all("--scenario scenario.toml" in cmd for cmd in found)
    # the paper's columns are left out, with the reason
    assert "The paper's printed values are not shown" in text
    assert "DESIGN item" not in text


def test_every_png_is_in_the_page_and_the_page_is_small(head):
    rep = head["report"]
    page = (rep / "report.html").read_text()
    pngs = sorted(p.name for p in rep.glob("*.png"))
    assert sorted(re.findall(r"<img alt='([^']+)'", page)) == pngs
    assert (rep / "report.html").stat().st_size <= MAX_HTML_BYTES


def test_the_report_renders_in_chromium_offline(head):
    check_in_chromium(head["report"])


def test_the_heads_windows_are_its_own(head):
    rep = head["report"]
    m = json.loads((rep / "manifold.json").read_text())
    # 22.5 time constants 1/gamma backward from the saddle, as the paper's 0.045 s at 500 1/s
    assert m["antipodal"]["t_max"] == pytest.approx(0.045 * 500.0 / 40.0)
    assert m["antipodal"]["comparison"]["paper"]["median_time_leaving"] > 0.0
    with xr.open_dataset(rep / "flows_saddle.nc") as ds:  # every path drawn: finite, on S^2
        q = ds["q_backward"].values
    assert q.shape[0] == 10 and bool(((q**2).sum(-1) > 0.99).all())
    imp = json.loads((rep / "implementing.json").read_text())
    # the scaled horizon (0.25 s x 500 / 40) lets every attitude converge without a limit
    assert imp["torque_basin"]["horizon_s"] == pytest.approx(3.125)
    assert imp["torque_basin"]["fraction_converged_without_limit"] == 1.0


def test_equal_decay_rates_are_one_mode_in_the_stability_window():
    # Lambda/eta = gamma (this head): the two decay rates coincide up to rounding, and the
    # sweep's fit window, set by the gap between them, had become 8e7 s (the process aborted)
    import dataclasses

    from pdav.analysis.linear.stability import measurement_window
    from pdav.io.scenario import paper_scenario
    from pdav.model.equilibria import equilibrium
    from pdav.model.params import Gains

    sc = dataclasses.replace(paper_scenario(), gains=Gains(Lambda=1600.0, eta=40.0, gamma=40.0))
    for which in ("desired", "antipodal"):
        w = measurement_window([equilibrium(sc, which)])
        assert 0.0 < w.t_start < w.t_end < 1.0  # a few time constants 1/40 s, not 8e7 s


def test_a_frozen_crossing_on_a_grid_spin_is_refined():
    # this head's spin is its frozen threshold, sqrt(gamma Lambda/eta) = sqrt(40 * 40) = 40
    # rad/s, a spin of the report's grid: the refinement's bracket ended on the zero and
    # brentq refused it ("f(a) and f(b) must have different signs"), failing the report
    import dataclasses

    import numpy as np

    from pdav.analysis.summaries import stability_sweep_report
    from pdav.io.scenario import paper_scenario
    from pdav.model.params import Gains

    sc = dataclasses.replace(paper_scenario(), gains=Gains(Lambda=1600.0, eta=40.0, gamma=40.0))
    (crit,) = stability_sweep_report(sc, np.linspace(8.0, 80.0, 10).tolist()).critical_spins
    assert crit == pytest.approx(40.0, rel=1e-9)
