"""`pdav simulate` at the command line: JSON keys, outputs, and one-line errors."""

import json

import pytest
import xarray as xr
from _cli import run_pdav


@pytest.fixture(scope="module")
def simulate_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim") / "out"
    p = run_pdav("simulate", "--segment-duration", "0.2", "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout), out


def test_json_keys(simulate_out):
    s, _ = simulate_out
    for key in ("max_pointing_error_percent", "max_spin_error", "max_torque", "max_torque_components",
                "orthogonality_error", "steps", "step", "duration", "wall_time", "spectra"):  # fmt: skip
        assert key in s
    assert len(s["max_torque_components"]) == 3
    assert s["duration"] == pytest.approx(0.9)
    for name in ("theta_dot", "phi_dot", "omega1", "omega2", "u1", "u2", "u3"):
        assert set(s["spectra"][name]) >= {"peaks_hz", "resolution_hz"}


def test_outputs_are_written(simulate_out):
    s, out = simulate_out
    names = {p.name for p in out.iterdir()}
    assert {"simulation.nc", "summary.json", "fig2a_pointing.png", "fig2b_errors.png",
            "fig2c_rates.png", "fig2d_torque.png"} <= names  # fmt: skip
    ds = xr.open_dataset(out / "simulation.nc", engine="h5netcdf")
    assert ds["u"].attrs["units"] == "N m" and ds.sizes["time"] == 9001
    assert json.loads((out / "summary.json").read_text())["steps"] == s["steps"]
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".out.tmp")]


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--step", "3e-6"], "whole number of steps"),
        (["--step", "-1"], "must be positive"),
        (["--reference", "literal"], "--reference"),
        (["--segment-duration", "0"], "duration"),
        (["--scenario", "/nonexistent.toml"], "does not exist"),
        (["--bogus"], "No such option"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, args, match):
    out = tmp_path / "out"
    p = run_pdav("simulate", *args, "--out", str(out))
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert match in lines[0]
    assert not out.exists()


def test_bad_scenario_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[gains]\nLambda = -5\n")
    p = run_pdav("simulate", "--scenario", str(bad))
    assert p.returncode == 2 and "[gains] Lambda = -5" in p.stderr and len(p.stderr.strip().splitlines()) == 1


SPEC_TOML = "[flow]\nhorizon = 0.002\n[convergence]\npoints = 4\n"


@pytest.mark.parametrize(
    "args",
    [
        ["simulate"],
        ["stability-sweep", "--omega-d", "100:200:2"],
        ["actuator-chart"],
        ["manifold", "--points", "1"],
        ["basin", "--points", "4", "--scheduler", "none"],
        ["sweep", "{spec}", "--scheduler", "none"],
        ["reproduce"],
    ],
    ids=lambda a: a[0],
)
def test_out_that_is_a_file_is_refused_at_once(tmp_path, args):
    """Every command with --out refuses a regular file there before it computes anything."""
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC_TOML)
    regfile = tmp_path / "regfile"
    regfile.write_text("hi\n")
    p = run_pdav(*[a.format(spec=spec) for a in args], "--out", str(regfile), cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert "is not a folder" in lines[0] and p.stdout == ""
    assert regfile.read_text() == "hi\n"  # nothing written to --out
    assert sorted(x.name for x in tmp_path.iterdir()) == ["regfile", "spec.toml"]
