"""Convergence maps: the lattice, the initial states, the map against single runs, Dask."""

from __future__ import annotations

import numpy as np
import pytest
from _cli import run_pdav

import pdav
from pdav.analysis.flows import basin
from pdav.errors import ParameterError
from pdav.integrate import batch
from pdav.integrate.cluster import open_client

SPINS = (1000.0, -1000.0)
# 400 steps of 1e-4 s cover the ~0.03 s the paper's gains need to settle from any Psi(0); the
# coarse step shares one compiled shape (8 states x 400 steps) with test_batch and test_sweep
SETTINGS = batch.FlowSettings(horizon=0.04, step=1e-4, tol=1e-3, saddle_radius=0.05, chunk_size=8)


@pytest.fixture(scope="module")
def paper():
    return pdav.Scenario()


@pytest.fixture(scope="module")
def cmap(paper):
    return basin.convergence_map(paper, 4, SPINS, SETTINGS)


def test_fibonacci_lattice_is_even():
    p = basin.fibonacci_sphere(2000)
    np.testing.assert_allclose(np.linalg.norm(p, axis=1), 1.0, atol=1e-15)
    # equal-area bands: every cap {z > c} holds its share (1 - c)/2 of the points
    for c in (-0.5, 0.0, 0.3, 0.9):
        assert abs(np.mean(p[:, 2] > c) - (1.0 - c) / 2.0) <= 1.0 / 2000 + 1e-12
    # and azimuth is spread too: each hemisphere x > 0, y > 0 holds half, to a few points
    assert abs(np.mean(p[:, 0] > 0) - 0.5) < 0.01
    assert abs(np.mean(p[:, 1] > 0) - 0.5) < 0.01
    # no clumps: nearest-neighbour distances within a factor of 2 of each other
    d = np.linalg.norm(p[:300, None, :] - p[None, :, :], axis=2)
    d[np.arange(300), np.arange(300)] = np.inf
    nn = d.min(axis=1)
    assert nn.max() / nn.min() < 2.0
    with pytest.raises(ParameterError):
        basin.fibonacci_sphere(0)


def test_basin_states():
    pts = basin.fibonacci_sphere(5)
    R0, w0 = basin.basin_states(pts, SPINS)
    assert R0.shape == (10, 3, 3)
    np.testing.assert_allclose(R0[::2, :, 2], pts, atol=1e-15)  # q(0) = R(0) e3
    np.testing.assert_array_equal(w0[:, 2], np.tile(SPINS, 5))
    np.testing.assert_array_equal(w0[:, :2], 0.0)
    with pytest.raises(ParameterError, match="spins"):
        basin.basin_states(pts, [])


def test_basin_scenario_holds_reference(paper):
    bsc = basin.basin_scenario(paper, 0.3)
    assert bsc.reference.segments == ()
    assert bsc.reference.spin == paper.reference.spin
    assert bsc.reference.duration == pytest.approx(0.3)
    assert bsc.gains == paper.gains
    assert basin.basin_scenario(paper, 0.3, keep_reference=True) is paper


def test_map_matches_single_runs(cmap, paper):
    """Sampled map entries equal the same RKMK4 run of that one state."""
    pts = basin.fibonacci_sphere(4)
    bsc = basin.basin_scenario(paper, SETTINGS.horizon)
    for point, s in ((1, 0), (3, 1)):
        R0, w0 = basin.basin_states(pts[point : point + 1], [SPINS[s]])
        one = batch.batch_flow(bsc, R0, w0, SETTINGS)
        for name in ("t_reach", "t_settle", "d_saddle_min", "t_saddle_min", "psi_max", "d_final"):
            a, b = cmap[name].values[point, s], getattr(one, name)[0]
            assert (np.isnan(a) and np.isnan(b)) or abs(a - b) <= 4 * np.spacing(abs(b)), name


def test_map_contents(cmap):
    assert cmap["t_settle"].shape == (4, 2)
    np.testing.assert_allclose(cmap["psi0"].values, 1.0 - cmap["z"].values, atol=1e-15)  # eq:psi
    conv = cmap["converged"].values
    np.testing.assert_array_equal(conv, cmap["d_final"].values < SETTINGS.tol)
    np.testing.assert_array_equal(np.isnan(cmap["t_settle"].values), ~conv)
    # settling can only happen after the first entry into the tolerance
    ok = conv
    assert np.all(cmap["t_settle"].values[ok] >= cmap["t_reach"].values[ok])
    # starting at omega = spin_d e3, the saddle (-q_d, -omega_d) is at least |2 spin_d| - 2 away
    # at t = 0 (eq:dmet), and the closest approach cannot be farther than that start
    d0_anti = (1.0 + cmap["z"].values) + 2 * 1000.0
    assert np.all(cmap["d_saddle_min"].values[:, 0] <= d0_anti + 1e-9)
    assert np.all(cmap["psi_max"].values >= cmap["psi0"].values[:, None] - 1e-15)
    assert cmap.attrs["steps"] == 8 * SETTINGS.n_steps
    assert cmap["orthogonality"].values.max() < 1e-13


def test_psi0_statistics(cmap):
    rows = basin.psi0_statistics(cmap)
    assert sum(r["trajectories"] for r in rows) == cmap["converged"].size
    conv = sum(r["fraction_converged"] * r["trajectories"] for r in rows if r["trajectories"])
    assert conv == pytest.approx(cmap["converged"].values.sum())
    # every bin's Psi(0) range holds the points counted in it
    psi0 = cmap["psi0"].values
    for r in rows:
        n = np.sum((psi0 >= r["psi0_lo"]) & (psi0 < r["psi0_hi"])) * len(SPINS)
        if r["psi0_hi"] == basin.PSI0_EDGES[-1]:
            n = np.sum((psi0 >= r["psi0_lo"]) & (psi0 <= r["psi0_hi"])) * len(SPINS)
        assert r["trajectories"] == n


def test_arrays_and_dataset_are_the_same_map(cmap, paper):
    m = basin.convergence_arrays(paper, 4, SPINS, SETTINGS)
    ds = m.to_xarray()
    assert set(ds.data_vars) == set(cmap.data_vars) and ds.attrs == cmap.attrs
    for name in [*cmap.data_vars, "x", "y", "z", "spin"]:
        np.testing.assert_array_equal(ds[name].values, cmap[name].values, err_msg=name)
        np.testing.assert_array_equal(m[name], cmap[name].values, err_msg=name)
        assert ds[name].attrs == cmap[name].attrs
    assert basin.psi0_statistics(m) == basin.psi0_statistics(cmap)


def test_basin_json_imports_no_xarray_or_jax(fresh_imports):
    # the summary needs only the arrays: xarray (and the dask.array it imports, 0.5 s) and
    # JAX load only when a Dataset or file is asked for (main exits only on a nonzero code)
    code = "from pdav.cli import main; main(['basin', '--points', '8', '--horizon', '0.002', '--json'])"
    out, loaded = fresh_imports(code, ("xarray", "dask", "jax"))
    assert loaded == [], loaded
    assert '"fraction_converged"' in out


def test_dask_path_gives_the_same_numbers(cmap, paper):
    with open_client("local", n_workers=2, processes=False) as client:
        dmap = basin.convergence_map(paper, 4, SPINS, SETTINGS, client=client)
    for name in cmap.data_vars:
        np.testing.assert_array_equal(dmap[name].values, cmap[name].values, err_msg=name)


def test_figures(cmap, tmp_path):
    from pdav.plots.basin import plot_map_html, plot_map_png

    plot_map_png(cmap, tmp_path / "m.png")
    plot_map_html(cmap, tmp_path / "m.html")
    assert (tmp_path / "m.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    html = (tmp_path / "m.html").read_text()
    assert "plotly" in html and "Psi(0)=" in html


# ---------------------------------------------------------------------------------------
# the command line: bad input is one line on stderr, exit 2, before any progress bar
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--spins", "nan"], "--spins"),
        (["--spins", "inf"], "--spins"),
        (["--spins", "1000,-inf"], "--spins"),
        (["--workers", "0"], "--workers"),
        (["--workers", "-2"], "--workers"),
    ],
)
def test_cli_bad_input_is_one_line_before_the_bar(tmp_path, args, needle):
    out = tmp_path / "out"
    p = run_pdav("basin", "--points", "4", "--scheduler", "none", *args, "--out", str(out))
    assert p.returncode == 2, p.stderr
    assert p.stderr == p.stderr.lstrip()  # no blank line from a progress bar before the error
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert lines[0].startswith("pdav: error:") and needle in lines[0]
    assert not out.exists()


def test_parse_spins_refuses_non_finite():
    from pdav.cli.basin import parse_spins

    assert parse_spins("1000,-1000") == [1000.0, -1000.0]
    for text in ("nan", "inf", "1000,-inf"):
        with pytest.raises(ParameterError, match="finite"):
            parse_spins(text)


@pytest.mark.parametrize("n", [0, -2, True, 1.5])
def test_open_client_refuses_bad_worker_counts(n):
    for scheduler in ("none", "local"):
        with pytest.raises(ParameterError, match="n_workers"), open_client(scheduler, n_workers=n):
            pass


def test_cli_success_leaves_stderr_empty(capsys):
    """A finished (transient) progress bar leaves nothing behind, not even an empty line."""
    from pdav.cli import main

    main(["basin", "--points", "4", "--spins", "1000,-1000", "--horizon", "0.04", "--step", "1e-4",
          "--saddle-radius", "0.05", "--chunk", "8", "--scheduler", "none", "--json"])  # fmt: skip
    captured = capsys.readouterr()
    assert captured.out.startswith("{") and captured.err == ""
