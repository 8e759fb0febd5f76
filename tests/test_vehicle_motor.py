"""A small fast motor through every command and the report (issue 25).

A 10 g bell at 3000 rad/s with the paper's gains, thrust and drag torque, a 25 kHz output
rate and a 10 kHz loop with a 20 us delay: the paper's own time scales, three times its
spin, a body 25 times lighter in inertia."""

from __future__ import annotations

import json

import pytest
from _vehicle import check_vehicle, run_vehicle

MOTOR = """
[plant]
inertia = [[1.5e-6, 0.0, 0.0], [0.0, 1.6e-6, 0.0], [0.0, 0.0, 2.6e-6]]
inertia_about = "centre_of_mass"
mass = 0.01
arm = 0.006
thrust = [0.0, 0.0, 0.5]
propeller_torque = [0.0, 0.0, 2e-5]
[reference]
spin = 3000.0
hold = 0.05
segments = [{axis = [1, 0, 0], angle_deg = 30, duration = 0.1}]
[integrator]
step = 2e-6
sample_rate = 25000.0
[initial]
omega = [0.0, 0.0, 3000.0]
[implementation]
sample_rate = 10000.0
delay = 2e-5
"""


@pytest.fixture(scope="module")
def motor(tmp_path_factory):
    return run_vehicle(MOTOR, tmp_path_factory.mktemp("motor"))


def test_the_motor_goes_through_every_command_and_the_report(motor):
    check_vehicle(motor)


def test_the_motors_sweeps_contain_its_spin_and_its_boundary_is_confirmed(motor):
    # the 25 kHz output rate once sized a 1000 s confirmation run out of memory
    d = json.loads(motor["json"]["sampling"])
    assert d["stable"] and d["confirmed_below"] and d["confirmed_above"]
    assert 1000.0 < d["critical_sample_rate_hz"] < 10000.0
    spins = json.loads((motor["report"] / "summary.json").read_text())["linearize"]["stability_sweep"][
        "omega_d"
    ]
    assert min(spins) < 1020.6 < 3000.0 < max(spins)  # the frozen threshold and the spin inside
