"""eq:freqest and its derivation (pdav.analysis.linear.frequency), the Hann peak interpolation, the measured
lines of a tracking run, and the `pdav frequency` / `pdav actuator-chart` commands."""

import dataclasses
import json
import math

import numpy as np
import pytest

from pdav.analysis.linear import frequency as fq
from pdav.analysis.tracking.actuator import with_spin_and_duration
from pdav.analysis.tracking.metrics import amplitude_spectrum, find_peaks
from pdav.cli import main
from pdav.integrate.simulate import simulate
from pdav.io.scenario import paper_scenario

SPINS = (1000.0, 600.0)


@pytest.fixture(scope="module")
def estimates():
    sc = paper_scenario()
    return {w: fq.nutation_estimate(sc, spin=w) for w in SPINS}


def _x0(seed=0):
    # an initial perturbation satisfying eq:constr at q = e3: xi_3 = 0
    rng = np.random.default_rng(seed)
    x = rng.normal(size=6) * np.array([1e-3, 1e-3, 0.0, 1.0, 1.0, 1.0])
    return x


def test_estimate_reproduces_paper(estimates):
    est = estimates[1000.0]
    # the paper prints lambda_1 = (-0.0141 + 1.0055i) e3 (4 decimals of the thousands)
    assert round(est.lambda_1.real / 1e3, 4) == -0.0141
    assert round(est.lambda_1.imag / 1e3, 4) == 1.0055
    # with mu_1 rounded as printed, eq:freqest gives 319.185...; the paper writes 319.18
    f_rounded = (1000.0 + 1.0055e3) / (2 * math.pi)
    assert f_rounded == pytest.approx(fq.PAPER_ESTIMATE_HZ, abs=0.01)
    # rounding mu_1 to 4 digits moves f_n by at most 0.05/(2 pi) Hz
    assert est.nutation_hz == pytest.approx(f_rounded, abs=0.05 / (2 * math.pi))
    assert est.precession_hz == est.nutation_hz
    # mu_1 - mu_2 = omega_d for the frozen A (its body-rate coordinates shift by the spin)
    assert est.mu_1 - est.mu_2 == pytest.approx(1000.0, rel=1e-9)


@pytest.mark.parametrize("spin", SPINS)
def test_rebuilt_solution_matches_expm(estimates, spin):
    eig = estimates[spin].eigen
    A = np.asarray(eig.A)
    x0 = _x0(1)
    t = np.linspace(0.0, 0.02, 201)
    full = fq.linear_solution_expm(A, x0, t)
    scale = np.abs(full).max()
    # conditioning of V and the SVD eigenvectors limit agreement to ~1e-10 of the largest entry
    for rebuilt in (fq.linear_solution_modal(eig, x0, t), fq.linear_solution_solreexp(eig, x0, t)):
        assert np.abs(rebuilt - full).max() <= 1e-8 * scale
    # eq:solreexp as printed omits exp(pi_k t): visibly wrong once the modes have decayed
    literal = fq.linear_solution_solreexp(eig, x0, t, literal=True)
    assert np.abs(literal - full).max() > 0.1 * scale
    # a_3 = 0 for x0 in the null space of C (eq:constr): lambda_3 = 0 does not partake
    assert abs(fq.modal_coefficients(eig, x0)[2]) <= 1e-12 * np.abs(x0).max()


@pytest.mark.parametrize("spin", SPINS)
def test_nutation_rate_approximations(estimates, spin):
    est = estimates[spin]
    eig = est.eigen
    x0 = _x0(2)
    t = np.linspace(0.0, 0.05, 2001)
    full = fq.nutation_rate(fq.linear_solution_expm(np.asarray(eig.A), x0, t), t, spin, psi0=0.3)
    scale = np.abs(full).max()
    inprec = fq.nutation_rate_inprecest(eig, x0, t, spin, psi0=0.3)
    assert np.abs(inprec - full).max() <= 1e-8 * scale  # eq:inprecest is exact for eq:mat
    slow = fq.nutation_rate_inprecest(eig, x0, t, spin, psi0=0.3, modes=(1,))
    # dropping the fast pair (pi_2 = -2569 at 1000 rad/s, -2312 at 600) costs exp(pi_2 t)
    late = t >= 0.01
    decay = math.exp(est.lambda_2.real * 0.01)
    assert np.abs(slow - full)[late].max() <= 10 * decay * scale + 1e-9 * scale
    tt = fq.two_tone(eig, x0, spin, psi0=0.3)
    corrected = fq.two_tone_signal(tt, t)
    assert np.abs(corrected - slow).max() <= 1e-9 * scale
    # the printed product-to-sum coefficients do not reproduce the k = 1 term: for the pure
    # slow mode with c_1 = (1 + i)/2 they put half of it on the wrong tone
    v1 = eig.eigenvectors[:, 0]
    x1 = (v1.real - v1.imag).real
    assert fq.modal_coefficients(eig, x1)[0] == pytest.approx(0.5 + 0.5j, abs=1e-9)
    tt1 = fq.two_tone(eig, x1, spin)
    slow1 = fq.nutation_rate_inprecest(eig, x1, t, spin, modes=(1,))
    amp1 = np.abs(slow1).max()
    assert np.abs(fq.two_tone_signal(tt1, t) - slow1).max() <= 1e-9 * amp1
    assert np.abs(fq.two_tone_signal(tt1, t, printed=True) - slow1).max() > 0.3 * amp1
    # v1 is circular (v1_5 = i v1_4): the omega_d - mu_1 tone vanishes
    assert tt.difference_amp <= 1e-8 * tt.sum_amp
    # and the spectrum of the linear theta_dot peaks at eq:freqest
    t2 = np.arange(20000) * 1e-5
    th = fq.nutation_rate_inprecest(eig, x0, t2, spin, modes=(1,))
    f, a = amplitude_spectrum(th, 1e5)
    pk = find_peaks(f, a, n=1)[0]
    assert pk.hz == pytest.approx(est.nutation_hz, abs=1e5 / len(t2))
    # the precession row (sin(theta) phi_dot) carries the same line: precession_hz
    x = fq.linear_solution_modal(eig, x0, t2)
    f, a = amplitude_spectrum(fq.precession_numerator(x, t2, spin), 1e5)
    assert find_peaks(f, a, n=1)[0].hz == pytest.approx(est.precession_hz, abs=1e5 / len(t2))


def test_hann_interpolation_resolves_below_a_bin():
    fs = 1e4
    t = np.arange(12345) / fs
    for f0 in (159.1549, 318.6454):
        f, a = amplitude_spectrum(0.7 * np.cos(2 * np.pi * f0 * t + 0.3), fs)
        hann = find_peaks(f, a, n=1)[0]
        para = find_peaks(f, a, n=1, method="parabolic")[0]
        df = fs / len(t)
        assert abs(hann.hz - f0) < 1e-3 * df
        assert hann.amplitude == pytest.approx(0.7, rel=1e-4)
        # the Hann three-bin ratio beats the log-parabola it replaces
        assert abs(hann.hz - f0) < abs(para.hz - f0)


@pytest.fixture(scope="module")
def short_run():
    sc = with_spin_and_duration(paper_scenario(), spin=1000.0, duration=0.5)
    sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, hold=0.1))
    res = simulate(sc)
    return res, fq.measure(res)


def test_measured_lines(short_run):
    res, spec = short_run
    spin_hz = 1000.0 / (2 * math.pi)
    rep = fq.paper_line_report(spec)
    # theta_dot as printed by eq:omegaeuler: nothing near 318.6454 Hz, also after high-pass
    for name in ("theta_dot", "theta_dot_highpass", "phi_dot", "omega1", "u1"):
        assert not rep[name]["present"], name
    # lines seen from the spinning body: omega_d/(2 pi) in omega_1, u1, u2 and 2 omega_d/(2 pi)
    # in u3, split by the manoeuvre's envelope into lines either side of the carrier
    for name, carrier in (("omega1", spin_hz), ("u1", spin_hz), ("u2", spin_hz), ("u3", 2 * spin_hz)):
        s = spec[name]
        top2 = sorted(p.hz for p in s.peaks[:2])
        assert top2[0] < carrier < top2[1], name
        assert top2[1] - top2[0] < 5 * s.resolution_hz, name
    # theta_dot with psi's sign reversed is Re(W exp(-2 i psi)): its strongest line sits
    # within a few bins of 2 omega_d/(2 pi) (the window starts mid-manoeuvre, at theta = 5 deg)
    s = spec["theta_dot_psi_reversed"]
    assert abs(s.peaks[0].hz - 2 * spin_hz) < 3 * s.resolution_hz
    assert s.peaks[0].amplitude > 1e6 * spec["theta_dot"].amplitude_at(2 * spin_hz)
    fs = res.scenario.integrator.sample_rate
    assert spec["u1"].resolution_hz == pytest.approx(fs / len(res.t))


def _short_toml(tmp_path, extra=""):
    p = tmp_path / "short.toml"
    p.write_text(
        "[reference]\nhold = 0.05\nsegments = [{axis = [1, 0, 0], angle_deg = 90, duration = 0.3},"
        " {axis = [0, 0, 1], angle_deg = 90, duration = 0.3}]\n" + extra
    )
    return p


def test_cli_frequency_json(tmp_path, capsys):
    main(["frequency", "--scenario", str(_short_toml(tmp_path)), "--omega-d", "800", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert set(d["estimate_hz"]) == {"nutation", "precession"}
    assert d["estimate"]["omega_d"] == 800.0
    der = d["derivation_vs_expm"]
    assert der["eq:solre"] < 1e-8 and der["eq:inprecest"] < 1e-8 and der["two_tone_corrected"] < 1e-8
    assert der["eq:solreexp_as_printed"] > 0.1
    for name in ("theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3"):
        m = d["measured"][name]
        assert m["resolution_hz"] > 0
        amps = [p["amplitude"] for p in m["peaks"]]
        assert amps == sorted(amps, reverse=True) and all({"hz", "amplitude"} <= set(p) for p in m["peaks"])
        # the body rates and the torque carry the spin line; the Euler rates of a short run may
        # show none above their floor (only maxima 10x above their surroundings count)
        if name in ("omega1", "omega2", "u1", "u2"):
            assert m["peaks"], name
    assert len(d["actuator"]["peak_torque_components"]) == 3
    assert d["actuator"]["peak_torque"] > 0
    assert "318.6454" not in json.dumps(d["estimate_hz"])  # the estimate is computed, not copied


def test_cli_bad_input(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["frequency", "--omega-d", "-5"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--omega-d" in err
    with pytest.raises(SystemExit) as e:
        main(["actuator-chart", "--spins", "600,abc", "--out", str(tmp_path / "x")])
    assert e.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "x").exists()


def test_cli_actuator_chart(tmp_path, capsys):
    out = tmp_path / "act"
    main(["actuator-chart", "--scenario", str(_short_toml(tmp_path)), "--durations", "0.2,0.4",
          "--spins", "600,1000", "--out", str(out), "--json"])  # fmt: skip
    d = json.loads(capsys.readouterr().out)
    names = {p.name for p in out.iterdir()}
    assert {"actuator_demand.png", "actuator_demand.csv", "actuator_demand.nc"} <= names
    rows = (out / "actuator_demand.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 4
    peak = np.array(d["peak_torque"])
    # shorter segments and faster spins need more torque (gyroscopic J33 omega_d W dominates)
    assert peak[0, 1] > peak[1, 1] and peak[0, 1] > peak[0, 0]
    assert np.allclose(d["predicted_peak_torque"], peak, rtol=0.02)
