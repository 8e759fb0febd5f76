"""Scenario files: the embedded paper scenario, defaults, and clear errors."""

import pytest

from pdav import Gains, Plant, Scenario, ScenarioError
from pdav.io.scenario import load_scenario, paper_scenario, parse_scenario, scenario_digest


def test_paper_file_equals_the_defaults():
    sc = paper_scenario()
    assert sc.plant == Plant() and sc.gains == Gains()
    assert sc.reference == Scenario().reference
    assert sc.initial.omega == (0.0, 0.0, 1000.0)
    assert sc.controller_model is None and sc.controller_plant is sc.plant


def test_missing_sections_take_the_papers_values(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text('[gains]\neta = 1e4\n[reference]\nkind = "consistent"\n')
    sc = load_scenario(p)
    assert sc.gains == Gains(eta=1e4)
    assert sc.reference.kind == "consistent" and sc.reference.spin == 1000.0
    assert sc.plant == Plant()


def test_controller_model_defaults_to_the_plant_keys():
    sc = parse_scenario({"plant": {"mass": 0.07}, "controller_model": {"arm": 0.015}})
    assert sc.controller_plant.mass == 0.07 and sc.controller_plant.arm == 0.015
    assert sc.plant.arm == 0.01


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[plant]\nmas = 1.0\n", r"\[plant\] unknown key 'mas'"),
        ("[plnt]\nmass = 1.0\n", r"unknown section \[plnt\]"),
        ('[gains]\neta = "big"\n', r"\[gains\] eta = 'big': must be a number"),
        ("[gains]\neta = true\n", r"\[gains\] eta = True: must be a number"),
        ("[gains]\neta = -1.0\n", r"\[gains\] eta = -1.0: must be positive"),
        ("[gains\neta = 1.0\n", r"TOML syntax error.*line 1"),
        ("[reference]\nkind = 3\n", r"kind = 3: must be a string"),
        ("[reference]\nsegments = [{axis = [0, 0, 0]}]\n", r"segments\[0\].*nonzero"),
        ("[reference]\nsegments = [{axes = [1, 0, 0]}]\n", r"segments\[0\] unknown key 'axes'"),
        ("[integrator]\nstep = 3e-6\n", r"whole number of steps"),
    ],
)
def test_bad_files_name_the_problem(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(p)


def test_missing_file():
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario("/nonexistent/scenario.toml")


def test_digest_tracks_content():
    a = paper_scenario()
    b = parse_scenario({"gains": {"gamma": 400.0}})
    assert scenario_digest(a) == scenario_digest(paper_scenario())
    assert scenario_digest(a) != scenario_digest(b)
