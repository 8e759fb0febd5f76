"""Vehicles far from the paper's (issue 25): the radar, an 8 kg head at 60 rad/s with slow
gains. What a new user met with it: `pdav margins` reported unconfirmed margins without a
word. (The fast motor whose 20 kHz output once sized a 1000 s confirmation run out of
memory, and a slow head, go through every command and the report in
tests/test_vehicle_motor.py and tests/test_vehicle_head.py.)
"""

from __future__ import annotations

import json

from _cli import run_pdav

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
