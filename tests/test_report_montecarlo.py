"""The report's Monte Carlo section: present for a scenario with [dispersions], its numbers
the campaign's, cached by the campaign's digest."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

CAMPAIGN = """
[campaign]
samples = 6
seed = 5
chunk_samples = 3
duration = 0.05
steps_per_sample = 10

[implementation]
sample_rate = 4000.0

[actuator]
torque_limit = [0.3, 0.3, 0.3]

[dispersions]
"plant.inertia_moments" = { distribution = "normal", std = 0.02, apply = "relative" }

[specification]
max_pointing_error_percent = 3e-4
"""


@pytest.fixture()
def campaign_file(tmp_path: Path) -> Path:
    p = tmp_path / "camp.toml"
    p.write_text(CAMPAIGN)
    return p


def test_reproduce_on_a_campaign_adds_the_section_and_its_numbers_are_the_campaigns(
    campaign_file, tmp_path, monkeypatch
):
    from typer.testing import CliRunner

    import pdav.report.studies as studies
    from pdav.analysis.robustness.campaign import load_campaign
    from pdav.analysis.robustness.montecarlo import run_montecarlo
    from pdav.cli import app
    from pdav.io.output import dumps_json

    monkeypatch.setattr(studies, "studies_for", lambda sc: {})  # only the campaign's section: seconds
    out = tmp_path / "rep"
    r = CliRunner().invoke(app, ["reproduce", "--scenario", str(campaign_file), "--out", str(out)])
    assert r.exit_code == 0, r.output
    summary = json.loads((out / "summary.json").read_text())
    direct = json.loads(dumps_json(run_montecarlo(load_campaign(campaign_file)).to_dict()))  # as written
    mc = summary["montecarlo"]
    assert mc["samples"] == 6 and mc["seed"] == 5
    assert mc["probability_meeting_spec"] == direct["probability_meeting_spec"]
    assert mc["confidence_interval"] == direct["confidence_interval"]
    assert mc["metrics"] == direct["metrics"]
    html = (out / "report.html").read_text()
    assert "Monte Carlo robustness" in html
    worst = sorted(p.name for p in out.glob("montecarlo_worst_*.toml"))
    assert worst and all(w in html for w in worst)
    # the summary names the files the report wrote, not the CLI's worst/ folder
    assert sorted(w["file"] for w in mc["worst"]) == worst
    # a rerun reuses it; another seed is another campaign: recomputed
    r = CliRunner().invoke(app, ["reproduce", "--scenario", str(campaign_file), "--out", str(out)])
    assert json.loads((out / "summary.json").read_text())["cached"] == {"montecarlo": True}
    campaign_file.write_text(CAMPAIGN.replace("seed = 5", "seed = 6"))
    r = CliRunner().invoke(app, ["reproduce", "--scenario", str(campaign_file), "--out", str(out)])
    assert r.exit_code == 0, r.output
    again = json.loads((out / "summary.json").read_text())
    assert again["cached"] == {"montecarlo": False} and again["montecarlo"]["seed"] == 6


def test_a_plain_scenario_has_no_monte_carlo_section(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    import pdav.report.studies as studies
    from pdav.cli import app

    monkeypatch.setattr(studies, "STUDIES", {})
    out = tmp_path / "rep"
    r = CliRunner().invoke(app, ["reproduce", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert "montecarlo" not in json.loads((out / "summary.json").read_text())


def test_the_cache_key_names_the_campaign_file(campaign_file):
    # the section's text names the file: the same campaign under another name is another entry
    from pdav.analysis.robustness.campaign import load_campaign
    from pdav.report.montecarlo_study import campaign_study

    camp = load_campaign(campaign_file)
    assert campaign_study(camp, "a.toml").cache_salt != campaign_study(camp, "b.toml").cache_salt
