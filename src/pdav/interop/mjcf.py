"""The scenario's plant as an MJCF model (MuJoCo's XML): ``pdav export mjcf``.

The body turns on a ``ball`` joint at the pivot; its ``<inertial>`` sits at the centre of
mass ``d e3`` with the centre-of-mass inertia ``J_com`` and the mass ``m``, so that MuJoCo
forms the pivot inertia ``J_P = J_com + m (d^2 I - d d^T)`` (the ``J`` of eq:eom) itself,
by the parallel-axis theorem: an independent computation of what pdav integrates. Gravity,
the scenario's step and MuJoCo's RK4; no contact, no limits. MJCF has no place for a force
fixed in body axes (the propeller's thrust and drag torque, eq:eom_1) nor for the control
torque: :mod:`pdav.interop.mujoco` applies them, and the friction ``-diag(c) omega`` when
its three coefficients differ (equal ones are the joint's ``damping``).

Written without MuJoCo: the text is built here and only read by MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pdav._version import __version__
from pdav.model.params import Plant, Scenario

__all__ = ["MjcfModel", "mjcf_model", "friction_as_damping", "initial_qpos_qvel", "BODY", "JOINT"]

#: names in the written model, for a user's code (``model.body(BODY)``)
BODY, JOINT = "rotor", "pivot"


def friction_as_damping(plant: Plant) -> float | None:
    """The joint ``damping`` (N m s/rad) that holds the plant's friction, or ``None`` when
    the three coefficients differ (MuJoCo's damping of a ball joint is one number for its
    three degrees of freedom; the adapter then applies ``-diag(c) omega``)."""
    c = plant.friction
    return float(c[0]) if c[0] == c[1] == c[2] else None


def initial_qpos_qvel(sc: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's initial state in MuJoCo's coordinates of the ball joint: ``qpos`` the
    unit quaternion ``(w, x, y, z)`` of ``R0`` (body to inertial), ``qvel`` the body rate."""
    from scipy.spatial.transform import Rotation

    from pdav.integrate.simulate import initial_state

    R0, w0 = initial_state(sc)
    x, y, z, w = Rotation.from_matrix(R0).as_quat()
    q = np.array([w, x, y, z])
    return q * np.sign(q[0] or 1.0), np.asarray(w0, dtype=float)


@dataclass(frozen=True)
class MjcfModel:
    """An MJCF document of a scenario's plant.

    Attributes:
        xml: the document (UTF-8 text). damping: the joint damping it holds (N m s/rad), or
        ``None`` when the adapter applies the friction. timestep: MuJoCo's step (s).
    """

    xml: str
    damping: float | None
    timestep: float
    scenario_digest: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "file": "plant.xml",
            "body": BODY,
            "joint": JOINT,
            "timestep": self.timestep,
            "integrator": "RK4",
            "friction_as_joint_damping": self.damping is not None,
            "scenario_digest": self.scenario_digest,
        }


def _num(x: float) -> str:
    return repr(float(x))  # the shortest text that reads back to the same double


def _nums(xs) -> str:
    return " ".join(_num(x) for x in xs)


def mjcf_model(sc: Scenario, digest: str | None = None) -> MjcfModel:
    """The MJCF model of ``sc``'s plant (the true plant, not the controller's model)."""
    p = sc.plant
    J = p.J_com
    m, d, g, h = float(p.mass), float(p.arm), float(p.gravity), float(sc.integrator.step)
    damping = friction_as_damping(p)
    qpos, qvel = initial_qpos_qvel(sc)
    # a drawing only (no mass, no contact): a disc of the body's axial inertia and its axle
    radius = float(np.sqrt(2.0 * J[2, 2] / m)) if m > 0 else 0.02
    applied = ["the control torque of eq:u", "the propeller thrust F_p and drag torque M_p (body axes)"]
    if damping is None:
        applied.append("the bearing friction -diag(c) omega (its coefficients differ)")
    origin = f", scenario {digest[:16]}" if digest else ""
    header = "\n".join(
        [
            f"Written by pdav {__version__} (pdav export mjcf){origin}.",
            "The plant of eq:eom: a rigid body on a ball joint at the pivot, its centre of mass",
            f"d e3 = {_num(d)} m from it. <inertial> holds the centre-of-mass inertia J_com (kg m^2,",
            "body axes) and the mass; MuJoCo forms the pivot inertia J_P = J_com + m (d^2 I - d d^T)",
            f"= [{'; '.join(_nums(r) for r in p.J)}] itself.",
            "MJCF cannot hold forces fixed in body axes: pdav.interop.mujoco applies, through",
            "qfrc_applied at every RK4 stage, " + "; ".join(applied) + ".",
            "qpos is the quaternion (w, x, y, z) of R (body to inertial), qvel the body rate (rad/s).",
        ]
    )
    damp = f' damping="{_num(damping)}"' if damping is not None else ""
    bare = 'contype="0" conaffinity="0" mass="0"'  # seen, not felt: no mass, no contact
    disc = f"{_num(radius)} {_num(radius / 10)}"
    drawing = f'      <geom type="cylinder" pos="0 0 {_num(d)}" size="{disc}" {bare}/>\n'
    if d != 0.0:  # the axle, where there is one
        drawing += (
            f'      <geom type="capsule" fromto="0 0 0 0 0 {_num(d)}" size="{_num(radius / 20)}" {bare}/>\n'
        )
    full = _nums((J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]))
    xml = f"""<!--
{header}
-->
<mujoco model="pdav plant">
  <compiler angle="radian" inertiafromgeom="false"/>
  <option timestep="{_num(h)}" integrator="RK4" gravity="0 0 {_num(-g)}">
    <flag contact="disable" constraint="disable"/>
  </option>
  <worldbody>
    <body name="{BODY}" pos="0 0 0">
      <joint name="{JOINT}" type="ball" pos="0 0 0" limited="false"{damp}/>
      <inertial pos="0 0 {_num(d)}" mass="{_num(m)}" fullinertia="{full}"/>
{drawing}    </body>
  </worldbody>
  <keyframe>
    <key name="initial" qpos="{_nums(qpos)}" qvel="{_nums(qvel)}"/>
  </keyframe>
</mujoco>
"""
    return MjcfModel(xml=xml, damping=damping, timestep=h, scenario_digest=digest)
