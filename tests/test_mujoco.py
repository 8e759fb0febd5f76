"""MuJoCo as an independent engine (issue 22): the MJCF export, the adapter and the cross-check.

MuJoCo was written by others: it forms the pivot inertia from ``<inertial>`` (the
centre-of-mass inertia at ``d e3``) by its own parallel-axis computation, and integrates
gravity, the gyroscopic term and the ball joint's quaternion with its own RK4. What pdav
integrates must agree with it: the mass matrix with ``J_P`` to rounding, the accelerations
with eq:eom to rounding, and the closed loops (eq:u at every RK4 stage in MuJoCo, pdav's
RKMK4) to their integrators' difference. That difference is MuJoCo's: against pdav at a
quarter of the step, pdav's RKMK4 is fourth order in R (1.7e-11, 1.0e-12 at 10 and 5 us on
the vehicle below) and MuJoCo's RK4 of the ball joint's quaternion third order (1.6e-8,
2.0e-9, 2.5e-10 at 10, 5, 2.5 us), its largest error in the first strong transient. At the
scenario's 5 us step the bound 1e-8 keeps a factor 5 on MuJoCo's.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _cli import run_pdav

from pdav.model.arrays import flat_plant_values
from pdav.model.backends import numpy_backend
from pdav.model.params import Initial, Plant, Reference, Scenario, Segment

mujoco = pytest.importorskip("mujoco", reason="MuJoCo is not installed (pip install 'pdav[mujoco]')")

from pdav.interop.crosscheck import crosscheck  # noqa: E402
from pdav.interop.mujoco import PdavController, load_model  # noqa: E402

# a vehicle far from the paper's: 0.3 kg CAD body 4 cm out, thrust and drag torque, unequal
# friction (applied by the adapter), slower spin, an initial tilt and rate
CAD = Plant(
    inertia=((2.0e-4, 0.3e-4, 0.0), (0.3e-4, 2.6e-4, 0.0), (0.0, 0.0, 3.1e-4)),
    inertia_about="centre_of_mass",
    mass=0.3,
    arm=0.04,
    thrust=(0.2, -0.1, 3.0),
    propeller_torque=(1e-4, -2e-4, 4e-3),
    friction=(2e-6, 1e-6, 5e-6),
)
SHORT = Reference(
    spin=600.0, hold=0.02, segments=(Segment(axis=(1.0, 1.0, 0.0), angle_deg=30.0, duration=0.08),)
)


def vehicle() -> Scenario:
    return Scenario(plant=CAD, reference=SHORT, initial=Initial(rotation_vector=(0.05, -0.02, 0.1)))


@pytest.mark.parametrize("plant", [Scenario().plant, CAD, dataclasses.replace(CAD, friction=(3e-6,) * 3)])
def test_mjcf_mass_matrix_is_the_pivot_inertia(plant):
    sc = Scenario(plant=plant)
    model, data = load_model(sc)
    M = np.zeros((3, 3))
    mujoco.mj_fullM(model, data, M)
    np.testing.assert_allclose(M, plant.J, rtol=1e-13, atol=1e-20)
    damping = model.dof_damping
    if len(set(plant.friction)) == 1:
        np.testing.assert_allclose(damping, plant.friction, rtol=0)  # equal friction: the joint's
    else:
        np.testing.assert_array_equal(damping, 0.0)  # the adapter's


def test_mujoco_accelerations_are_eq_eom():
    """At random states, MuJoCo's qacc under the adapter's forces is eq:eom_1's omega_dot."""
    sc = vehicle()
    model, data = load_model(sc)
    ctl = PdavController(sc, model)
    npb = numpy_backend()
    flat = flat_plant_values(sc.plant)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.normal(size=4)
        data.qpos[:] = q / np.linalg.norm(q)
        data.qvel[:] = rng.normal(size=3) * (1.0, 2.0, 300.0)
        data.time = rng.uniform(0.0, 0.1)
        mujoco.mj_forward(model, data)
        ctl(model, data)
        mujoco.mj_forward(model, data)
        R = data.xmat[ctl._body].copy()
        w = data.qvel.copy()
        want = np.array(npb.plant_omega_dot(flat, tuple(R), tuple(w), tuple(ctl.last_u)))
        np.testing.assert_allclose(data.qacc, want, rtol=1e-10, atol=1e-9 * np.abs(want).max())
        # and the applied torque is eq:u of the controller's model at that state and time
        np.testing.assert_allclose(ctl.last_u, ctl.torque(data.time, R.reshape(3, 3), w), rtol=0, atol=0)


def test_crosscheck_agrees_on_a_vehicle_of_its_own():
    res = crosscheck(vehicle())
    assert res.max_rotation_difference < 1e-8
    assert res.max_omega_difference < 1e-6  # rad/s, against rates of 600 rad/s
    for key, ours in res.tracking["pdav"].items():
        assert res.tracking["mujoco"][key] == pytest.approx(ours, rel=1e-5), key
    assert res.tracking["pdav"]["max_torque"] > 0.01  # the manoeuvre drives the body
    assert max(res.orthogonality.values()) < 1e-12
    ds = res.to_xarray()
    assert ds["rotation_difference"].attrs["units"] == "1" and ds.t.attrs["units"] == "s"
    assert float(ds["rotation_difference"].max()) == res.max_rotation_difference


def test_callback_is_put_back_and_step_mode_holds_the_torque():
    sc = vehicle()
    model, data = load_model(sc)
    ctl = PdavController(sc, model)

    def other(m, d):  # a user's own callback
        pass

    mujoco.set_mjcb_control(other)
    try:
        with ctl.installed():
            assert mujoco.get_mjcb_control() is ctl
        assert mujoco.get_mjcb_control() is other
    finally:
        mujoco.set_mjcb_control(None)
    # once per step: the torque held over each 5 us step, a zero-order hold at 200 kHz whose
    # first-order error (measured 1e-6 in R after 0.02 s) stands far above the staged loop's
    ctl.step(model, data, 4000)
    assert data.time == pytest.approx(0.02, abs=1e-12)
    staged = crosscheck(sc, duration=0.02)
    held = np.abs(data.xmat[ctl._body].reshape(3, 3) - _pdav_R(sc, 0.02)).max()
    assert staged.max_rotation_difference < 1e-8 and 100 * staged.max_rotation_difference < held < 1e-4


def _pdav_R(sc: Scenario, t: float) -> np.ndarray:
    from pdav.integrate.simulate import simulate

    return simulate(sc, duration=t).R[-1]


def test_cli_export_and_crosscheck(tmp_path):
    r = run_pdav("export", "mjcf", "--out", str(tmp_path / "m"), "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["timestep"] == 5e-6
    xml = (tmp_path / "m" / "plant.xml").read_text()
    assert "qfrc_applied" in xml and 'integrator="RK4"' in xml
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "m" / "plant.xml"))
    assert m.nq == 4 and m.nv == 3 and m.opt.timestep == 5e-6

    f = tmp_path / "vehicle.toml"
    from pdav.io.scenario import scenario_toml

    f.write_text(scenario_toml(vehicle()))
    r = run_pdav("crosscheck", "--engine", "mujoco", "--scenario", str(f), "--duration", "0.02", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["max_rotation_difference"] < 1e-8 and d["samples"] == 201
