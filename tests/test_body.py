"""A body that exists (issue 22): where the inertia is taken, and refusing what no body has.

The independent computation is the parallel-axis theorem written here in its general
form, ``J_P = J_com + m (|d|^2 I - d d^T)`` with ``d = arm e3`` (pdav writes the diagonal
form ``m d^2 diag(1, 1, 0)``), and the closed forms of the linear plant: at the desired
equilibrium, the torque enters the body-frame model as ``J_P^-1``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _cli import run_pdav

from pdav.analysis.linear.linear_model import linear_model
from pdav.analysis.robustness.campaign import _nominal
from pdav.analysis.sampled.zoh import body_plant_model
from pdav.errors import ParameterError, ScenarioError
from pdav.integrate.simulate import simulate
from pdav.io.scenario import parse_scenario, scenario_toml
from pdav.model import layout
from pdav.model.arrays import plant_arrays
from pdav.model.params import PAPER_INERTIA, Plant, Scenario, parallel_axis
from pdav.report.scenario_text import parameter_rows

# a CAD-style body far from the paper's: 0.3 kg, 4 cm out, an inclined in-plane axis
J_COM = np.array([[2.0e-4, 0.3e-4, 0.0], [0.3e-4, 2.6e-4, 0.0], [0.0, 0.0, 3.1e-4]])
MASS, ARM = 0.3, 0.04


def pivot_inertia(j_com: np.ndarray, mass: float, arm: float) -> np.ndarray:
    d = np.array([0.0, 0.0, arm])
    return j_com + mass * (d @ d * np.eye(3) - np.outer(d, d))


def cad_plant(**kw) -> Plant:
    return Plant(inertia=tuple(map(tuple, J_COM)), inertia_about="centre_of_mass", mass=MASS, arm=ARM, **kw)


def test_parallel_axis_is_the_general_theorem():
    for m, d in ((0.05, 0.02), (0.3, -0.04), (2.0, 0.5)):
        np.testing.assert_allclose(parallel_axis(m, d), pivot_inertia(np.zeros((3, 3)), m, d), rtol=0, atol=0)


def test_cad_inertia_becomes_the_pivot_inertia_everywhere():
    p = cad_plant()
    J_P = pivot_inertia(J_COM, MASS, ARM)
    np.testing.assert_allclose(p.J, J_P, rtol=1e-15)
    np.testing.assert_allclose(p.J_com, J_COM, rtol=1e-15)
    # the flat layout every backend reads (integrators, C export) holds J_P and its inverse
    arr = plant_arrays(p)
    np.testing.assert_allclose(np.asarray(arr.J), J_P, rtol=1e-15)
    at, size = layout.PLANT_SLOTS["inertia_inv"]
    np.testing.assert_allclose(
        np.asarray(arr.flat)[at : at + size].reshape(3, 3), np.linalg.inv(J_P), rtol=1e-12
    )
    # B of the body-frame linear models (the closed loop's plant input, and the open plant)
    sc = Scenario(plant=p)
    B = linear_model(sc, frame="body").B
    np.testing.assert_allclose(B[3:], np.linalg.inv(J_P), rtol=1e-12)
    np.testing.assert_allclose(B[:3], 0.0, atol=0)
    _, Bo = body_plant_model(p, spin=800.0)
    np.testing.assert_allclose(Bo[3:], np.linalg.inv(J_P), rtol=1e-12)


def test_the_same_body_either_way_gives_the_same_loop():
    """Given about the pivot or about the centre of mass, one body: one trajectory."""
    cad = cad_plant()
    piv = Plant(inertia=tuple(map(tuple, pivot_inertia(J_COM, MASS, ARM))), mass=MASS, arm=ARM)
    base = Scenario(plant=cad)
    a = simulate(base, duration=0.3)
    b = simulate(dataclasses.replace(base, plant=piv), duration=0.3)
    # the two J_P differ by rounding only; the trajectories by its growth over 0.3 s
    np.testing.assert_allclose(a.R, b.R, rtol=0, atol=1e-11)
    np.testing.assert_allclose(a.u, b.u, rtol=1e-9, atol=1e-12)
    assert np.abs(a.u).max() > 1e-3  # the manoeuvre really drives the body


def test_a_model_of_the_other_point_is_still_the_pivot_inertia():
    """A controller model given about the centre of mass compensates the pivot inertia."""
    sc = parse_scenario(
        {
            "plant": {"inertia": pivot_inertia(J_COM, MASS, ARM).tolist(), "mass": MASS, "arm": ARM},
            "controller_model": {"inertia": J_COM.tolist(), "inertia_about": "centre_of_mass"},
        }
    )
    np.testing.assert_allclose(sc.controller_plant.J, sc.plant.J, rtol=1e-14)
    assert sc.plant.inertia_about == "pivot"


def test_scenario_file_round_trip_and_report_rows():
    sc = Scenario(plant=cad_plant())
    import tomllib

    back = parse_scenario(tomllib.loads(scenario_toml(sc)))
    assert back.plant == sc.plant and back.plant.inertia_about == "centre_of_mass"
    rows = {(g, name): value for g, name, value, _ in parameter_rows(sc)}
    assert rows[("plant", "inertia taken about")] == "centre of mass"
    pivot = rows[("plant", "pivot inertia J_P = J + m d^2 diag(1, 1, 0)")]
    assert pivot.startswith("(0.00068")  # 2.0e-4 + 0.3 * 0.04^2 = 6.8e-4
    paper = {(g, name): value for g, name, value, _ in parameter_rows(Scenario())}
    assert paper[("plant", "inertia taken about")] == "pivot"


def test_monte_carlo_disperses_the_inertia_as_given():
    """The nominal principal moments are those of the inertia the scenario gives."""
    sc = Scenario(plant=cad_plant())
    np.testing.assert_allclose(_nominal(sc, "plant.inertia_moments"), np.linalg.eigvalsh(J_COM), rtol=1e-14)


@pytest.mark.parametrize(
    ("arm", "words"),
    [
        (0.05, ("m d^2 = 0.000125", "not positive definite", "over 3.123e-05")),  # the old paper scenario
        (0.0255, ("m d^2 = 3.25125e-05", "triangle inequality", "over 3.123e-05")),  # positive definite
    ],
)
def test_an_impossible_body_is_refused(arm, words):
    with pytest.raises(ParameterError) as e:
        Plant(inertia=PAPER_INERTIA, mass=0.05, arm=arm)
    text = str(e.value)
    for w in words:
        assert w in text, text
    assert "centre_of_mass" in text  # says how to fix it
    Plant(inertia=PAPER_INERTIA, mass=0.05, arm=0.02)  # the paper scenario's body exists


def test_paper_scenario_is_a_real_body():
    p = Scenario().plant
    assert p.inertia_about == "pivot"
    moments = np.linalg.eigvalsh(p.J_com)
    assert moments[0] > 0 and moments[2] <= moments[0] + moments[1]


def test_centre_of_mass_inertia_must_itself_be_real():
    with pytest.raises(ParameterError, match="triangle"):
        Plant(inertia=((1e-4, 0, 0), (0, 1e-4, 0), (0, 0, 3e-4)), inertia_about="centre_of_mass")
    with pytest.raises(ParameterError, match="inertia_about"):
        Plant(inertia_about="tip")  # type: ignore[arg-type]
    with pytest.raises(ScenarioError, match="must be a string"):
        parse_scenario({"plant": {"inertia_about": 1}})


def test_cli_refuses_an_impossible_body(tmp_path):
    f = tmp_path / "heavy.toml"
    f.write_text("[plant]\nmass = 0.05\narm = 0.05\n")
    r = run_pdav("simulate", "--scenario", str(f), "--out", str(tmp_path / "o"))
    assert r.returncode == 2, r.stderr
    lines = [x for x in r.stderr.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "m d^2" in lines[0] and "positive definite" in lines[0]
    assert not (tmp_path / "o").exists()
