"""Hardening, third pass (issue 27): each class of input the fuzz pass found, kept as a test.

Items covered here: 9 (unbounded reads), 10 (pdav's errors survive pickling, so a worker's
error reaches the user as itself), 11 (internal errors from plain input) and 13 (API misuse
gets pdav's own errors). Items 1 (a user's file lost to another command) is covered by
tests/test_hardening_output.py's manifest tests.
"""

from __future__ import annotations

import inspect
import os
import pickle
import subprocess
import sys
from importlib.resources import files

import pytest
from _cli import run_pdav

import pdav
import pdav.errors as errors_module
from pdav.errors import ParameterError, PdavError, ScenarioError
from pdav.io.scenario import MAX_INPUT_BYTES, load_scenario, read_input_text
from pdav.model.params import Gains, Plant, Reference, Scenario

PAPER_TOML = files("pdav.scenarios").joinpath("paper.toml").read_text()


def _pdav_errors() -> list[type]:
    from pdav.interop.mujoco import MujocoMissingError

    found = [c for _, c in inspect.getmembers(errors_module, inspect.isclass) if issubclass(c, PdavError)]
    return [*found, MujocoMissingError]


@pytest.mark.parametrize("cls", _pdav_errors(), ids=lambda c: c.__name__)
def test_every_pdav_error_pickles_as_itself(cls):
    e = cls("x", 1.5, "must be y") if cls is ParameterError else cls("something was wrong")
    back = pickle.loads(pickle.dumps(e))
    assert type(back) is cls and str(back) == str(e)
    if cls is ParameterError:
        assert (back.field, back.value, back.rule) == ("x", 1.5, "must be y")


@pytest.mark.parametrize("device", ["/dev/urandom", "/dev/zero"])
def test_a_device_is_not_read(device):
    if not os.path.exists(device):
        pytest.skip(f"{device} is not on this system")
    with pytest.raises(ScenarioError, match="not a regular file"):
        load_scenario(device)
    r = run_pdav("sweep", device, timeout=60)
    assert r.returncode == 2 and "not a regular file" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_fifo_and_a_huge_file_are_refused(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    with pytest.raises(ScenarioError, match="not a regular file"):
        read_input_text(fifo, "scenario file")  # would block for ever if opened
    big = tmp_path / "big.toml"
    with open(big, "wb") as f:
        f.truncate(MAX_INPUT_BYTES + 1)  # sparse: no disk used
    with pytest.raises(ScenarioError, match="at most 16 MiB"):
        load_scenario(big)
    spec = tmp_path / "spec.toml"
    spec.write_text(
        f'analysis = "exponents"\nscenario = "{big}"\n[parameters]\n"reference.spin" = [1000.0]\n'
    )
    r = run_pdav("sweep", str(spec), "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2 and "16 MiB" in r.stderr


def test_plain_input_gets_one_line_not_an_internal_error(tmp_path):
    f = tmp_path / "huge.toml"
    f.write_text("[gains]\nLambda = 1" + "0" * 400 + "\n")  # a TOML integer beyond any float
    r = run_pdav("linearize", "--scenario", str(f), "--json", timeout=60)
    assert r.returncode == 2 and "exceeds the largest float" in r.stderr and "internal" not in r.stderr
    # a sweep given high to low is a sweep: it brackets its thresholds between spins in order
    r = run_pdav("stability-sweep", "--omega-d", "4000:200:3", "--json", timeout=120)
    assert r.returncode == 0, r.stderr
    assert "internal" not in r.stderr


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: Gains(Lambda=10**400), "largest float"),
        (lambda: Gains(Lambda="1e6"), "real number"),
        (lambda: Gains(Lambda=True), "real number"),
        (lambda: Plant(inertia=((1e-4 + 1j, 0, 0), (0, 1e-4, 0), (0, 0, 1.5e-4))), "3x3 list"),
        (lambda: Scenario(gains={}), "must be a Gains"),
        (lambda: Reference(segments=None), "sequence of Segment"),
        (lambda: load_scenario(123), "file path"),
        (lambda: pdav.simulate(None), "pdav Scenario"),
    ],
)
def test_api_misuse_gets_pdavs_own_errors(call, words):
    with pytest.raises(PdavError, match=words):
        call()


def test_an_error_in_a_worker_reaches_the_user_as_itself():
    """A ParameterError raised in another process comes back as itself (pickled), not as a
    failed unpickling reported as "killed for memory?"."""
    code = (
        "import pickle, sys; from pdav.errors import ParameterError; "
        "sys.stdout.buffer.write(pickle.dumps(ParameterError('delay', 2.0, 'is too long')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=60, check=True).stdout
    e = pickle.loads(out)
    assert isinstance(e, ParameterError) and e.field == "delay" and "too long" in str(e)


def test_stale_staging_folders_are_removed_by_the_next_run(tmp_path):
    """Item 12: a run killed with -9 leaves ``.NAME.tmp-*``; the next run on NAME removes it
    (and nothing else of that look: a file, a link, another folder's stage stay)."""
    from pdav.report import Section, reproduce

    def tiny(sc, out):
        (out / "t.txt").write_text("1\n")
        return Section("tiny", "tiny", "", {"x": 1}, files=["t.txt"])

    out = tmp_path / "rep"
    reproduce(pdav.paper_scenario(), out, {"tiny": tiny})
    stale = tmp_path / ".rep.tmp-ab12cd_e"
    (stale / "sub").mkdir(parents=True)
    (stale / "sub" / "big.nc").write_text("x" * 1000)
    other = tmp_path / ".other.tmp-ab12cd_e"
    other.mkdir()
    (tmp_path / ".rep.tmp-notastage").mkdir()
    (tmp_path / ".rep.tmp-12345678").write_text("a file of that name")
    reproduce(pdav.paper_scenario(), out, {"tiny": tiny})
    assert not stale.exists() and other.is_dir()
    assert (tmp_path / ".rep.tmp-notastage").is_dir() and (tmp_path / ".rep.tmp-12345678").is_file()


def test_a_diverged_run_reports_no_maximum_and_a_run_without_a_sample_is_refused():
    """Item 3: gyro noise of 1e9 rad/s/sqrt(Hz) destroys the loop at once: the summary says
    diverged, when, and gives no maxima (not the zeros of the samples before)."""
    import dataclasses
    import math

    from pdav.analysis.sampled.sampled_summary import sampled_summary
    from pdav.integrate.sampled_loop import simulate_sampled
    from pdav.model.implementation import Actuator, Implementation, Sensors
    from pdav.model.params import Segment

    sc = dataclasses.replace(
        pdav.paper_scenario(),
        implementation=Implementation(sample_rate=4000.0),
        sensors=Sensors(gyro_noise_density=1e9),
    )
    s = sampled_summary(simulate_sampled(sc, duration=0.01, steps_per_sample=8))
    assert s.diverged and s.diverged_at_s is not None and 0 < s.diverged_at_s <= 0.01
    assert (
        math.isnan(s.max_pointing_error_percent) and math.isnan(s.max_spin_error) and math.isnan(s.max_torque)
    )
    assert s.to_dict()["max_spin_error"] != 0.0
    with pytest.raises(ParameterError, match="no sample within"):
        dataclasses.replace(pdav.paper_scenario(), implementation=Implementation(sample_rate=1e-12))
    # the constant reference of no duration (the flows' and linearizations') is not a manoeuvre
    hw = dataclasses.replace(pdav.paper_scenario(), implementation=Implementation(sample_rate=1e3))
    dataclasses.replace(hw, reference=Reference(segments=(), hold=0.0))
    with pytest.raises(ParameterError, match="cannot be normalized"):
        Segment(axis=(1e308, 1e308, 0.0))
    with pytest.raises(ParameterError, match="needs an \\[implementation\\]"):  # item 4: the API too
        dataclasses.replace(pdav.paper_scenario(), actuator=Actuator(torque_limit=(0.3, 0.3, 0.3)))


def test_the_api_says_when_it_leaves_the_hardware_out(tmp_path):
    # item 4: pdav.simulate on a scenario with [implementation] and a 0.3 N m torque limit
    # reported 19 N m (the continuous loop) without a word
    import dataclasses
    import warnings

    from pdav.model.implementation import Actuator, Implementation

    sc = dataclasses.replace(
        pdav.paper_scenario(),
        implementation=Implementation(sample_rate=5000.0),
        actuator=Actuator(torque_limit=(0.3, 0.3, 0.3)),
    )
    with pytest.warns(RuntimeWarning, match="ignores the hardware sections; pdav.simulate_sampled"):
        pdav.simulate(sc, duration=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pdav.simulate(sc, duration=0.01, loop="continuous")
        pdav.simulate(pdav.paper_scenario(), duration=0.01)  # no hardware: nothing to say
    with pytest.raises(ParameterError, match="pdav.simulate_sampled"):
        pdav.simulate(sc, duration=0.01, loop="sampled")
    sampled = pdav.simulate_sampled(
        dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, hold=0.0))
    )
    assert float(abs(sampled.torque).max()) <= 0.3 + 1e-12  # the sampled loop applies the limit


def test_the_rest_of_plain_input_gets_one_line(tmp_path):
    # item 11: a nesting too deep for tomllib (RecursionError), a seed beyond int64 (refused
    # after the whole campaign, writing the NetCDF), spins beyond a scenario's cap
    deep = tmp_path / "deep.toml"
    deep.write_text("[plant]\ninertia = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ScenarioError, match="nested too deeply"):
        load_scenario(deep)
    r = run_pdav("sweep", str(deep), timeout=60)
    assert r.returncode == 2 and "nested too deeply" in r.stderr
    from pdav.model.dispersions import CampaignSettings

    CampaignSettings(seed=2**63 - 1)
    with pytest.raises(ScenarioError, match=r"from 0 to 2\*\*63 - 1"):
        CampaignSettings(seed=2**64)
    r = run_pdav("montecarlo", "--seed", str(2**64), "--samples", "2", "--json", cwd=tmp_path, timeout=60)
    assert r.returncode == 2 and "--seed" in r.stderr and not list(tmp_path.glob("montecarlo*"))
    r = run_pdav("basin", "--spins", "1e300", "--points", "4", "--json", timeout=60)
    assert r.returncode == 2 and "at most 1e+07 rad/s" in r.stderr
    r = run_pdav("sampling", "--omega-d", "1e300:1e301:2", "--json", timeout=60)
    assert r.returncode == 2 and "1e+07 rad/s" in r.stderr and "internal" not in r.stderr


def test_paths_and_sizes_are_checked_before_any_work(tmp_path):
    # item 13: a 300-byte name and a 5000-byte path (exit 1 from the OS), a newline in --out
    # (the "wrote ... to" line split in two), a 1e12 Hz loop (out of memory, exit 1)
    for out in (tmp_path / ("a" * 300), tmp_path.joinpath(*["b" * 200] * 25)):
        r = run_pdav("simulate", "--out", str(out), timeout=60)
        assert r.returncode == 2 and "give a shorter one" in r.stderr and len(r.stderr.splitlines()) == 1
    r = run_pdav("simulate", "--out", str(tmp_path / "new\nline"), timeout=120)
    assert r.returncode == 0 and "to " + str(tmp_path) + "/new\\nline" in r.stderr.splitlines()[-1]
    fast = tmp_path / "fast.toml"
    fast.write_text(PAPER_TOML + "[implementation]\nsample_rate = 1e12\n")
    r = run_pdav("simulate", "--scenario", str(fast), "--json", timeout=60)
    assert r.returncode == 2 and "samples over the 4.5 s manoeuvre" in r.stderr


@pytest.mark.parametrize(
    ("call", "words"),
    [
        (lambda: pdav.fibonacci_sphere(10**12), "GiB; the limit is"),
        (lambda: __import__("pdav.analysis.sampled.sampling", fromlist=["x"]).sampling_sweep(
            pdav.paper_scenario(), "abc"), "list of spins"),
    ],
)  # fmt: skip
def test_more_api_misuse_gets_pdavs_own_errors(call, words):
    with pytest.raises(PdavError, match=words):
        call()
