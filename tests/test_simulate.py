"""The paper's tracking case (Sec. IV, Fig. 2): its three reported figures and convergence."""

import dataclasses

import numpy as np
import pytest

from pdav import Integrator
from pdav.analysis.tracking.metrics import amplitude_spectrum, find_peaks, spectra, tracking_summary
from pdav.integrate.simulate import simulate
from pdav.io.scenario import paper_scenario


@pytest.fixture(scope="module")
def paper_run():
    res = simulate(paper_scenario())
    return res, tracking_summary(res).to_dict()


def test_papers_reported_figures(paper_run):
    _, s = paper_run
    # Fig. 2: Psi% below 8e-5 %, spin error below 6e-3 rad/s, torque up to about 0.2 N m
    assert 1e-5 < s["max_pointing_error_percent"] < 8e-5
    assert 1e-3 < s["max_spin_error"] < 6e-3
    assert 0.15 < s["max_torque"] < 0.25
    assert s["orthogonality_error"] < 1e-12
    assert s["steps"] == 900_000 and s["step"] == 5e-6 and s["duration"] == pytest.approx(4.5)


def test_the_figures_are_converged_in_the_step(paper_run):
    """At twice the step the figures agree to 1e-6, except for what a maximum over the steps
    misses: |u| oscillates at the spin (the torque turns in the body), so its peak falls
    between two steps of h by up to h^2 max|d2|u|/dt2| / 8 (about 1e-5 of it at h = 10 us),
    whatever the integrator's accuracy. That bound is measured here from |u| at every step
    of 5 us around the peak."""
    _, fine = paper_run
    sc = paper_scenario()
    coarse_run = simulate(dataclasses.replace(sc, integrator=Integrator(step=1e-5)))
    coarse = tracking_summary(coarse_run).to_dict()
    for key in ("max_pointing_error_percent", "max_spin_error"):
        assert coarse[key] == pytest.approx(fine[key], rel=1e-6), key
    t_peak = coarse_run.t[np.argmax(coarse_run.step_max[:, 5])]  # the end of the peak's interval
    every_step = Integrator(step=5e-6, sample_rate=2e5)
    near = simulate(dataclasses.replace(sc, integrator=every_step), duration=t_peak)
    u = np.linalg.norm(near.u[-21:], axis=1)  # every step of the last 100 us
    curvature = np.abs(np.diff(u, 2)).max() / 5e-6**2  # N m / s^2
    missed = (1e-5) ** 2 * curvature / 8
    assert 1e-9 < missed < 1e-4 * fine["max_torque"]
    assert abs(coarse["max_torque"] - fine["max_torque"]) <= 1e-6 * fine["max_torque"] + missed


def test_consistent_reference_tracks_to_the_floor():
    sc = paper_scenario()
    sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, kind="consistent"))
    s = tracking_summary(simulate(sc)).to_dict()
    assert s["max_pointing_error_percent"] < 1e-7
    assert s["max_spin_error"] < 1e-6


def test_sampled_record_is_consistent(paper_run):
    res, s = paper_run
    assert res.t.shape == (45_001,) and res.R.shape == (45_001, 3, 3)
    # per-step maxima bound the sampled values
    assert s["max_pointing_error_percent"] >= 100 * res.Psi.max() / 2
    assert s["max_torque"] >= np.linalg.norm(res.u, axis=1).max()
    assert np.allclose(res.q, res.R[:, :, 2])
    assert set(s["spectra"]) == {"theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3"}


def test_spectrum_amplitude_and_peak_interpolation():
    fs, n = 1000.0, 4000  # bin width 0.25 Hz
    t = np.arange(n) / fs
    # on a bin, the Hann-normalised amplitude is exact
    f, a = amplitude_spectrum(0.3 * np.sin(2 * np.pi * 123.25 * t), fs)
    assert find_peaks(f, a, n=1)[0].amplitude == pytest.approx(0.3, rel=1e-3)
    # half a bin off, the interpolated frequency is still within 5 % of a bin
    x = 0.3 * np.sin(2 * np.pi * 123.37 * t) + 0.05 * np.cos(2 * np.pi * 40.1 * t)
    f, a = amplitude_spectrum(x, fs)
    peaks = find_peaks(f, a, n=2)
    assert peaks[0].hz == pytest.approx(123.37, abs=0.05 * fs / n)
    assert peaks[1].hz == pytest.approx(40.1, abs=0.05 * fs / n)


def test_body_spectra_show_the_spin_line(paper_run):
    # the pointing frame's motion seen from a body spinning at omega_d appears at omega_d/(2 pi)
    res, _ = paper_run
    spec = spectra(res)
    f_spin = 1000.0 / (2 * np.pi)
    for name in ("omega1", "omega2", "u1", "u2"):
        assert abs(spec[name].peaks[0].hz - f_spin) < 3 * spec[name].resolution_hz, name
