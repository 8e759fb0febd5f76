"""Vehicles far from the paper's (issue 25): a small fast motor and a slow heavy head.

The drone: a 12 g motor bell at 2500 rad/s with the paper's gains and a 20 kHz output
rate; the radar: an 8 kg head at 60 rad/s with slow gains. What a new user met with them:
`pdav sampling` refused the drone (its confirmation sized a 1000 s hold at the scenario's
output rate), and `pdav margins` reported unconfirmed margins without a word.
"""

from __future__ import annotations

import json

from _cli import run_pdav

DRONE = """
[plant]
inertia = [[2.0e-6, 0.0, 0.0], [0.0, 2.2e-6, 0.0], [0.0, 0.0, 3.5e-6]]
inertia_about = "centre_of_mass"
mass = 0.012
arm = 0.008
[reference]
spin = 2500.0
hold = 0.1
segments = [{axis = [1, 0, 0], angle_deg = 30, duration = 0.2}]
[integrator]
step = 2.5e-6
sample_rate = 20000.0
[implementation]
sample_rate = 8000.0
"""

RADAR = """
[plant]
inertia = [[0.05, 0.0, 0.0], [0.0, 0.06, 0.0], [0.0, 0.0, 0.08]]
inertia_about = "centre_of_mass"
mass = 8.0
arm = 0.05
[gains]
Lambda = 400.0
eta = 20.0
gamma = 10.0
[reference]
spin = 60.0
hold = 1.0
segments = [{axis = [1, 0, 0], angle_deg = 20, duration = 1.0}]
[integrator]
step = 1e-4
sample_rate = 1000.0
"""


def test_sampling_runs_on_a_fast_motor_with_a_fast_output_rate(tmp_path):
    f = tmp_path / "drone.toml"
    f.write_text(DRONE)
    r = run_pdav("sampling", "--scenario", str(f), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["stable"] and d["confirmed_below"] and d["confirmed_above"]
    assert 1000.0 < d["critical_sample_rate_hz"] < 8000.0


def test_margins_say_what_simulation_did_not_confirm(tmp_path):
    f = tmp_path / "radar.toml"
    f.write_text(RADAR)
    r = run_pdav("margins", "--scenario", str(f), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    bad = [c for c in d["checks"] if not c["confirmed"]]
    assert not d["all_confirmed"] and bad
    lines = [x for x in r.stderr.splitlines() if "NOT confirmed" in x]
    assert len(lines) == 1 and f"{len(bad)} of {len(d['checks'])} margin checks" in lines[0]


def test_a_plant_without_mass_or_arm_is_told_the_defaults(tmp_path):
    f = tmp_path / "only_inertia.toml"
    f.write_text("[plant]\ninertia = [[4e-5, 0, 0], [0, 7e-5, 0], [0, 0, 6.5e-5]]\nmass = 0.02\n")
    r = run_pdav("export", "mjcf", "--scenario", str(f), "--out", str(tmp_path / "m"), "--json")
    assert r.returncode == 0, r.stderr
    lines = [x for x in r.stderr.splitlines() if "gives no" in x]
    assert (
        len(lines) == 1
        and "no arm" in lines[0]
        and "arm = 0.01 m is used" in lines[0]
        and "mass" not in lines[0]
    )
    f.write_text("[plant]\nmass = 0.02\narm = 0.01\n")  # both given: no word
    r = run_pdav("export", "mjcf", "--scenario", str(f), "--out", str(tmp_path / "m2"), "--json")
    assert r.returncode == 0 and "gives no" not in r.stderr
