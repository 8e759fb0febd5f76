"""eq:u driving a MuJoCo model of the scenario's plant (``pip install "pdav[mujoco]"``).

:func:`load_model` compiles :func:`pdav.interop.mjcf.mjcf_model`'s document;
:class:`PdavController` computes the scenario's control law from MuJoCo's own state and
applies it, with what MJCF cannot hold, to the ball joint:

- the attitude ``R`` is MuJoCo's ``xmat`` of the body (body to inertial, from its
  quaternion ``qpos``), the body rate is ``qvel`` of the ball joint;
- ``u`` of eq:u (N m, body) goes to ``qfrc_applied`` (a ball joint's generalized force is
  the body-frame torque about the pivot);
- the thrust ``F_p`` (body axes, at the centre of mass) and the drag torque ``M_p`` go in
  through ``mj_applyFT`` at the centre of mass MuJoCo computed, so that MuJoCo takes their
  moment about the pivot itself; unequal friction coefficients as ``-diag(c) omega``, from
  the model source's ``external_torque`` (equal ones are the MJCF joint's damping).

One call costs a few microseconds: :func:`pdav.integrate.compiled.control_into` reads
MuJoCo's arrays and writes ``qfrc_applied`` in place, compiled from the model source.

Gravity, the gyroscopic term and the pivot inertia are MuJoCo's. Two ways to run it:

- as MuJoCo's control callback (:meth:`PdavController.installed`): evaluated at every RK4
  stage, as MuJoCo calls it, which is the continuous loop pdav integrates;
- once per step (:meth:`PdavController.step`): the torque is held over each MuJoCo step.

MuJoCo's control callback is one per process (``mujoco.set_mjcb_control``): ``installed``
sets it for a ``with`` block and puts back whatever was there before.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from typing import Any

import numpy as np

from pdav.errors import PdavError
from pdav.interop.mjcf import BODY, JOINT, MjcfModel, friction_as_damping, mjcf_model
from pdav.model.params import Scenario

__all__ = ["MujocoMissingError", "require_mujoco", "load_model", "PdavController", "INSTALL_HINT"]

INSTALL_HINT = 'MuJoCo is not installed; install it with: pip install "pdav[mujoco]"'


class MujocoMissingError(PdavError, ImportError):
    """The optional dependency MuJoCo is not installed."""


def require_mujoco() -> Any:
    """The ``mujoco`` module, or :class:`MujocoMissingError` saying how to install it."""
    try:
        import mujoco
    except ImportError:
        raise MujocoMissingError(INSTALL_HINT) from None
    return mujoco


def load_model(sc: Scenario, mjcf: MjcfModel | None = None) -> tuple[Any, Any]:
    """``(MjModel, MjData)`` of ``sc``'s plant at its initial state (the ``initial`` key)."""
    mujoco = require_mujoco()
    mjcf = mjcf or mjcf_model(sc)
    model = mujoco.MjModel.from_xml_string(mjcf.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    return model, data


class PdavController:
    """The scenario's controller (eq:u with its reference and controller model) for a MuJoCo
    model written by :func:`pdav.interop.mjcf.mjcf_model`.

    Call it as ``controller(model, data)`` (MuJoCo's callback signature): it sets
    ``data.qfrc_applied`` of the ball joint. ``last_u`` is the control torque it applied
    last (N m, body).
    """

    def __init__(self, sc: Scenario, model: Any) -> None:
        from pdav.integrate.compiled import control_at, control_into
        from pdav.model.arrays import pack_plant, pack_scenario, plant_arrays

        self._mujoco = require_mujoco()
        _, self._model_arr, self._gains, self._ref, self._r_start = pack_scenario(sc)
        self._control_at, self._control_into = control_at, control_into
        p = sc.plant
        self._body = int(model.body(BODY).id)
        self._dof = int(model.joint(JOINT).dofadr[0])
        self._F_p = np.asarray(p.thrust, dtype=float)
        self._M_p = np.asarray(p.propeller_torque, dtype=float)
        self._forces = bool(self._F_p.any() or self._M_p.any())
        # the torques the MJCF model does not hold and mj_applyFT does not apply, as a plant
        # of its own for the model source's external_torque: the friction, unless the joint's
        # damping holds it (no mass: no gravity, no thrust moment; those are MuJoCo's)
        friction = (0.0, 0.0, 0.0) if friction_as_damping(p) is not None else p.friction
        extra = dataclasses.replace(
            p, mass=0.0, thrust=(0.0, 0.0, 0.0), propeller_torque=(0.0, 0.0, 0.0), friction=friction
        )
        self._extra = pack_plant(plant_arrays(extra, np))
        self.last_u = np.zeros(3)

    def torque(self, t: float, R: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """eq:u (N m, body) at time ``t`` (s), attitude ``R`` (3, 3) and body rate (rad/s)."""
        R9 = np.ascontiguousarray(R, dtype=np.float64).reshape(9)
        w = np.ascontiguousarray(omega, dtype=np.float64)
        u = self._control_at(float(t), R9, w, self._model_arr, self._gains, self._ref, self._r_start)
        return np.array(u)

    def __call__(self, model: Any, data: Any) -> None:
        qfrc = data.qfrc_applied
        self._control_into(
            data.time, data.xmat, data.qvel, qfrc, self._body, self._dof, self._extra, self.last_u,
            self._model_arr, self._gains, self._ref, self._r_start,
        )  # fmt: skip
        if self._forces:  # F_p at MuJoCo's centre of mass, M_p: their moments are MuJoCo's
            R = data.xmat[self._body].reshape(3, 3)
            self._mujoco.mj_applyFT(
                model, data, R @ self._F_p, R @ self._M_p, data.xipos[self._body], self._body, qfrc
            )

    @contextlib.contextmanager
    def installed(self) -> Iterator[PdavController]:
        """MuJoCo's control callback for the ``with`` block (every RK4 stage calls it); the
        callback that was installed before is put back after it."""
        mujoco = self._mujoco
        before = mujoco.get_mjcb_control()
        mujoco.set_mjcb_control(self)
        try:
            yield self
        finally:
            mujoco.set_mjcb_control(before)

    def step(self, model: Any, data: Any, nstep: int = 1) -> None:
        """``nstep`` MuJoCo steps with the torque computed once per step (held over it),
        without the callback: ``mj_forward`` gives the state's kinematics first."""
        for _ in range(nstep):
            self._mujoco.mj_forward(model, data)
            self(model, data)
            self._mujoco.mj_step(model, data)
