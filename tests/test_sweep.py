"""Parameter sweeps: spec parsing, grid order, resumption after an interruption, Dask, CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _cli import run_pdav

import pdav
from pdav.analysis.flows.basin import convergence_map
from pdav.analysis.robustness import sweep
from pdav.cli import main
from pdav.errors import ScenarioError
from pdav.integrate.batch import FlowSettings
from pdav.integrate.cluster import open_client
from pdav.model.params import Gains, Plant

# 8 states x 400 steps: the compiled shape test_batch and test_basin use too
SPEC = {
    "analysis": "convergence",
    "chunk_points": 1,
    "parameters": {"gains.gamma": [400.0, 500.0], "model.inertia_scale": [0.9, 1.1]},
    "flow": {"horizon": 0.04, "step": 1e-4, "tol": 1e-3, "saddle_radius": 0.05, "chunk_size": 8},
    "convergence": {"points": 4, "spins": [1000.0, -1000.0]},
}


class SweepInterruptedError(Exception):  # stands for Ctrl-C in the middle of a sweep
    pass


@pytest.fixture(scope="module")
def spec():
    return sweep.parse_sweep_spec(SPEC)


@pytest.fixture(scope="module")
def resumed(spec, tmp_path_factory):
    """A sweep interrupted after two finished chunks, then run again in the same folder."""
    out = tmp_path_factory.mktemp("sweep")
    seen = []

    def stop_after_two(done, total):
        seen.append(done)
        if done == 2:
            raise SweepInterruptedError

    with pytest.raises(SweepInterruptedError):
        sweep.run_sweep(spec, out, progress=stop_after_two)
    assert sorted(p.name for p in (out / "chunks").iterdir()) == ["chunk_00000.nc", "chunk_00001.nc"]
    assert not (out / "sweep.nc").exists()
    return out, sweep.run_sweep(spec, out)


def test_spec_grid(spec):
    assert spec.shape == (2, 2) and spec.n_points == 4
    sc = sweep.apply_parameters(spec, 1)  # C order: gamma 400, inertia scale 1.1
    assert sc.gains.gamma == 400.0
    np.testing.assert_allclose(sc.controller_plant.J, 1.1 * np.asarray(sc.plant.J), rtol=1e-15)
    np.testing.assert_array_equal(sc.plant.J, Plant().J)  # the true plant is untouched
    sd = sweep.PARAMETERS["reference.segment_duration"](pdav.Scenario(), 1.5)
    assert all(s.duration == 1.5 for s in sd.reference.segments)


def test_bad_specs_are_reported():
    with pytest.raises(ScenarioError, match="unknown parameter"):
        sweep.parse_sweep_spec({"parameters": {"gains.kappa": [1.0]}})
    with pytest.raises(ScenarioError, match="non-empty list"):
        sweep.parse_sweep_spec({"parameters": {"gains.gamma": []}})
    with pytest.raises(ScenarioError, match="gamma"):
        sweep.parse_sweep_spec({"parameters": {"gains.gamma": [-1.0]}})
    with pytest.raises(ScenarioError, match="analysis"):
        sweep.parse_sweep_spec({"analysis": "magic"})
    with pytest.raises(ScenarioError, match="flow"):
        sweep.parse_sweep_spec({"flow": {"horizont": 1.0}})


def test_resume_does_not_recompute_finished_chunks(resumed):
    out, run = resumed
    assert run.chunks == 4
    assert run.computed_chunks == 2 and run.reused_chunks == 2
    assert run.path == out / "sweep.nc" and run.path.exists()
    again = sweep.run_sweep(sweep.parse_sweep_spec(SPEC), out)
    assert again.computed_chunks == 0 and again.reused_chunks == 4
    assert again.steps == 0


def test_values_at_a_grid_point(resumed):
    """The stored value at (gamma = 400, J_model = 1.1 J) equals a map built by hand."""
    _, run = resumed
    sc = pdav.Scenario()
    sc = dataclasses.replace(
        sc,
        gains=Gains(Lambda=sc.gains.Lambda, eta=sc.gains.eta, gamma=400.0),
        controller_model=dataclasses.replace(sc.plant, inertia=tuple(map(tuple, 1.1 * sc.plant.J))),
    )
    f = SPEC["flow"]
    ds = convergence_map(sc, 4, [1000.0, -1000.0], FlowSettings(**f))
    got = run.dataset.sel(gains_gamma=400.0, model_inertia_scale=1.1)
    assert float(got["fraction_converged"]) == float(ds["converged"].values.mean())
    assert float(got["d_saddle_min"]) == float(ds["d_saddle_min"].values.min())
    assert float(got["psi_max"]) == float(ds["psi_max"].values.max())


def test_dask_sweep_matches_local(resumed, spec, tmp_path):
    _, local = resumed
    with open_client("local", n_workers=2, processes=False) as client:
        run = sweep.run_sweep(spec, tmp_path / "dask", client=client)
    assert run.computed_chunks == 4
    for name in local.dataset.data_vars:
        np.testing.assert_array_equal(run.dataset[name].values, local.dataset[name].values, err_msg=name)


def test_other_spec_refuses_old_chunks(resumed):
    out, _ = resumed
    other = sweep.parse_sweep_spec({**SPEC, "parameters": {"gains.gamma": [300.0, 500.0]}})
    with pytest.raises(ScenarioError, match="different sweep"):
        sweep.run_sweep(other, out)


def test_cli_sweep_json(resumed, tmp_path, capsys):
    out, _ = resumed
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(
        'analysis = "convergence"\nchunk_points = 1\n'
        '[parameters]\n"gains.gamma" = [400.0, 500.0]\n"model.inertia_scale" = [0.9, 1.1]\n'
        "[flow]\nhorizon = 0.04\nstep = 1e-4\ntol = 1e-3\nsaddle_radius = 0.05\nchunk_size = 8\n"
        "[convergence]\npoints = 4\nspins = [1000.0, -1000.0]\n"
    )
    main(["sweep", str(spec_file), "--scheduler", "none", "--out", str(out), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 4 and summary["reused_chunks"] == 4
    for key in ("fraction_converged", "steps_per_second", "wall_time"):
        assert key in summary


def test_cli_basin_json(capsys):
    main(["basin", "--points", "4", "--spins", "1000,-1000", "--horizon", "0.04", "--step", "1e-4",
          "--saddle-radius", "0.05", "--chunk", "8", "--scheduler", "none", "--json"])  # fmt: skip
    summary = json.loads(capsys.readouterr().out)
    assert summary["points"] == 4 and summary["trajectories"] == 8
    assert summary["steps"] == 8 * 400
    assert 0.0 <= summary["fraction_converged"] <= 1.0
    assert summary["steps_per_second"] > 0 and summary["wall_time"] > 0
    assert sum(r["trajectories"] for r in summary["psi0_statistics"]) == 8


def test_cli_bad_spins(capsys):
    with pytest.raises(SystemExit) as e:
        main(["basin", "--spins", "fast", "--scheduler", "none"])
    assert e.value.code == 2
    assert "--spins" in capsys.readouterr().err


def test_exponents_analysis_over_spin(tmp_path):
    """Exponents per grid point equal those of pdav.analysis.linear.floquet at that spin, in grid order."""
    from pdav.analysis.linear.floquet import true_linearization
    from pdav.model.equilibria import equilibrium

    spins = {"reference.spin": [500.0, 1000.0, 2000.0]}
    spec = sweep.parse_sweep_spec({"analysis": "exponents", "chunk_points": 2, "parameters": spins})
    run = sweep.run_sweep(spec, tmp_path)
    assert run.chunks == 2 and run.computed_chunks == 2
    for spin in (500.0, 2000.0):
        sc = dataclasses.replace(pdav.Scenario(), reference=dataclasses.replace(pdav.Reference(), spin=spin))
        tl = true_linearization(equilibrium(sc, "antipodal"))
        got = run.dataset.sel(reference_spin=spin)
        assert float(got["antipodal_true_max_re"]) == float(np.max(np.real(tl.eigenvalues[tl.admissible])))
    # the saddle has an unstable admissible mode and the desired equilibrium none, at every spin
    assert np.all(run.dataset["antipodal_true_n_unstable"].values > 0)
    assert np.all(run.dataset["desired_true_n_unstable"].values == 0)


def test_tracking_analysis_follows_the_scenario_reference():
    """The paper's start is on the reference; over the first 2 ms the min-snap profile has
    turned q_d by 35 (t/T)^4 * 90 deg ~ 1e-11 rad, so Psi stays at rounding level."""
    sc = pdav.Scenario()
    out, steps = sweep.ANALYSES["tracking"](sc, {"horizon": 2e-3}, FlowSettings(step=5e-6))
    assert steps == 400
    assert out["psi_max"] < 1e-15
    assert out["converged"] == 1.0 and out["orthogonality"] < 1e-13
    # a slower gain gamma does not change that the start is on the reference
    slow = dataclasses.replace(sc, gains=Gains(Lambda=sc.gains.Lambda, eta=sc.gains.eta, gamma=50.0))
    out2, _ = sweep.ANALYSES["tracking"](slow, {"horizon": 2e-3}, FlowSettings(step=5e-6))
    assert out2["psi_max"] < 1e-15


# ---------------------------------------------------------------------------------------
# bad specs and options at the command line: one line, exit 2, before the progress bar
# ---------------------------------------------------------------------------------------

FLOW = "[flow]\nhorizon = 0.002\n"


def _assert_one_line_error(p, needle):
    assert p.returncode == 2, p.stderr
    assert p.stderr == p.stderr.lstrip()  # no blank line left by a progress bar
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert lines[0].startswith("pdav: error:") and needle in lines[0], lines[0]


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("convergence = 5\n" + FLOW, "must be a table"),
        ("flow = 3\n", "must be a table"),
        (FLOW + '[convergence]\npoints = "abc"\n', "points"),
        (FLOW + "[convergence]\npoints = 0\n", "positive integer"),
        (FLOW + "[convergence]\npoints = -4\n", "positive integer"),
        (FLOW + "[convergence]\npoints = 2.5\n", "positive integer"),
        (FLOW + "[convergence]\nspins = [nan]\n", "finite"),
        (FLOW + "[convergence]\nspins = []\n", "non-empty"),
        (FLOW + "[convergence]\nkeep_reference = 1\n", "true or false"),
        (FLOW + "[convergence]\nbogus = 1\n", "unknown option 'bogus'"),
        ('analysis = "tracking"\n' + FLOW + "[tracking]\nhorizon = -1.0\n", "horizon"),
        ('analysis = "exponents"\n' + FLOW + "[exponents]\npoints = 4\n", "unknown option"),
        ("analysis = [1]\n", "analysis"),
        ("scenario = 5\n", "scenario"),
    ],
)
def test_cli_bad_spec_content(tmp_path, text, needle):
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(text)
    out = tmp_path / "out"
    _assert_one_line_error(
        run_pdav("sweep", str(spec_file), "--scheduler", "none", "--out", str(out)), needle
    )
    assert not out.exists()


def test_cli_spec_that_is_a_folder(tmp_path):
    out = tmp_path / "out"
    _assert_one_line_error(
        run_pdav("sweep", str(tmp_path), "--scheduler", "none", "--out", str(out)), "folder"
    )
    assert not out.exists()


@pytest.mark.parametrize("workers", ["0", "-2"])
def test_cli_bad_workers(tmp_path, workers):
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(FLOW)
    out = tmp_path / "out"
    p = run_pdav("sweep", str(spec_file), "--workers", workers, "--out", str(out))
    _assert_one_line_error(p, "--workers")
    assert not out.exists()


def test_cli_chunks_that_is_a_file(tmp_path):
    spec_file = tmp_path / "spec.toml"
    spec_file.write_text(FLOW)
    out = tmp_path / "out"
    out.mkdir()
    (out / "chunks").write_text("x\n")
    _assert_one_line_error(
        run_pdav("sweep", str(spec_file), "--scheduler", "none", "--out", str(out)), "chunks"
    )
    assert sorted(p.name for p in out.iterdir()) == ["chunks"]


def test_analysis_options_are_checked_at_parse_time():
    opts = {"points": 4, "spins": [1000, -1000.0], "keep_reference": True}
    ok = sweep.parse_sweep_spec({"convergence": opts})
    assert dict(ok.options) == {"points": 4, "spins": (1000, -1000.0), "keep_reference": True}
    bad = [
        {"convergence": 5},
        {"convergence": {"points": "abc"}},
        {"convergence": {"points": True}},
        {"convergence": {"spins": [float("nan")]}},
        {"convergence": {"spins": [float("inf")]}},
        {"convergence": {"bogus": 1}},
        {"analysis": "tracking", "tracking": {"horizon": float("nan")}},
        {"analysis": "tracking", "tracking": {"horizon": 1e-9}},  # shorter than one step
        {"flow": [1]},
    ]
    for data in bad:
        with pytest.raises(ScenarioError, match="sweep spec"):
            sweep.parse_sweep_spec(data)
