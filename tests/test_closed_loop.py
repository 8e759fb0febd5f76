"""The closed loop: plant + control law reproduces eq:cld; the sliding variable obeys ds/dt = -gamma s."""

from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from pdav import Gains, Initial, Integrator, Plant, Reference, Scenario, Segment, so3
from pdav.integrate.simulate import simulate
from pdav.model.closed_loop import cld_rhs, closed_loop_rhs, loop_arrays
from pdav.model.control import errors
from pdav.model.reference import reference_state


def random_plant(rng):
    while True:
        q = np.asarray(so3.expm_so3(rng.normal(size=3)))
        moments = rng.uniform(1e-5, 1e-4, size=3)
        if max(moments) <= sum(moments) - max(moments):
            break
    J = q @ np.diag(moments) @ q.T
    J = 0.5 * (J + J.T)
    return Plant(  # J_com: any mass and arm then make a real body
        inertia=J.tolist(),
        inertia_about="centre_of_mass",
        mass=rng.uniform(0.01, 1),
        arm=rng.uniform(-0.2, 0.2),
        gravity=9.81,
        propeller_torque=tuple(rng.normal(size=3) * 1e-3),
        thrust=tuple(rng.normal(size=3)),
    )


def random_reference(rng, kind):
    segs = tuple(
        Segment(
            axis=tuple(rng.normal(size=3)), angle_deg=rng.uniform(-120, 120), duration=rng.uniform(0.3, 2)
        )
        for _ in range(2)
    )
    return Reference(kind=kind, spin=rng.uniform(-1500, 1500), segments=segs, hold=0.1)


@pytest.mark.parametrize("seed", range(6))
def test_plant_plus_control_law_is_eq_cld(seed):
    rng = np.random.default_rng(seed)
    sc = Scenario(plant=random_plant(rng), reference=random_reference(rng, ["paper", "consistent"][seed % 2]))
    la = loop_arrays(sc)
    rhs = jit(closed_loop_rhs)
    cld = jit(cld_rhs)
    for _ in range(5):
        t = rng.uniform(0, sc.reference.duration)
        R = np.asarray(so3.expm_so3(rng.normal(size=3) * 2))
        w = rng.normal(size=3) * 300
        a = np.asarray(rhs(la, t, R, w))
        b = np.asarray(cld(la.gains, la.ref, t, R, w))
        scale = np.abs(b).max()
        assert np.abs(a - b).max() <= 1e-12 * scale, (a, b)


def test_closed_loop_does_not_depend_on_the_plant():
    rng = np.random.default_rng(42)
    ref = random_reference(rng, "consistent")
    R = np.asarray(so3.expm_so3(rng.normal(size=3)))
    w = rng.normal(size=3) * 100
    scenarios = [Scenario(plant=random_plant(rng), reference=ref) for _ in range(3)]
    outs = [np.asarray(closed_loop_rhs(loop_arrays(sc), 0.4, R, w)) for sc in scenarios]
    for o in outs[1:]:
        assert np.abs(o - outs[0]).max() <= 1e-12 * np.abs(outs[0]).max()


def test_model_mismatch_changes_the_loop():
    sc = Scenario()
    bad = Scenario(controller_model=Plant(mass=0.2, arm=0.012))
    R = np.asarray(so3.expm_so3(np.array([0.3, 0.1, 0.0])))
    w = np.array([1.0, 2.0, 1000.0])
    diff = np.asarray(
        closed_loop_rhs(loop_arrays(sc), 0.5, R, w) - closed_loop_rhs(loop_arrays(bad), 0.5, R, w)
    )
    # a wrong gravity model leaves the torque error -m d g e3 x (R^T E3) uncancelled
    assert np.abs(diff).max() > 1.0


def _s_along(res):
    la = loop_arrays(res.scenario)

    def s_at(t, R, w):
        return errors(R, w, reference_state(la.ref, t), la.gains).s

    return np.asarray(jax.vmap(s_at)(jnp.asarray(res.t), jnp.asarray(res.R), jnp.asarray(res.omega)))


def test_sliding_variable_decays_exactly_with_a_consistent_reference():
    # start off the reference so that s(0) != 0, then s(t) = s(0) exp(-gamma t)
    sc = Scenario(
        reference=Reference(kind="consistent", segments=(Segment(duration=0.05),), hold=0.0),
        initial=Initial(rotation_vector=(0.02, -0.01, 0.3), omega=(3.0, -2.0, 990.0)),
        integrator=Integrator(step=2e-6, sample_rate=50_000.0),
    )
    res = simulate(sc, duration=0.012)
    s = _s_along(res)
    pred = s[0] * np.exp(-500.0 * res.t)[:, None]
    err = np.abs(s - pred).max() / np.abs(s[0]).max()
    assert err < 1e-9, err


def test_sliding_variable_is_driven_with_the_papers_reference():
    # docs/design.md item 3: with R_d not spinning, ds/dt + gamma s = -eta R^T R_d S(omega_Rd) omega_d != 0
    sc = Scenario(
        reference=Reference(kind="paper", segments=(Segment(duration=0.05),), hold=0.0),
        initial=Initial(rotation_vector=(0.02, -0.01, 0.3), omega=(3.0, -2.0, 990.0)),
        integrator=Integrator(step=2e-6, sample_rate=50_000.0),
    )
    res = simulate(sc, duration=0.012)
    s = _s_along(res)
    pred = s[0] * np.exp(-500.0 * res.t)[:, None]
    assert np.abs(s - pred).max() / np.abs(s[0]).max() > 1e-4


def test_gains_enter_as_printed():
    # at e_q = 0 the loop reduces to omega_dot = -gamma e_omega - alpha
    la = loop_arrays(Scenario(gains=Gains(Lambda=1e6, eta=1e3, gamma=321.0)))
    w = np.array([0.5, -0.25, 1000.0])
    out = np.asarray(closed_loop_rhs(la, 0.0, np.eye(3), w))
    alpha = np.cross(w, [0, 0, 1000.0])
    e_w = w - [0, 0, 1000.0]
    # e_q_dot = -S(omega) e_q + R^T(q_d x q_dot) with q = q_d = e3: = e3 x (w x e3)
    e_q_dot = np.cross([0, 0, 1.0], np.cross(w, [0, 0, 1.0]))
    expect = (-1e6 * e_q_dot - 321.0 * 1e3 * e_w) / 1e3 - alpha
    assert np.allclose(out, expect, rtol=1e-13)
