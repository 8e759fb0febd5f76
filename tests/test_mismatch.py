"""Model mismatch (pdav.model.mismatch): the [mismatch] scenario section, the exact harmonic split
of the required torque, and the analytic torque lines against simulations at two spins."""

import dataclasses

import numpy as np
import pytest

from pdav.analysis.tracking import torque_lines as mm
from pdav.analysis.tracking.actuator import with_spin_and_duration
from pdav.errors import ParameterError, ScenarioError
from pdav.integrate.simulate import simulate
from pdav.io.scenario import load_scenario, paper_scenario
from pdav.model.params import Plant

MISMATCH = mm.Mismatch(inertia_error=0.1, asymmetry_error=-1.0, arm_offset=0.01)


def _short(spin):
    sc = with_spin_and_duration(paper_scenario(), spin=spin, duration=0.5)
    return dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, hold=0.1))


def test_model_plant():
    p = Plant()
    J = p.J
    m = mm.model_plant(p, MISMATCH)
    jbar = 0.5 * (J[0, 0] + J[1, 1])
    assert np.allclose(m.J[:2, :2], 1.1 * jbar * np.eye(2), rtol=0, atol=1e-20)
    assert m.J[2, 2] == pytest.approx(1.1 * J[2, 2])
    assert m.arm == pytest.approx(p.arm + 0.01)
    same = mm.model_plant(p, mm.Mismatch(asymmetry_error=0.0))
    assert np.allclose(same.J, J, rtol=1e-15, atol=0)
    jb, kappa, j33 = mm.inplane_asymmetry(J)
    assert kappa == pytest.approx(complex(0.5 * (3.612e-5 - 8.709e-5), 0.762e-5))
    with pytest.raises(ParameterError):
        mm.Mismatch(inertia_error=-1.0)
    with pytest.raises(ParameterError):
        mm.model_plant(p, mm.Mismatch(asymmetry_error=5.0))  # asymmetry beyond positive definite


def test_scenario_mismatch_section(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text("[mismatch]\ninertia_error = 0.1\nasymmetry_error = -1.0\narm_offset = 0.01\n")
    sc = load_scenario(f)
    assert sc.controller_model == mm.model_plant(sc.plant, MISMATCH)
    assert sc.plant == paper_scenario().plant
    f.write_text("[mismatch]\ninertia_error = 0.1\n[controller_model]\nmass = 0.1\n")
    with pytest.raises(ScenarioError, match="cannot both"):
        load_scenario(f)
    f.write_text("[mismatch]\ninertia_err = 0.1\n")
    with pytest.raises(ScenarioError, match="unknown key"):
        load_scenario(f)
    f.write_text("[mismatch]\ninertia_error = -2\n")
    with pytest.raises(ScenarioError, match="inertia_error"):
        load_scenario(f)


def test_harmonic_split_is_exact():
    sc = _short(1000.0)
    t = np.linspace(0.0, 1.1, 2001)
    p = mm.predict_torque(sc, t)
    J = sc.plant.J
    _, kappa, j33 = mm.inplane_asymmetry(J)
    m = mm.ideal_motion(sc, t)
    scale = np.abs(p.u).max()
    assert np.abs(p.u[:, 0] + 1j * p.u[:, 1] - (p.co + p.counter)).max() <= 1e-12 * scale
    w = m.omega[:, 0] + 1j * m.omega[:, 1]
    u3 = np.imag(kappa * np.conj(w) ** 2) + j33 * m.omega_dot[:, 2]
    assert np.abs(p.u[:, 2] - u3).max() <= 1e-12 * scale
    # the consistent reference keeps the spin: omega_3 = omega_d, so psi_dot = omega_d
    assert np.allclose(m.omega[:, 2], 1000.0, rtol=1e-12)


@pytest.fixture(scope="module", params=[(1000.0, False), (600.0, False), (1000.0, True), (600.0, True)],
                ids=["1000", "600", "1000-mismatch", "600-mismatch"])  # fmt: skip
def run(request):
    spin, mism = request.param
    sc = _short(spin)
    if mism:
        sc = mm.apply_mismatch(sc, MISMATCH)
    res = simulate(sc)
    return spin, mism, res, mm.compare_with_simulation(res).to_dict()


def test_torque_lines_against_simulation(run):
    spin, mism, res, cmp = run
    for name, line in cmp["lines"].items():
        df = line["resolution_hz"]
        carrier = spin / (2 * np.pi) * (2 if name == "u3" else 1)
        assert line["carrier_hz"] == pytest.approx(carrier)
        for (fp, ap), (fm, am) in zip(line["predicted"], line["measured"], strict=True):
            # the same lines, at the same interpolated frequency to within a bin ...
            assert abs(fp - fm) < df, (name, fp, fm, df)
            # ... and the same amplitude to 10 % (measured: <= 0.5 % for u1, u2, with and
            # without mismatch; <= 1 % for u3 with a perfect model). Not asserted: u3 with a
            # mismatched model under the paper's literal reference, whose spin-loop drive the
            # first-order response leaves out (predicted 6.6e-4 N m, simulated 4.2e-4 at 1000
            # rad/s; 4.7e-4 and 1.0e-4 at 600 rad/s; see docs/frequency.md)
            if not (mism and name == "u3"):
                assert am == pytest.approx(ap, rel=0.1), (name, ap, am)
        # lines straddle the analytic carrier: the manoeuvre's envelope splits them
        fs = sorted(f for f, _ in line["measured"])
        assert fs[0] < carrier < fs[1]


def test_peak_torque_against_simulation(run):
    spin, mism, res, cmp = run
    pk, comp = cmp["peak_torque"], cmp["peak_torque_components"]
    assert pk["predicted"] == pytest.approx(pk["simulated"], rel=2e-3)
    assert np.allclose(comp["predicted"][:2], comp["simulated"][:2], rtol=5e-3)
    if not mism:
        assert comp["predicted"][2] == pytest.approx(comp["simulated"][2], rel=5e-3)
        assert cmp["mismatch_response_poles"] is None
    else:
        # the model error costs torque that exact tracking alone does not predict
        assert pk["simulated"] > 1.05 * cmp["exact_tracking"]["peak_torque"]
        # the error system settles, but for one zero pole: eq:u regulates the spin rate, not
        # the spin phase phi_3, which integrates any axial model error
        re = np.sort(np.real(cmp["mismatch_response_poles"]))
        assert np.all(re[:-1] < -100.0) and abs(re[-1]) < 1e-9
