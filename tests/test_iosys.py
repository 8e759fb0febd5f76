"""The closed loop as a python-control NonlinearIOSystem (issue 15 item 5)."""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import pytest

from pdav.analysis.linear.iosys import STATE_LABELS, closed_loop_system, state_from_vector, state_vector
from pdav.integrate.simulate import initial_state, simulate
from pdav.io.scenario import paper_scenario

T = 0.01  # s: 5 time constants of the gamma = 500 /s spin mode, 20 of the tilt modes


@pytest.fixture(scope="module")
def manoeuvre():
    """A recovery manoeuvre: start 0.37 rad off the reference with a rate error."""
    sc = paper_scenario()
    start = dataclasses.replace(sc.initial, rotation_vector=(0.2, -0.1, 0.3), omega=(5.0, -3.0, 990.0))
    sc = dataclasses.replace(sc, initial=start)
    fine = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator, step=sc.integrator.step / 2))
    return sc, simulate(sc, duration=T), simulate(fine, duration=T)


def test_io_response_matches_pdav_simulate(manoeuvre):
    sc, coarse, fine = manoeuvre
    sys = closed_loop_system(sc)
    assert sys.state_labels == list(STATE_LABELS)
    assert sys.input_labels == ["d1", "d2", "d3"] and sys.output_labels == ["e_q1", "e_q2", "e_omega3"]
    x0 = state_vector(*initial_state(sc))
    # DOP853 at rtol 1e-12: its error (~1e-12 * 1000 rad/s) is far below RK4's at h = 5e-6 s
    r = control.input_output_response(
        sys, coarse.t, 0.0, x0, solve_ivp_method="DOP853", solve_ivp_kwargs={"rtol": 1e-12, "atol": 1e-14}
    )
    R, w = state_from_vector(r.states.T)
    # RK4's own error at step h, by Richardson: (16/15) |x_h - x_{h/2}| (1.5e-8 rad/s here)
    est_w = 16.0 / 15.0 * np.max(np.abs(coarse.omega - fine.omega))
    est_r = 16.0 / 15.0 * np.max(np.abs(coarse.R - fine.R))
    d_w = np.max(np.abs(w - coarse.omega))
    d_r = np.max(np.abs(R - coarse.R))
    # the difference is RK4's truncation error (factor 2 for the estimate's own error) ...
    assert d_w <= 2.0 * est_w and d_r <= 2.0 * est_r + 1e-12
    # ... and it shrinks toward the python-control run like h^4 (ratio 16; 8 demanded)
    assert np.max(np.abs(w - fine.omega)) <= d_w / 8.0
    # the outputs are the simulation's errors: e_omega3 of simulate()
    assert np.max(np.abs(r.outputs[2] - coarse.e_omega[:, 2])) <= 2.0 * est_w
    # the manoeuvre is not trivial: |e_q| drops from 0.22 to 0.002 (the s-mode decays at
    # -gamma: exp(-gamma T) = 0.007)
    eq0, eq_end = np.hypot(*r.outputs[:2, 0]), np.hypot(*r.outputs[:2, -1])
    assert eq0 > 0.2 and eq_end < 0.02 * eq0


def test_torque_disturbance_enters_at_the_plant_input():
    """A 1e-6 N m step about e3 at the equilibrium: ``dw3 = d/(J3 gamma) (1 - exp(-gamma t))``
    (the spin loop of the body-frame model, ``dw3_dot = -gamma dw3 + d/J3``)."""
    sc = paper_scenario()
    sys = closed_loop_system(sc)
    t = np.linspace(0.0, 0.01, 101)
    d = 1e-6
    r = control.input_output_response(
        sys, t, np.array([[0.0], [0.0], [d]]) * np.ones((3, t.size)), state_vector(*initial_state(sc)),
        solve_ivp_method="DOP853", solve_ivp_kwargs={"rtol": 1e-12, "atol": 1e-14},
    )  # fmt: skip
    j3, gam = sc.plant.J[2, 2], sc.gains.gamma
    want = d / (j3 * gam) * (1.0 - np.exp(-gam * t))
    # the reference's first segment starts like t^4 and tilts the axis by < 1e-6 rad here;
    # its effect on e_omega3 is second order, so 1e-4 of the response is ample
    assert np.max(np.abs(r.outputs[2] - want)) <= 1e-4 * np.max(want)
