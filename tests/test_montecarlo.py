"""Monte Carlo campaigns (issue 16): statistics, reproducibility, a known failure fraction,
bad input, and worst-case files that reproduce their metrics.

The sampled campaigns here run the loop at 4 kHz for 0.05 s (200 periods) with 5 RKMK4
steps per period, so each run takes milliseconds (one continuous-loop campaign runs 0.02 s);
the default campaign is only loaded and drawn, never flown. The file takes about 15 s.
"""

from __future__ import annotations

import gc
import json
import math
import tomllib

import numpy as np
import pytest
from _cli import run_pdav

from pdav.analysis.robustness.montecarlo import (
    draw_sample,
    evaluate_scenarios,
    load_campaign,
    parse_campaign,
    run_montecarlo,
    wilson_interval,
)
from pdav.errors import ScenarioError
from pdav.io.scenario import load_scenario, parse_scenario

BASE = """
[campaign]
samples = {samples}
seed = {seed}
duration = 0.05
steps_per_sample = 5
chunk_samples = {chunk}

[implementation]
sample_rate = 4000.0
"""


def _campaign(dispersions: str, spec: str, *, samples=6, seed=3, chunk=6, extra=""):
    text = BASE.format(samples=samples, seed=seed, chunk=chunk) + extra
    text += "\n[dispersions]\n" + dispersions + "\n[specification]\n" + spec
    return parse_campaign(tomllib.loads(text), None, "test.toml")


MIXED = """
"plant.inertia_moments" = { distribution = "normal", std = 0.02, apply = "relative" }
"plant.inertia_tilt" = { distribution = "normal", std = 5e-4, apply = "offset" }
"sensors.gyro_noise_density" = { distribution = "lognormal", sigma = 0.3, apply = "factor" }
"gains.eta" = { distribution = "uniform", low = 10e3, high = 14e3, apply = "value" }
"""
MIXED_SPEC = "max_pointing_error_percent = 1e-5\nmax_torque = 0.01\n"
NOISY = "\n[sensors]\ngyro_noise_density = 1e-4\n"


# -- statistics -----------------------------------------------------------------------------


def _wilson_by_roots(k: int, n: int, z: float) -> tuple[float, float]:
    """The Wilson interval as the two roots of (p_hat - p)^2 = z^2 p (1 - p) / n, solved as
    a quadratic in p by numpy: an independent route to the closed form under test."""
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    r = np.sort(np.roots([a, b, c]).real)
    return float(r[0]), float(r[1])


@pytest.mark.parametrize(("k", "n"), [(0, 10), (8, 10), (5, 10), (37, 50), (990, 1000)])
def test_wilson_interval_matches_the_quadratic_and_contains_the_estimate(k, n):
    from scipy.stats import norm

    lo, hi = wilson_interval(k, n)
    rlo, rhi = _wilson_by_roots(k, n, float(norm.ppf(0.975)))
    assert lo == pytest.approx(rlo, abs=1e-12) and hi == pytest.approx(rhi, abs=1e-12)
    assert lo <= k / n <= hi


def test_wilson_hand_values_and_narrowing():
    z = 1.959963984540054  # the 97.5 % normal quantile
    assert wilson_interval(0, 10) == pytest.approx((0.0, z * z / (10 + z * z)), abs=1e-12)  # k = 0
    assert wilson_interval(10, 10) == pytest.approx((10 / (10 + z * z), 1.0), abs=1e-12)  # k = n
    widths = [np.diff(wilson_interval(4 * m, 5 * m))[0] for m in (2, 20, 200, 2000)]  # p_hat = 0.8
    assert all(a > b for a, b in zip(widths, widths[1:], strict=False))
    # for large n the width approaches the normal one 2 z sqrt(p q / n)
    assert widths[-1] == pytest.approx(2 * z * math.sqrt(0.8 * 0.2 / 10000), rel=1e-3)


# -- reproducibility ------------------------------------------------------------------------


def _same(a, b) -> None:
    da, db = a.to_xarray(), b.to_xarray()
    for name in da.data_vars:
        np.testing.assert_array_equal(da[name].values, db[name].values, err_msg=name)


def test_same_seed_same_numbers_whatever_the_chunking_and_scheduler(tmp_path):
    from pdav.integrate.cluster import open_client

    ref = run_montecarlo(_campaign(MIXED, MIXED_SPEC, chunk=6, extra=NOISY))
    assert ref.samples == 6 and np.ptp(ref.metrics.pointing_error_percent) > 0  # samples differ
    # the work it reports: 0.05 s at 4 kHz is 200 periods of 5 RKMK4 steps, for each sample
    assert not ref.metrics.diverged.any() and ref.steps == 6 * 200 * 5
    d = ref.to_dict()
    assert d["steps"] == 6000 and d["steps_per_second"] == pytest.approx(6000 / ref.wall_time)
    for chunk in (1, 4):
        _same(ref, run_montecarlo(_campaign(MIXED, MIXED_SPEC, chunk=chunk, extra=NOISY)))
    camp = _campaign(MIXED, MIXED_SPEC, chunk=2, extra=NOISY)
    with open_client("local", n_workers=2, processes=False) as client:
        _same(ref, run_montecarlo(camp, client=client))
    gc.collect()
    # resumable: a second run into the same folder loads every chunk and changes nothing
    first = run_montecarlo(camp, tmp_path / "out")
    again = run_montecarlo(camp, tmp_path / "out")
    assert (first.computed_chunks, again.computed_chunks, again.reused_chunks) == (3, 0, 3)
    assert (first.steps, again.steps) == (6000, 0)  # a reused chunk took no steps in this run
    _same(ref, again)
    # a larger campaign reuses the chunks of the smaller one: its first samples are the same
    more = run_montecarlo(camp.with_settings(samples=8), tmp_path / "out")
    assert (more.reused_chunks, more.computed_chunks, more.steps) == (3, 1, 2 * 1000)
    np.testing.assert_array_equal(more.utilisation[:6], ref.utilisation)
    # and a smaller one takes its first samples from the larger one's chunks, recomputing none
    fewer = run_montecarlo(camp.with_settings(samples=5), tmp_path / "out")
    assert (fewer.reused_chunks, fewer.computed_chunks) == (3, 0)
    np.testing.assert_array_equal(fewer.utilisation, ref.utilisation[:5])
    # a different seed gives different vehicles
    other = run_montecarlo(camp.with_settings(seed=4))
    assert not np.array_equal(other.values, ref.values)


def test_a_corrupted_chunk_is_recomputed_with_a_warning(tmp_path):
    camp = _campaign(MIXED, MIXED_SPEC, chunk=3, extra=NOISY)
    ref = run_montecarlo(camp, tmp_path)
    (tmp_path / "chunks" / "chunk_00001.nc").write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="chunk_00001.nc: unreadable"):
        res = run_montecarlo(camp, tmp_path)
    assert (res.reused_chunks, res.computed_chunks) == (1, 1)
    _same(ref, res)


# -- a failure fraction known from the drawn parameters ------------------------------------------


def test_pass_rate_equals_the_fraction_predicted_from_the_drawn_torque_limits():
    """Torque limit drawn uniformly around the peak demand of this run, ``max_torque`` spec
    L below it. The applied torque is ``clip(u_k, -limit, limit)``, so a sample whose limit
    is below L stays below L (passes); one with limit >= L either saturates (peak = its
    limit >= L) or does not (peak = the unsaturated peak > L): it fails. The pass rate is
    then exactly the fraction of drawn limits below L, with the limits drawn here
    independently by the documented rule (sample i: default_rng(SeedSequence(seed,
    spawn_key=(i,))))."""
    nominal = _campaign(
        '"gains.eta" = { distribution = "uniform", low = 12e3, high = 12e3, apply = "value" }',
        "max_torque = 1.0",
        samples=1,
    )
    free = evaluate_scenarios(
        [nominal.base], duration=0.05, steps_per_sample=5, specification=nominal.specification
    ).torque[0]
    fy = float(free[1])
    assert free[0] < 0.5 * fy and free[2] < 0.5 * fy  # only the y axis can saturate below
    low, high, L = 0.6 * fy, 1.3 * fy, 0.9 * fy
    disp = (
        f'"actuator.torque_limit" = {{ distribution = "uniform", low = {low!r}, high = {high!r}, '
        'apply = "value", common = true }'
    )
    n, seed = 40, 11
    camp = _campaign(disp, f"max_torque = {L!r}", samples=n, seed=seed, chunk=20)
    res = run_montecarlo(camp)
    limits = np.array(
        [
            np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(i,))).uniform(low, high, 1)[0]
            for i in range(n)
        ]
    )
    np.testing.assert_array_equal(res.values[:, 0], limits)
    expected = limits < L
    assert 0.1 < expected.mean() < 0.9  # the set is known to fail for part of the draws
    np.testing.assert_array_equal(res.passed, expected)
    assert res.probability == pytest.approx(expected.mean(), abs=0)
    # and the metric itself: the saturated axis peaks at exactly its limit, others as free
    sat = limits < fy
    np.testing.assert_array_equal(res.metrics.torque[sat, 1], limits[sat])
    np.testing.assert_allclose(
        res.metrics.torque[~sat], np.broadcast_to(free, (int((~sat).sum()), 3)), rtol=1e-12
    )
    d = res.to_dict()
    assert d["probability_meeting_spec"] == expected.mean() and d["pass_rates"] == {"torque": expected.mean()}
    assert d["sensitivity"]["ranking"][0]["parameter"] == "actuator.torque_limit"
    assert d["sensitivity"]["ranking"][0]["rho"] > 0.5  # a higher limit, a higher peak torque


# -- drawing: unphysical vehicles are redrawn and counted -----------------------------------------


def test_unphysical_inertias_are_redrawn_and_counted():
    """30 % moment errors break the triangle inequality of the paper's J (moments 3.5, 6.1,
    8.8e-5) often, and leave no real body with the mass and arm more often still; the
    rejections are counted by replaying the documented rule here: the principal moments
    are dispersed about the principal axes ``V`` of the given (pivot) inertia, then
    ``J - m d^2 diag(1, 1, 0)`` must be a real inertia."""
    camp = _campaign(
        '"plant.inertia_moments" = { distribution = "normal", std = 0.3, apply = "relative" }',
        "max_torque = 1.0",
        samples=1,
    )
    m0, V = np.linalg.eigh(np.asarray(camp.base.plant.inertia))
    md2 = camp.base.plant.mass * camp.base.plant.arm**2
    total = 0
    children = np.random.SeedSequence(3).spawn(40)
    for i in range(40):
        s = draw_sample(camp, i)
        rng = np.random.default_rng(children[i])  # the i-th child of SeedSequence(seed).spawn
        rejected = 0
        while True:
            m = m0 * (1 + 0.3 * rng.standard_normal(3))
            # the draw's J about the pivot, then the body it leaves about the centre of mass
            J = V @ np.diag(m) @ V.T
            c = np.linalg.eigvalsh(J - md2 * np.diag([1.0, 1.0, 0.0]))
            body = c.min() > 0 and c.max() <= c.sum() - c.max() + 1e-12 * c.max()
            if m.min() > 0 and m.max() <= m.sum() - m.max() and body:
                break
            rejected += 1
        assert s.rejections == rejected
        np.testing.assert_allclose(np.sort(np.linalg.eigvalsh(s.scenario.plant.J)), np.sort(m), rtol=1e-12)
        total += rejected
    assert total > 0


# -- bad input --------------------------------------------------------------------------------


BAD = [
    ('"plant.colour" = { distribution = "normal", std = 1, apply = "offset" }', "unknown parameter"),
    ('"plant.mass" = { distribution = "gauss", std = 1, apply = "offset" }', "distribution"),
    ('"plant.mass" = { distribution = "normal", std = 0.1 }', "apply"),
    ('"plant.mass" = { distribution = "normal", std = -1, apply = "offset" }', "std"),
    ('"plant.mass" = { distribution = "uniform", low = 2, high = 1, apply = "value" }', "low <= high"),
    ('"plant.mass" = { distribution = "normal", std = 1, apply = "offset", common = true }', "single number"),
    ('"actuator.bandwidth_hz" = { distribution = "normal", std = 1, apply = "relative" }', "nominal value"),
    ('"model.arm_offset" = { distribution = "normal", std = 1, apply = "relative" }', "nominal value 0"),
    ('"gains.eta" = { distribution = "uniform", low = -2, high = -1, apply = "value" }', "unphysical"),
]


@pytest.mark.parametrize(("disp", "needle"), BAD)
def test_bad_dispersions_give_one_clear_line(disp, needle):
    with pytest.raises(ScenarioError, match=needle) as e:
        _campaign(disp, "max_torque = 1.0")
    assert "\n" not in str(e.value) and len(str(e.value)) < 400


def test_bad_specification_and_settings_give_one_clear_line():
    good = '"plant.mass" = { distribution = "normal", std = 0.001, apply = "offset" }'
    for spec, needle in [
        ("", "gives no limit"),
        ("max_torque = [1, 2]", "3 numbers"),
        ("max_settling_time = 1.0", "go together"),
        ("max_spin_error = -1", "positive"),
        ("spin_error_after = 1.0\nmax_spin_error = 1", "not before the end"),
    ]:
        with pytest.raises(ScenarioError, match=needle):
            _campaign(good, spec)
    with pytest.raises(ScenarioError, match="samples"):
        _campaign(good, "max_torque = 1", samples=0)
    with pytest.raises(ScenarioError, match="at most 1e"):  # refused before any allocation
        _campaign(good, "max_torque = 1").with_settings(samples=10**12)
    # a scenario file with a bad [dispersions] is refused by every reader of scenarios
    with pytest.raises(ScenarioError, match=r"\[dispersions\]"):
        parse_scenario({"dispersions": {"plant.mass": {"distribution": "normal"}}})
    # and the campaign tables leave the scenario itself unchanged
    assert parse_scenario({"specification": {"max_torque": 1.0}}) == parse_scenario({})


def test_cli_bad_campaign_is_one_line_exit_2_nothing_written(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        '[dispersions]\n"plant.mass" = { distribution = "normal", std = 0.1 }\n'
        "[specification]\nmax_torque = 1.0\n"
    )
    out = tmp_path / "out"
    p = run_pdav("montecarlo", "--scenario", str(bad), "--out", str(out), timeout=120)
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr and "apply" in lines[0], p.stderr
    assert not out.exists()


# -- worst cases as files; the CLI ----------------------------------------------------------------


def test_cli_writes_reproducible_worst_cases(tmp_path):
    camp_file = tmp_path / "camp.toml"
    camp_file.write_text(
        BASE.format(samples=5, seed=2, chunk=5)
        + NOISY
        + "\n[dispersions]\n"
        + MIXED
        + "\n[specification]\n"
        + MIXED_SPEC
    )
    out = tmp_path / "out"
    p = run_pdav(
        "montecarlo", "--scenario", str(camp_file), "--samples", "4", "--out", str(out), "--json", timeout=300
    )
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    for key in (
        "samples",
        "seed",
        "probability_meeting_spec",
        "confidence_interval",
        "pass_rates",
        "worst",
        "sensitivity",
    ):
        assert key in d
    assert d["samples"] == 4 and d["seed"] == 2 and len(d["worst"]) == 4
    lo, hi = d["confidence_interval"]
    assert lo <= d["probability_meeting_spec"] <= hi
    assert (out / "montecarlo.json").is_file() and (out / "montecarlo.nc").is_file()
    assert (out / "montecarlo_metrics.png").is_file() and (out / "montecarlo_sensitivity.png").is_file()
    camp = load_campaign(camp_file).with_settings(samples=4)
    w = d["worst"][0]
    sc = load_scenario(out / w["file"])
    assert sc == draw_sample(camp, w["sample"]).scenario  # the file is the drawn vehicle exactly
    m = evaluate_scenarios([sc], duration=0.05, steps_per_sample=5, specification=camp.specification)
    assert float(m.pointing_error_percent[0]) == w["metrics"]["pointing_error_percent"]
    assert [float(x) for x in m.torque[0]] == w["metrics"]["torque"]
    assert float(m.spin_error[0]) == w["metrics"]["spin_error"]


def test_continuous_loop_campaign_and_settling_time():
    """Without [implementation] each sample runs the continuous loop (pdav.simulate): the
    metrics are its per-step maxima, and the settling time is the first output instant
    after which Psi% stays at or below the threshold (checked on the run itself)."""
    from pdav.integrate.simulate import simulate

    text = """
[campaign]
samples = 3
duration = 0.02
[initial]
rotation_vector = [0.001, 0.0, 0.0]
[dispersions]
"initial.rotation_vector" = { distribution = "normal", std = 1e-3, apply = "offset" }
[specification]
max_settling_time = 0.01
settling_threshold_percent = 1e-6
max_pointing_error_deg = 0.2
"""
    camp = parse_campaign(tomllib.loads(text), None, "t")
    res = run_montecarlo(camp)
    assert res.to_dict()["loop"] == "continuous"
    for i in range(3):
        r = simulate(draw_sample(camp, i).scenario, duration=0.02)
        assert res.metrics.pointing_error_deg[i] == np.degrees(np.arccos(1 - r.step_max[:, 0].max()))
        np.testing.assert_array_equal(res.metrics.torque[i], r.step_max[:, 2:5].max(axis=0))
        ts = res.metrics.settling_time[i]
        k = int(np.argmin(np.abs(r.t - ts)))
        assert 0 < k and r.t[k] == ts
        assert np.all(50 * r.Psi[k:] <= 1e-6) and 50 * r.Psi[k - 1] > 1e-6


def test_default_campaign_is_the_paper_on_hardware(tmp_path):
    """The shipped campaign: the paper's vehicle and manoeuvre (paper.toml unchanged) at
    4 kHz, about 2.9x the critical zero-order-hold rate 1386 Hz of docs/implementation.md,
    with realistic spreads that give physical vehicles without redraws."""
    from pdav.analysis.robustness.montecarlo import is_campaign
    from pdav.io.scenario import paper_scenario

    camp = load_campaign(None)
    paper = paper_scenario()
    assert camp.base.plant == paper.plant and camp.base.reference == paper.reference
    assert camp.base.gains == paper.gains and camp.base.controller_model is None
    assert camp.base.implementation.sample_rate == 4000.0 and camp.duration == paper.reference.duration
    assert camp.settings.samples == 256 and camp.sampled
    assert all(draw_sample(camp, i).rejections == 0 for i in range(50))
    # a drawn vehicle (dispersed plant, nominal model, delay, actuator, sensors with their
    # own seed) written as a scenario file reads back to the same scenario, bit for bit
    from pdav.io.scenario import scenario_toml

    sc = draw_sample(camp, 7).scenario
    assert sc.controller_model == paper.plant and sc.plant != paper.plant and sc.actuator is not None
    g = tmp_path / "s.toml"
    g.write_text(scenario_toml(sc, "a header\nof two lines"))
    assert load_scenario(g) == sc
    assert not is_campaign(None)
    f = tmp_path / "c.toml"
    f.write_text('[dispersions]\n"plant.mass" = { distribution = "normal", std = 1e-3, apply = "offset" }\n')
    assert is_campaign(f) and load_scenario(f) == parse_scenario({})  # the tables leave it alone


def test_cli_flags_a_gyro_range_below_the_spin(tmp_path):
    """Every command that reads a scenario flags a saturating gyro: montecarlo too."""
    f = tmp_path / "gyro.toml"
    f.write_text(
        "[campaign]\nsamples = 2\nduration = 0.01\n[implementation]\nsample_rate = 4000.0\n"
        "[sensors]\ngyro_range = 35.0\n"
        '[dispersions]\n"plant.mass" = { distribution = "normal", std = 0.02, apply = "relative" }\n'
        "[specification]\nmax_torque = 1.0\n"
    )
    p = run_pdav("montecarlo", "--scenario", str(f), "--out", str(tmp_path / "out"), "--json", timeout=120)
    assert p.returncode == 0, p.stderr
    assert "gyro_range = 35 rad/s" in p.stderr and "saturates" in p.stderr


def test_json_alone_writes_nothing(tmp_path):
    """Issue 25 item 5: ``--json`` without ``--out`` prints the result and leaves no folder."""
    p = run_pdav("montecarlo", "--samples", "2", "--json", cwd=tmp_path, timeout=300)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["samples"] == 2 and 0.0 <= d["probability_meeting_spec"] <= 1.0
    assert list(tmp_path.iterdir()) == []


def test_a_plain_scenario_is_dispersed_relative_to_itself_and_held_to_its_own_run():
    # issue 25: a scenario without [dispersions] was refused; the shipped campaign's absolute
    # numbers (a 2 mm arm, 3e-4 % of pointing error) fit only the paper's vehicle
    from pdav.analysis.robustness.default_campaign import MARGIN

    data = {
        "plant": {"mass": 0.05, "arm": 0.01},
        "reference": {"hold": 0.05, "segments": [{"axis": [1, 0, 0], "angle_deg": 20, "duration": 0.1}]},
        "implementation": {"sample_rate": 5000.0, "delay": 2e-5},
        "actuator": {"torque_limit": [0.5, 0.5, 0.5]},
        "campaign": {"samples": 6, "seed": 3},
    }
    with pytest.warns(UserWarning, match="pdav's default spreads relative to this vehicle"):
        camp = parse_campaign(data, None, "plain.toml")
    names = {d.parameter for d in camp.dispersions}
    assert {"plant.inertia_moments", "plant.arm", "implementation.delay", "actuator.torque_limit"} <= names
    assert "sensors.gyro_bias" not in names  # the scenario has no [sensors]
    # the delay spreads to twice the scenario's, the arm by 20 % of itself (0.2 x 1 cm)
    delay = next(d for d in camp.dispersions if d.parameter == "implementation.delay").distribution
    assert (delay.low, delay.high) == (0.0, 4e-5)
    # the specification: MARGIN times the nominal vehicle's own errors, by an independent run
    nominal = evaluate_scenarios(
        [camp.base],
        duration=camp.duration,
        steps_per_sample=camp.steps_per_sample,
        specification=camp.specification,
    )
    spec = camp.specification
    assert spec.max_pointing_error_deg == pytest.approx(
        MARGIN * float(nominal.pointing_error_deg[0]), rel=1e-12
    )
    assert spec.max_spin_error == pytest.approx(MARGIN * float(nominal.spin_error[0]), rel=1e-12)
    res = run_montecarlo(camp, None)
    assert res.samples == 6 and res.passed.shape == (6,)
    # the nominal vehicle itself passes its own specification, with the margin to spare
    assert np.all(camp_ratio(nominal, spec) <= 1.0 / MARGIN + 1e-12)


def camp_ratio(m, spec) -> np.ndarray:
    """Each criterion's metric over its limit (below 1: met)."""
    return np.array(
        [m.pointing_error_deg[0] / spec.max_pointing_error_deg, m.spin_error[0] / spec.max_spin_error]
    )
