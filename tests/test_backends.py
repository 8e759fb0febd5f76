"""Every backend of the one model source agrees: Numba, JAX (array wrappers and tuples), NumPy.

The backends are built from :mod:`pdav.model.equations` by rebinding its primitives, so a
disagreement would mean a primitive that rounds differently (``select`` against a real
branch, ``jnp.where`` evaluating both sides, a clipping function) or a wrapper that feeds
the source wrongly. Independent checks of the model itself live in test_closed_loop.py
(plant + control law = the paper's eq:cld) and below (fixed step against the adaptive
reference on a scenario with every term switched on).
"""

from __future__ import annotations

import dataclasses

from pdav._jax import jit

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import pdav
from pdav.integrate.compiled import pack
from pdav.model import layout
from pdav.model import plant as plant_model
from pdav.model.arrays import pack_loop
from pdav.model.backends import jax_backend, numba_backend, numpy_backend
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays, torque_and_errors
from pdav.model.params import Gains, Initial, Integrator, Plant, Reference, Scenario, Segment

REL = 1e-12  # rounding of ~100 operations on numbers of one scale, with margin


def _inertia(draw) -> tuple:
    """A physical inertia: principal moments obeying the triangle inequality, random axes."""
    a = draw(st.floats(2e-5, 9e-5))
    b = draw(st.floats(2e-5, 9e-5))
    c = draw(st.floats(abs(a - b) + 1e-6, a + b - 1e-6))
    rot = Rotation.from_rotvec(draw(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))).as_matrix()
    j = rot @ np.diag([a, b, c]) @ rot.T
    j = 0.5 * (j + j.T)
    return tuple(map(tuple, j))


@st.composite
def scenarios(draw) -> Scenario:
    # magnitudes clear of underflow: the parameters are validated against denormal values
    small = st.floats(-0.5, 0.5).map(lambda x: 0.0 if abs(x) < 1e-6 else x)
    vec = st.lists(small, min_size=3, max_size=3).map(tuple)
    # the inertias about the centre of mass: with any mass and arm, real bodies
    plant = Plant(
        inertia=_inertia(draw),
        inertia_about="centre_of_mass",
        mass=draw(st.floats(0.01, 0.2)),
        arm=draw(st.floats(0.0, 0.1)),
        propeller_torque=draw(vec),
        thrust=draw(vec),
    )
    model = Plant(
        inertia=_inertia(draw),
        inertia_about="centre_of_mass",
        mass=draw(st.floats(0.01, 0.2)),
        arm=draw(st.floats(0.0, 0.1)),
        propeller_torque=draw(vec),
        thrust=draw(vec),
    )
    angles = st.floats(-120.0, 120.0)
    axes = st.sampled_from([(1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (1.0, 1.0, 0.0)])
    segs = tuple(
        Segment(axis=draw(axes), angle_deg=draw(angles), duration=draw(st.floats(0.05, 2.0)))
        for _ in range(draw(st.integers(1, 3)))
    )
    ref = Reference(
        kind=draw(st.sampled_from(["paper", "consistent"])),
        spin=draw(st.one_of(st.just(0.0), st.floats(1.0, 1500.0), st.floats(-1500.0, -1.0))),
        hold=0.1,
        segments=segs,
    )
    gains = Gains(
        Lambda=draw(st.floats(1e4, 5e7)), eta=draw(st.floats(1e2, 5e4)), gamma=draw(st.floats(1.0, 2e3))
    )
    return Scenario(plant=plant, controller_model=model, gains=gains, reference=ref)


@st.composite
def states(draw):
    R = Rotation.from_rotvec(draw(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))).as_matrix()
    w = np.array(draw(st.lists(st.floats(-2000.0, 2000.0), min_size=3, max_size=3)))
    t = draw(st.floats(-0.5, 6.0))
    return R, w, t


@jit
def _jax_loop(t, R, w, packed):
    return jax_backend().closed_loop(t, R, w, *packed)


@jit
def _jax_arrays(la, t, R, w):
    """The array-level JAX API every analysis uses, on the same source (jitted once)."""
    out = torque_and_errors(la, t, R, w)
    return closed_loop_rhs(la, t, R, w), out, plant_model.omega_dot(la.plant, R, w, out[0])


def _close(a, b, rel=REL, natural: float = 0.0) -> None:
    """``|a - b| <= rel * scale``; ``scale`` is the larger of the values and ``natural``, the
    size of the terms a quantity is formed from (a Psi of exactly 0 is 1 - 1: its rounding
    is that of 1, not of 0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(np.max(np.abs(a)), np.max(np.abs(b)), natural, 1e-300)
    assert np.max(np.abs(a - b)) <= rel * scale, (a, b)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sc=scenarios(), state=states())
def test_every_backend_gives_the_same_loop(sc, state):
    R, w, t = state
    la = loop_arrays(sc)
    packed = pack_loop(la)
    Rt, wt = tuple(R.reshape(9)), tuple(w)
    nb_out = numba_backend().closed_loop(t, Rt, wt, *packed)
    np_out = numpy_backend().closed_loop(t, Rt, wt, *packed)
    jx_out = _jax_loop(t, Rt, wt, packed)
    for other in (np_out, jx_out):
        _close(nb_out[0], other[0])  # omega_dot
        _close(nb_out[1], other[1], natural=1.0)  # Psi
        _close(nb_out[3], other[3])  # u
    # the array-level JAX API (the wrappers every analysis uses) on the same source
    la = jax.tree_util.tree_map(jnp.asarray, la)
    rhs, (u, err, _), w_plant = _jax_arrays(la, jnp.asarray(t), jnp.asarray(R), jnp.asarray(w))
    _close(nb_out[0], rhs)
    _close(nb_out[3], u)
    e_nb = numba_backend().errors(Rt, wt, *numba_backend().reference(t, packed[3], packed[4]), packed[2])
    fields = (err.Psi, err.Psi_dot, err.e_q, err.e_q_dot, err.e_omega, err.s, err.alpha)
    rate = max(np.max(np.abs(w)), abs(sc.reference.spin), 1.0)  # rad/s
    g = sc.gains
    naturals = (1.0, rate, 1.0, rate, rate, g.Lambda + g.eta * rate, rate * rate)
    for got, want, nat in zip(fields, e_nb, naturals, strict=True):
        _close(want, got, natural=nat)
    # and the true plant's response to that torque through the plant wrapper
    _close(nb_out[0], w_plant)


def test_pack_follows_the_layout():
    """The packer and the kernels read the same named offsets."""
    cad = Plant(
        propeller_torque=(0.1, 0.2, 0.3),
        thrust=(1.0, 2.0, 3.0),
        mass=0.07,
        arm=0.04,
        inertia_about="centre_of_mass",
    )
    sc = Scenario(plant=cad)
    plant, model, gains, table, r_start = pack(loop_arrays(sc))
    assert plant.shape == (layout.PLANT_SIZE,) and gains.shape == (layout.GAINS_SIZE,)
    np.testing.assert_array_equal(plant[layout.P_M_P : layout.P_M_P + 3], [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(plant[layout.P_F_P : layout.P_F_P + 3], [1.0, 2.0, 3.0])
    assert plant[layout.P_MASS] == 0.07 and plant[layout.P_ARM] == 0.04
    # the inertia slot holds the pivot inertia, the centre-of-mass one plus 0.07 * 0.04^2 in-plane
    J_P = np.asarray(cad.inertia) + 0.07 * 0.04**2 * np.diag([1.0, 1.0, 0.0])
    np.testing.assert_allclose(plant[layout.P_J : layout.P_J + 9].reshape(3, 3), J_P, rtol=1e-15)
    np.testing.assert_allclose(
        plant[layout.P_J : layout.P_J + 9].reshape(3, 3)
        @ plant[layout.P_J_INV : layout.P_J_INV + 9].reshape(3, 3),
        np.eye(3),
        atol=1e-12,
    )
    assert gains[layout.G_LAMBDA] == sc.gains.Lambda and gains[layout.G_GAMMA] == sc.gains.gamma
    seg = sc.reference.segments[1]
    base = layout.REF_SEG0 + layout.SEG_STRIDE
    assert table[base + layout.SEG_DURATION] == seg.duration
    assert table[base + layout.SEG_T0] == sc.reference.segments[0].duration
    assert table.shape == (layout.ref_size(len(sc.reference.segments)),) and r_start.shape == (2, 9)


@pytest.mark.parametrize("kind", ["paper", "consistent"])
def test_fixed_step_run_matches_adaptive_reference(kind):
    """Whole runs on a scenario with every term on (mismatch, thrust, propeller torque,
    friction the model gets wrong):
    the Numba RKMK4 path against diffrax's Dopri8 through the JAX backend.

    Tolerances: RKMK4 at h = 2e-6 s has a global error ~(omega h)^4 ~ 1e-11 relative over
    this run and Dopri8 runs at rtol 1e-12, so 1e-8 on the states leaves three digits of
    margin; the torque is the difference of large terms (J times 1e5 rad/s^2 accelerations,
    a 1e-10 relative state error becomes ~1e-7 of the torque), hence 1e-6.
    """
    plant = Plant(  # eq:Ji as a CAD inertia, 6 cm out: J_P = J + m d^2 diag(1, 1, 0)
        propeller_torque=(2e-4, -1e-4, 3e-3),
        thrust=(0.3, -0.2, 4.0),
        arm=0.06,
        friction=(1e-6, 2e-6, 3e-6),
        inertia_about="centre_of_mass",
    )
    model = dataclasses.replace(
        plant, inertia=tuple(tuple(1.05 * x for x in row) for row in plant.inertia), arm=0.055,
        friction=(0.0, 1e-6, 2e-6),
    )  # fmt: skip
    ref = Reference(
        kind=kind,
        spin=800.0,
        hold=0.02,
        segments=(Segment((1.0, 0.0, 0.0), 30.0, 0.06), Segment((0.0, 0.0, 1.0), 45.0, 0.06)),
    )
    base = Scenario(
        plant=plant,
        controller_model=model,
        reference=ref,
        initial=Initial(rotation_vector=(0.01, -0.02, 0.0), omega=(3.0, -2.0, 790.0)),
    )
    fixed = pdav.simulate(dataclasses.replace(base, integrator=Integrator(step=2e-6, sample_rate=1000.0)))
    adapt = pdav.simulate(
        dataclasses.replace(
            base, integrator=Integrator(method="adaptive", sample_rate=1000.0, rtol=1e-12, atol=1e-12)
        )
    )
    _close(fixed.omega, adapt.omega, 1e-8)
    _close(fixed.R, adapt.R, 1e-8)
    _close(fixed.u, adapt.u, 1e-6)


def _global_names(code) -> set[str]:
    """Every global a code object (and the code nested in it) may load."""
    names = set(code.co_names)
    for c in code.co_consts:
        if hasattr(c, "co_names"):
            names |= _global_names(c)
    return names


@pytest.mark.parametrize("kind", ["numba", "jax", "numpy"])
def test_no_backend_function_reaches_an_unrebound_primitive(kind):
    """Every function of a built backend resolves its globals to the backend: a pdav
    function it calls is the backend's own build, and no JAX or NumPy build reaches ``math``
    (a helper that kept the source's globals would; Numba's primitives are ``math``'s)."""
    import math
    import types

    from pdav.model import backends

    backend = getattr(backends, f"{kind}_backend")()
    checked = set()
    for name, fn in vars(backend).items():
        py = getattr(fn, "py_func", fn)  # a Numba dispatcher keeps the rebound function
        if not isinstance(py, types.FunctionType) or not py.__module__.startswith("pdav"):
            continue  # a primitive the source re-exports (select: jnp.where, np.where, ...)
        for n in _global_names(py.__code__):
            obj = py.__globals__.get(n)
            if obj is None or isinstance(obj, int | float | str | tuple):
                continue  # a builtin, or a constant (the layout's offsets)
            assert not isinstance(obj, types.ModuleType), (name, n)
            from_math = getattr(obj, "__module__", None) == "math" or any(
                obj is v for v in vars(math).values()
            )
            assert kind == "numba" or not from_math, (name, n)
            if getattr(obj, "__module__", "").startswith("pdav") and hasattr(backend, n):
                assert obj is getattr(backend, n), (name, n)  # the backend's build, not the source's
            checked.add((name, n))
    # the model's own calls and the geometry's primitives were among those resolved
    assert {("known_torque", "external_torque"), ("rodrigues_trig", "sin"), ("dmet", "sqrt")} <= checked


def test_a_function_left_out_of_all_is_refused():
    """build_backend refuses a source whose function is not in ``__all__`` (it would keep
    the source's own ``math.sqrt``), naming it."""
    import types

    from pdav._rebind import build_backend, numpy_primitives

    src = types.ModuleType("pdav_test_source")
    exec("from math import sqrt\n__all__ = ['norm']\ndef helper(x):\n    return sqrt(x)\n"
         "def norm(x):\n    return helper(x * x)\n", vars(src))  # fmt: skip
    sys_modules = __import__("sys").modules
    sys_modules["pdav_test_source"] = src
    try:
        with pytest.raises(ValueError, match="helper not in __all__"):
            build_backend(src, numpy_primitives())
    finally:
        del sys_modules["pdav_test_source"]
