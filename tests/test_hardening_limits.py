"""Extreme numbers, diverged trajectories, messages and Ctrl-C (issue 11, items 6, 8, 11, 12)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from importlib import resources

import numpy as np
import pytest

from pdav.analysis.flows.basin import convergence_arrays, convergence_map
from pdav.cli import main
from pdav.errors import ParameterError, PdavError
from pdav.integrate.batch import FlowSettings
from pdav.io.scenario import load_scenario, paper_scenario
from pdav.model.equilibria import equilibrium
from pdav.model.params import Integrator, Reference, Scenario

PAPER = resources.files("pdav").joinpath("scenarios/paper.toml").read_text()


def variant(tmp_path, old, new):
    assert old in PAPER
    p = tmp_path / "s.toml"
    p.write_text(PAPER.replace(old, new))
    return p


# (what the fuzzing pass tried, the text replaced in paper.toml, what the message must say)
EXTREMES = [
    ("hold = 1e6", "hold = 0.5 ", "hold = 1e6 ", "2e\\+11 steps.*the limit is 1e\\+10"),
    ("hold = 1e300", "hold = 0.5 ", "hold = 1e300 ", "hold = 1e\\+300.*limit 1e\\+07 s"),
    ("step = 1e-300", "step = 5e-6 ", "step = 1e-300 ", "4.5e\\+300 steps.*the limit is 1e\\+10"),
    ("sample_rate = 1e-300", "sample_rate = 10000.0", "sample_rate = 1e-300", "no sample over the 4.5 s"),
    ("inertia 1e-300", "[[3.612e-5, 0.762e-5, 0.0], [0.762e-5, 8.709e-5, 0.0], [0.0, 0.0, 6.076e-5]]",
     "[[1e-300, 0, 0], [0, 1e-300, 0], [0, 0, 1e-300]]", "1e-300.*within \\[1e-12, 1e\\+12\\]"),
    ("thrust 1e300", "thrust = [0.0, 0.0, 0.0]", "thrust = [1e300, 0.0, 0.0]", "thrust.*limit 1e\\+12"),
    ("angle 1e9 deg", "angle_deg = 90.0, duration = 2.0 },\n  { axis = [0.0, 0.0, 1.0]",
     "angle_deg = 1e9, duration = 2.0 },\n  { axis = [0.0, 0.0, 1.0]", "1000000000.0.*limit 36000 deg"),
    ("spin 1e300", "spin = 1000.0 ", "spin = 1e300 ", "spin = 1e\\+300.*limit 1e\\+07 rad/s"),
    ("spin 1e-300", "spin = 1000.0 ", "spin = 1e-300 ", "below 1e-09 rad/s: give 0"),
]  # fmt: skip


@pytest.mark.parametrize("name, old, new, message", EXTREMES, ids=[e[0] for e in EXTREMES])
def test_extreme_scenarios_are_refused_with_the_number_and_the_limit(tmp_path, name, old, new, message):
    with pytest.raises(PdavError, match=message) as e:
        load_scenario(variant(tmp_path, old, new))
    assert len(str(e.value)) < 200


def test_a_step_that_cannot_resolve_the_manoeuvre_is_refused():
    # step 1 s over a 0.05 s manoeuvre: one step, zero torque (the fuzzing pass's case)
    ref = Reference(hold=0.0, segments=(Reference().segments[0].__class__(duration=0.05),))
    with pytest.raises(ParameterError, match="0.05 steps over the 0.05 s manoeuvre; at least 10"):
        Scenario(reference=ref, integrator=Integrator(step=1.0, sample_rate=1.0))


def test_a_step_that_cannot_resolve_the_spin_warns():
    # spin 1000 rad/s x 2e-4 s = 0.2 rad per step, above 0.1 rad
    with pytest.warns(UserWarning, match="turns the body 0.2 rad per step"):
        Scenario(integrator=Integrator(step=2e-4, sample_rate=5000.0))


def test_spin_limits_reach_the_linearization():
    for w in (1e300, 1e-300):
        with pytest.raises(ParameterError, match="must be 0 or of magnitude"):
            equilibrium(paper_scenario(), "desired", spin=w)
    from pdav.cli.linearize import parse_range

    with pytest.raises(ParameterError, match="N = 1000000000 spins; the limit is 10000"):
        parse_range("200:4000:1000000000")


def test_bom_and_long_values(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + PAPER.encode())
    assert load_scenario(p) == paper_scenario()
    big = variant(tmp_path, 'kind = "paper" ', 'kind = "' + "x" * 10_000_000 + '" ')
    with pytest.raises(PdavError) as e:
        load_scenario(big)
    assert len(str(e.value)) < 200 and "(10000002 chars)" in str(e.value)


def test_basin_batches_past_the_limits_are_refused_before_allocation():
    sc = paper_scenario()
    with pytest.raises(ParameterError, match="2e\\+305 steps .* the limit is 1e\\+10"):
        convergence_map(sc, 4, None, FlowSettings(horizon=1e300))
    tic = time.perf_counter()
    with pytest.raises(ParameterError, match="GiB; the limit on this machine"):
        convergence_map(sc, 10**12, None, FlowSettings(horizon=1e-3))
    assert time.perf_counter() - tic < 1.0  # refused, not attempted


def test_diverged_trajectories_are_counted_and_reported(capsys):
    """A step far too large (2 ms at 1000 rad/s: 2 rad per step) blows most trajectories up."""
    settings = FlowSettings(horizon=0.05, step=2e-3, chunk_size=8)
    with pytest.warns(UserWarning) as rec:
        ds = convergence_map(paper_scenario(), 8, None, settings)
    texts = [str(w.message) for w in rec]
    assert any("trajectories diverged" in t and "smaller --step" in t for t in texts), texts
    # the warning names the caller's line (this file), not pdav's
    assert any(w.filename == __file__ for w in rec if "diverged" in str(w.message)), [w.filename for w in rec]
    with pytest.warns(UserWarning) as rec2:  # the step warning too (2 rad per step)
        convergence_arrays(paper_scenario(), 8, None, settings)
    assert any(w.filename == __file__ for w in rec2 if "diverged" in str(w.message))
    div = ds["diverged"].values.ravel()
    assert div.any()
    # independent of the definition: every diverged one ends non-finite, every other finite
    assert np.all(~np.isfinite(ds["d_final"].values.ravel()[div]))
    assert np.all(np.isfinite(ds["d_final"].values.ravel()[~div]))
    assert not np.any(ds["converged"].values.ravel() & div)
    assert ds.attrs["fraction_diverged"] == div.mean()
    main(["basin", "--points", "8", "--horizon", "0.05", "--step", "2e-3", "--chunk", "8",
          "--scheduler", "none", "--json"])  # fmt: skip
    out = capsys.readouterr()
    assert json.loads(out.out)["fraction_diverged"] == div.mean()
    assert "pdav: warning:" in out.err and "diverged" in out.err


def _cpu_seconds(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="needs Linux /proc")
def test_ctrl_c_ends_a_basin_run_within_2_s(tmp_path):
    """The fuzzing pass's case, made longer for the SIMD lanes (issue 26: 512 points x 1e5
    steps took 4 s): 2048 points x 4e5 steps, about 60 s; SIGINT once it computes (8 CPU
    seconds: imports and compilation take about 5)."""
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-c", "from pdav.cli import main; main()", "basin", "--points", "2048",
         "--horizon", "2.0", "--scheduler", "none", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while _cpu_seconds(p.pid) < 8.0 and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.1)
        assert p.poll() is None, p.communicate()
        tic = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        waited = time.monotonic() - tic
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130 and err.strip() == "pdav: interrupted" and waited < 2.0, (waited, err)
    assert list(tmp_path.iterdir()) == []  # the --out it created is gone again
