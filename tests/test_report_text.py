"""The report's words for a scenario: differences from the paper, banners, parameters,
the scenario file and the "Shown by" commands; one cheap study on a short paper scenario."""

import dataclasses

import pytest

from pdav.io.scenario import load_scenario, paper_scenario
from pdav.model.params import Gains, Plant
from pdav.report.model import bound
from pdav.report.scenario_text import (
    Commands,
    banner,
    describe_manoeuvre,
    differences,
    paper_applies,
    parameter_rows,
    scenario_toml,
)


def short_paper() -> "object":
    sc = paper_scenario()
    return dataclasses.replace(sc, reference=sc.reference.with_segment_duration(0.3))


def test_the_papers_scenario_differs_in_nothing():
    sc = paper_scenario()
    assert differences(sc) == ()
    assert banner(sc, ["tracking", "linearization"]) == ""
    assert Commands.for_scenario(sc, "scenario.toml")("simulate", "--json") == "pdav simulate --json"
    assert "90 deg about E1 (2 s), then 90 deg about E3 (2 s)" in describe_manoeuvre(sc)


def test_differences_name_what_differs_and_what_it_affects():
    sc = short_paper()
    assert differences(sc) == ("manoeuvre",)
    # the linearization does not depend on the manoeuvre, the tracking run does
    assert paper_applies(sc, "linearization") and not paper_applies(sc, "tracking")
    assert "manoeuvre differs" in banner(sc, ["tracking", "linearization"])
    other = dataclasses.replace(sc, gains=Gains(gamma=400.0), plant=Plant(mass=0.1))
    assert differences(other) == ("plant", "gains", "manoeuvre")
    assert not paper_applies(other, "linearization")
    cmd = Commands.for_scenario(other, "scenario.toml")
    assert cmd("manifold", "--method", "true", "--json") == (
        "pdav manifold --scenario scenario.toml --method true --json"
    )


def test_parameters_have_units_and_the_scenario_file_reads_back(tmp_path):
    sc = dataclasses.replace(short_paper(), controller_model=Plant(mass=0.07))
    rows = parameter_rows(sc)
    assert all(len(r) == 4 for r in rows)
    units = {name: unit for _, name, _, unit in rows}
    assert units["spin omega_d"] == "rad/s" and units["step h"] == "s" and units["Lambda"] == "1/s^2"
    assert any(g == "controller model" and "0.07" in v for g, _, v, _ in rows)
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_toml(sc))
    assert load_scenario(path) == sc


def test_a_bound_is_met_or_exceeded_not_a_signed_difference():
    assert bound(8e-5, 4.9e-5).startswith("meets the bound")
    assert bound(6e-3, 7e-3).startswith("exceeds the bound")


def test_frequency_study_compares_only_what_the_scenario_shares_with_the_paper(tmp_path):
    """Short segments: the estimate (gains, spin) is the paper's, the measured lines are not."""
    from pdav.report.studies import frequency_study

    sec = frequency_study(short_paper(), tmp_path)
    rows = {r.quantity.split(",")[0]: r for r in sec.rows}
    est = next(r for q, r in rows.items() if q.startswith("f_n"))
    assert est.paper == "319.18 Hz" and est.difference
    line = next(r for q, r in rows.items() if q.startswith("line at"))
    assert line.paper == ""  # the tracking run differs: no paper value beside it
    assert "manoeuvre" in sec.banner
    assert all("--scenario scenario.toml" in f.command for f in sec.findings)


@pytest.mark.parametrize("name", ["rk4", "rkmk4", "lgvi"])
def test_one_integrator_vocabulary(name):
    from pdav.model.params import integrator_name

    assert integrator_name(name) in ("rkmk4", "lgvi")
    with pytest.raises(Exception, match="must be one of"):
        integrator_name("euler")


def test_hardware_sections_are_listed_and_read_back(tmp_path):
    """The "Shown by" commands read scenario.toml: a scenario with [implementation],
    [actuator] and [sensors] must come back whole (an integer seed stays an integer)."""
    from pdav.model.implementation import Actuator, Implementation, Sensors

    sc = dataclasses.replace(
        short_paper(),
        implementation=Implementation(sample_rate=4000.0, delay=5e-5),
        actuator=Actuator(torque_limit=(0.3, 0.3, 0.1), bandwidth_hz=1000.0),
        sensors=Sensors(gyro_noise_density=1e-4, gyro_range=35.0, seed=3),
    )
    path = tmp_path / "scenario.toml"
    path.write_text(scenario_toml(sc))
    assert load_scenario(path) == sc
    rows = {(g, name): (v, unit) for g, name, v, unit in parameter_rows(sc)}
    assert rows[("implementation", "sample rate (zero-order hold)")] == ("4000", "Hz")
    assert rows[("actuator", "torque limit per axis")] == ("(0.3, 0.3, 0.1)", "N m")
    assert rows[("sensors", "noise seed")] == ("3", "")
    assert not any(g in ("implementation", "actuator", "sensors") for g, *_ in parameter_rows(short_paper()))


def test_the_header_names_the_file_and_the_table_marks_its_defaults(tmp_path):
    # issue 25: a scenario that set only the inertia silently got the paper's mass and arm
    from pdav.io.scenario import scenario_source
    from pdav.report import Section, reproduce

    f = tmp_path / "mine.toml"
    f.write_text("[plant]\ninertia = [[4e-5, 0, 0], [0, 9e-5, 0], [0, 0, 6e-5]]\nmass = 0.05\n")
    src = scenario_source(f)
    assert (
        src.defaulted("plant", "arm") and not src.defaulted("plant", "mass") and src.defaulted("gains", "eta")
    )
    rows = {(g, n): v for g, n, v, _ in parameter_rows(load_scenario(f), src)}
    assert rows[("plant", "mass m")] == "0.05"
    assert rows[("plant", "arm d (pivot to centre of mass along e3)")] == "0.01 (default: not in the file)"
    # the embedded paper scenario is all its own values: nothing marked
    assert not any("default" in r[2] for r in parameter_rows(paper_scenario(), scenario_source(None)))

    def tiny(sc, out):
        return Section("tiny", "tiny", "", {"x": 1})

    res = reproduce(load_scenario(f), tmp_path / "rep", {"tiny": tiny}, use_cache=False, source=src)
    html = (res.out / "report.html").read_text()
    assert "scenario file" in html and "mine.toml" in html and "(default: not in the file)" in html
