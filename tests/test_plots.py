"""Figures: they build (Agg), carry units and captions, and show what the issue asked for.

Fig. 2 comes from one short simulation (0.2 s segments, 0.9 s); the other figures are built
from small synthetic datasets with the fields their functions read, so the tests check the
drawing, not the analyses (those have their own tests).
"""

from __future__ import annotations

import dataclasses
import math
import re
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import xarray as xr  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import Polygon, Rectangle  # noqa: E402

import pdav.plots  # noqa: E402
from pdav.io.scenario import paper_scenario  # noqa: E402
from pdav.plots import _common  # noqa: E402

UNIT = re.compile(r"[(\[](rad/s|N m|%|s|ms|1/s|Hz)[)\]]|dimensionless")


@pytest.fixture(scope="module")
def res():
    from pdav.integrate.simulate import simulate

    sc = paper_scenario()
    sc = dataclasses.replace(sc, reference=sc.reference.with_segment_duration(0.2))
    return simulate(sc)


@pytest.fixture(scope="module")
def figs(res):
    return pdav.plots.fig2(res)


def _axes_2d(fig):
    return [ax for ax in fig.axes if ax.name != "3d" and ax.get_label() != "<colorbar>"]


def _xspan(patch):
    """``(x0, x1)`` of a shaded span (axvspan gives a Rectangle or a Polygon by version)."""
    if isinstance(patch, Rectangle):
        return patch.get_x(), patch.get_x() + patch.get_width()
    x = patch.get_xy()[:, 0]
    return x.min(), x.max()


def _line(ax, label):
    (ln,) = [ln for ln in ax.get_lines() if ln.get_label() == label]
    return ln


def test_fig2_returns_named_figures_with_captions_and_units(figs):
    assert list(figs) == ["fig2a_pointing", "fig2b_errors", "fig2c_rates", "fig2d_torque"]
    for name, fig in figs.items():
        assert isinstance(fig, matplotlib.figure.Figure)
        assert len(pdav.plots.caption(fig)) > 40, name
        for ax in _axes_2d(fig):
            for label in (ax.get_ylabel(), ax.get_xlabel()):
                if label:
                    assert UNIT.search(label), f"{name}: axis label {label!r} has no unit"


def test_fig2_panels_create_the_folder_and_embed_the_caption(res, figs, tmp_path):
    out = tmp_path / "not" / "yet"
    paths = pdav.plots.fig2_panels(res, None, out)
    assert [p.name for p in paths] == [f"{n}.png" for n in figs]
    for p, fig in zip(paths, figs.values(), strict=True):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert pdav.plots.caption(p) == pdav.plots.caption(fig)
    assert pdav.plots.read_captions(out)["fig2d_torque.png"].startswith("The torque peaks")


def test_torque_envelopes_bound_the_oscillation_and_u3_has_its_own_axis(res, figs):
    main, zoom, a3 = _axes_2d(figs["fig2d_torque"])
    # the envelope is the largest |u_i| over a spin period: never below the samples ...
    for i in (1, 2):
        env = _line(main, f"envelope of |u{i}|").get_ydata()
        assert np.all(env >= np.abs(res.u[:, i - 1]))
        raw_tv = np.abs(np.diff(res.u[:, i - 1])).sum()
        # ... and slow: u_i swings through +-amplitude 159 times a second (143 periods in this
        # 0.9 s run), the envelope only rises and falls with the two segments, so its total
        # variation is at least an order of magnitude smaller (measured: 2.6 %)
        assert np.abs(np.diff(env)).sum() < 0.1 * raw_tv
    # no raw u1, u2 on the main axis (they drew as solid bands); the zoom shows them
    assert not {"u1", "u2"} & {ln.get_label() for ln in main.get_lines()}
    z = _line(zoom, "u1").get_ydata()
    assert np.sum(np.diff(np.sign(z)) != 0) >= 6  # four spin periods: eight zero crossings
    assert a3.get_ylabel() == "u3 (N m)"
    assert all("u3" not in ln.get_label() for ax in (main, zoom) for ln in ax.get_lines())


def test_rates_mark_the_band_and_its_floor(res, figs):
    from pdav.analysis.linear.frequency import PAPER_FFT_HZ
    from pdav.analysis.tracking.metrics import spectra

    axes = _axes_2d(figs["fig2c_rates"])
    assert axes[0].get_ylabel() == "phi_dot (rad/s)" and axes[1].get_ylabel() == "theta_dot (rad/s)"
    # the time axis starts at 0 and the excluded start (theta below 5 deg) is shaded up to
    # where the Euler-rate window begins
    s = spectra(res)["theta_dot"]
    assert axes[0].get_xlim()[0] == 0.0
    assert [_xspan(p) for p in axes[0].patches] == [pytest.approx((0.0, s.window_s[0]))]
    zoom = axes[-1]
    assert [_xspan(p) for p in zoom.patches] == [pytest.approx((PAPER_FFT_HZ - 5.0, PAPER_FFT_HZ + 5.0))]
    # the floor line is the median amplitude in the band, computed here independently
    sel = (s.freqs >= PAPER_FFT_HZ - 5.0) & (s.freqs <= PAPER_FFT_HZ + 5.0)
    floors = [c for c in zoom.collections if str(c.get_label()).startswith("band floor")]
    y = floors[0].get_segments()[0][:, 1]
    assert y == pytest.approx(np.median(s.amplitude[sel]), rel=1e-12)


def _sweep_ds(spins):
    """A sweep with the paper's gains: frozen desired max Re rising through 0 near 1020 rad/s
    (linear in spin, so interpolation would put the crossing elsewhere), flow decaying at -gamma."""
    n = spins.size
    frozen_des = 0.7 * (spins - 1020.0) + 3.0 * np.sin(spins)  # not exactly zero at 1020.6
    frozen = np.stack([frozen_des, np.full(n, 2100.0)], axis=1)
    rate = np.stack([np.full(n, -500.0), np.full(n, 2083.3)], axis=1)
    ds = xr.Dataset(
        {
            "frozen_max_re": (("omega_d", "equilibrium"), frozen),
            "true_max_re": (("omega_d", "equilibrium"), rate),
            "floquet_max_re": (("omega_d", "equilibrium"), np.full((n, 2), np.nan)),
            "nonlinear_rate": (("omega_d", "equilibrium"), rate),
            "frozen_false_instability": (("omega_d", "equilibrium"), (frozen > 0) & (rate < 0)),
        },
        coords={"omega_d": spins, "equilibrium": ["desired", "antipodal"]},
        attrs={"Lambda": 25e6, "eta": 12000.0, "gamma": 500.0},
    )
    return ds


def test_frozen_crossing_formula_matches_the_frozen_eigenvalues():
    # independent check of sqrt(gamma Lambda/eta): brentq on the frozen eq:mat eigenvalues
    from pdav.analysis.linear.stability import refine_critical_spin
    from pdav.plots.stability import frozen_crossing

    sc = paper_scenario()
    g = sc.gains
    ds = _sweep_ds(np.array([200.0, 2000.0]))
    ds.attrs.update(Lambda=g.Lambda, eta=g.eta, gamma=g.gamma)
    # brentq's xtol is 1e-9 rad/s; the eigenvalue real part is smooth in the spin
    assert frozen_crossing(ds) == pytest.approx(refine_critical_spin(sc, 900.0, 1200.0), abs=1e-6)
    assert frozen_crossing(ds) == pytest.approx(1020.62, abs=0.01)


def test_stability_shading_starts_at_the_computed_crossing():
    from pdav.plots.stability import false_instability_spans, sweep_figure_mpl

    spins = np.linspace(200.0, 2000.0, 10)  # grid points 1000 and 1200 bracket the crossing
    ds = _sweep_ds(spins)
    crossing = math.sqrt(500.0 * 25e6 / 12000.0)
    assert false_instability_spans(ds) == [pytest.approx((crossing, 2000.0), abs=1e-9)]
    assert false_instability_spans(ds, "antipodal") == []
    fig = sweep_figure_mpl(ds)
    ax = fig.axes[0]
    shaded = [_xspan(p) for p in ax.patches if p.get_label().startswith("frozen predicts")]
    assert shaded == [pytest.approx((crossing, 2000.0), abs=1e-9)]
    assert f"{crossing:.1f}" in pdav.plots.caption(fig)


def _spiral_paths(n_paths=4, n=400, t_end=0.025):
    """Paths from near q_d = e3 to near -q_d, winding in azimuth (a stand-in for Fig. 5)."""
    t = -np.linspace(0.0, t_end, n)
    s = np.linspace(0.0, 1.0, n)
    q = np.empty((n_paths, n, 3))
    for k in range(n_paths):
        pol = 1e-3 + (np.pi - 2e-3) * s
        az = 2 * np.pi * k / n_paths + 30.0 * s
        q[k] = np.stack([np.sin(pol) * np.cos(az), np.sin(pol) * np.sin(az), np.cos(pol)], axis=1)
    spin = 1000.0 * np.cos(np.pi * s)[None, :].repeat(n_paths, 0)
    return t, q, spin


def test_focus_panels_differ_and_one_is_the_detail_near_minus_q_d():
    from pdav.plots.sphere import sphere_panels

    t, q, spin = _spiral_paths()
    snaps = (0.0058, 0.0068, 0.0083, 0.0250)  # the last equals the horizon, as in Fig. 5
    fig = sphere_panels(t, q, spin, snaps, views=((35.0, -60.0), (-35.0, 120.0)), detail=((0, 0, -1), 0.08))
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    titles = [ax.get_title() for ax in panels]
    assert len(titles) == 6 and len(set(titles)) == 6  # 4 snapshots, the back side, the detail
    limits = {(ax.get_xlim(), ax.get_ylim()) for ax in panels}
    assert ((-0.08, 0.08), (-0.08, 0.08)) in limits
    detail = panels[-1]
    assert "detail near (0, 0, -1)" in detail.get_title()
    # the detail is looked at along -q_d: -q_d projects onto the centre of that panel
    from pdav.plots.sphere import project

    xy, depth = project(np.array([0.0, 0.0, -1.0]), -90.0, 0.0)
    assert np.allclose(xy, 0.0, atol=1e-12) and depth == pytest.approx(1.0)


def test_sphere_paths_merge_only_what_no_pixel_shows():
    """``sphere._kept``: a path sampled 2e5 times keeps about one sample per ``eps`` of its
    projected length, every dropped sample lies within ``eps`` of the kept polyline (a
    quarter pixel at the panels' scale), and the samples either side of a change of side
    are kept, so the near/far split is the unmerged one."""
    from pdav.plots.sphere import _kept, project

    s = np.linspace(0.0, 6.0 * np.pi, 200_001)  # three turns of a tilted, wobbling circle
    p = np.stack([np.cos(s), np.sin(s), 0.3 * np.sin(7.0 * s)], -1)
    p /= np.linalg.norm(p, axis=-1, keepdims=True)
    xy, depth = project(p, 20.0, 30.0)
    eps = 1e-3
    idx = _kept(xy, depth, eps)
    arc = np.hypot(*np.diff(xy, axis=0).T).sum()
    flips = np.flatnonzero((depth[1:] >= 0.0) != (depth[:-1] >= 0.0))
    assert arc / eps <= len(idx) <= arc / eps + 2 * len(flips) + 2
    assert idx[0] == 0 and idx[-1] == len(s) - 1
    assert set(flips) <= set(idx) and set(flips + 1) <= set(idx)
    # distance of every sample from the kept segment it falls in
    seg = np.searchsorted(idx, np.arange(len(s)), side="right") - 1
    seg = np.minimum(seg, len(idx) - 2)
    a, b = xy[idx[seg]], xy[idx[seg + 1]]
    ab = b - a
    u = np.clip(np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0, 1)
    off = np.linalg.norm(xy - (a + u[:, None] * ab), axis=-1)
    assert off.max() < eps
    # a path that is not finite somewhere is drawn as it is
    xy[5] = np.nan
    assert len(_kept(xy, depth, eps)) == len(s)


def _fake_study(equilibrium):
    t, q, spin = _spiral_paths(n=200)
    tf = np.linspace(0.0, 0.07, 200)
    d = 1e-6 * np.exp(2000.0 * tf)[None, :] * np.linspace(1.0, 1.5, 4)[:, None]
    appr = SimpleNamespace(
        min_distance_to_saddle=d.min(1),
        time_leaving_saddle=np.full(4, 0.0035),
        final_distance_to_saddle=np.full(4, 2002.0),
        final_distance_to_desired=np.full(4, 1e-10),
    )
    flow = SimpleNamespace(t=t, q=q, spin=spin, integrator="lgvi", approach=appr)
    fwd = SimpleNamespace(
        t=tf, q=q, spin=spin, d_saddle=d, d_desired=d[::-1], integrator="lgvi", approach=appr
    )
    return SimpleNamespace(
        points=SimpleNamespace(
            equilibrium=equilibrium, method="paper", theta=np.linspace(0, 2 * np.pi, 4, False)
        ),
        backward=flow,
        forward_from_sample=fwd,
        forward_from_backward=fwd,
        t_max=0.025,
        scenario=paper_scenario(),
    )


def test_the_four_distance_plots_have_distinct_titles_a_colour_bar_and_units():
    from pdav.plots.manifold import manifold_figure_set

    figs = {**manifold_figure_set(_fake_study("antipodal")), **manifold_figure_set(_fake_study("desired"))}
    dist = {k: v for k, v in figs.items() if "distance" in k}
    assert len(dist) == 4
    titles = [f.axes[0].get_title() for f in dist.values()]
    assert len(set(titles)) == 4
    for name, f in dist.items():
        ax, cbar = f.axes
        assert len(ax.get_lines()) >= 4 and cbar.get_ylabel().startswith("trace:")
        assert "dimensionless" in ax.get_ylabel() and "rad/s" in ax.get_ylabel(), name
        assert "dimensionless" in _common.caption(f), name
    assert all(_common.caption(f) for f in figs.values())


def test_basin_figure_has_no_empty_panel():
    from pdav.analysis.flows.basin import fibonacci_sphere
    from pdav.plots.basin import map_figure

    p = fibonacci_sphere(60)
    psi0 = 1.0 - p[:, 2]
    ts = (0.024 + 0.003 * psi0 / 2.0)[:, None]
    conv = np.ones((60, 1), bool)
    conv[-3:] = False  # three near the antipode did not converge
    ds = xr.Dataset(
        {
            "psi0": (("point",), psi0),
            "t_settle": (("point", "spin"), np.where(conv, ts, np.nan)),
            "converged": (("point", "spin"), conv),
            "d_saddle_min": (("point", "spin"), 1300.0 + 700.0 * p[:, 2:3]),
            "near_saddle": (("point", "spin"), ~conv),
            "psi_max": (("point", "spin"), psi0[:, None]),
        },
        coords={"spin": [1000.0], "x": ("point", p[:, 0]), "y": ("point", p[:, 1]), "z": ("point", p[:, 2])},
    )
    fig = map_figure(ds)
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    assert len(panels) == 6
    for ax in panels:
        assert ax.get_lines() or ax.collections or ax.patches, ax.get_title()
    hist = panels[-1]
    # the histogram of settling times counts the 57 converged trajectories
    polys = [p for p in hist.patches if isinstance(p, Polygon)]
    assert polys and "57 of 60 converged" in hist.get_legend().get_texts()[0].get_text()
    assert "57 of 60" in _common.caption(fig)


def test_actuator_chart_ticks_zorder_and_legend_colours():
    from pdav.plots.actuator import demand_figure

    d = np.array([0.5, 1.0, 2.0, 4.0])
    w = np.array([600.0, 1000.0, 1400.0])
    peak = 0.1 * (w / 1000.0)[None, :, None] / d[:, None, None] * np.ones((1, 1, 3))
    lines = np.broadcast_to((w / (2 * np.pi))[None, :, None], peak.shape).copy()
    ds = xr.Dataset(
        {
            "peak_torque_components": (("segment_duration", "spin", "axis"), peak),
            "predicted_peak_torque_components": (("segment_duration", "spin", "axis"), peak * (1 + 1e-4)),
            "line_hz": (("segment_duration", "spin", "axis"), lines),
        },
        coords={"segment_duration": d, "spin": w, "axis": ["1", "2", "3"]},
    )
    fig = demand_figure(ds)
    ax = fig.axes[0]
    fig.canvas.draw()
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.5", "1", "2", "4"]
    ylabels = [t.get_text() for t in ax.get_yticklabels() if t.get_text()]
    assert ylabels and all("times" not in s and "^" not in s for s in ylabels)
    sim = [ln for ln in ax.get_lines() if ln.get_marker() == "o"]
    pred = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    assert min(ln.get_zorder() for ln in pred) > max(ln.get_zorder() for ln in sim)
    # legend colours are the colours of the markers drawn for each spin
    handles = ax.get_legend().legend_handles
    spin_colours = [matplotlib.colors.to_hex(h.get_color()) for h in handles[:3]]
    assert spin_colours == [matplotlib.colors.to_hex(ln.get_markeredgecolor()) for ln in sim[:3]]
    # the frequency panel: each torque axis one colour, the legend's
    fax = fig.axes[3]
    colours = {
        matplotlib.colors.to_hex(ln.get_color())
        for ln in fax.get_lines()
        if ln.get_marker() not in ("None", "")
    }
    legend = {matplotlib.colors.to_hex(h.get_color()) for h in fax.get_legend().legend_handles[:3]}
    assert colours == legend


def test_spectra_lines_have_units_and_distinct_titles():
    from pdav.analysis.tracking.metrics import Spectrum
    from pdav.plots.spectra import spectra_lines_figure

    f = np.linspace(0.0, 1000.0, 4001)
    spec = {}
    for name, amp in (("theta_dot", 0.0), ("theta_dot_psi_reversed", 1.0), ("omega1", 0.0), ("u3", 2e-5)):
        a = 1e-10 * np.ones_like(f)
        a[np.argmin(np.abs(f - 318.65))] += amp
        spec[name] = Spectrum(name=name, description=name, freqs=f, amplitude=a, resolution_hz=0.25,
                              window_s=(0.0, 4.0), peaks=())  # fmt: skip
    fig = spectra_lines_figure(spec, 319.19, 318.6454)
    axes = fig.axes
    assert [ax.get_ylabel().split("\n")[-1] for ax in axes] == ["(rad/s)", "(rad/s)", "(rad/s)", "(N m)"]
    titles = [ax.get_title() for ax in axes]
    assert len(set(titles)) == 4 and all(len(t) < 70 for t in titles)
    # the synthetic line sits on the bin at 318.75 Hz, within one bin (0.25 Hz) of 318.6454
    assert titles[0].endswith("no line at 318.6 Hz") and titles[1].endswith("line at 318.750 Hz")
    assert isinstance(axes[0].collections[0], PolyCollection) or axes[0].patches
