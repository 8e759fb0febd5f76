"""The plant is written in one place (issue 21): a parameter declared once and a term written
once reach every integrator, the sampled loop and the linearization, with no other edit.

The test copies pdav's source, adds a second viscous damping ``-diag(k) omega`` to the copy
(its declaration, a field of ``Plant``; its term, in ``external_torque``) and runs the copy
in a fresh interpreter. Numba's JIT is off there (``NUMBA_DISABLE_JIT``): the kernels run as
the Python text Numba would have compiled, which is what "the kernels are derived from the
source" means, at a few hundred steps per run. The expected value is the closed form of
``tests/test_friction.py``: a controller that does not know the term holds the spin
``k3 omega_d / (gamma J33 + k3)`` low.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import pdav

SRC = Path(pdav.__file__).resolve().parent

DECLARATION = (
    "    friction: tuple[float, float, float] = _parameter(",
    """    test_damping: tuple[float, float, float] = _parameter(
        (0.0, 0.0, 0.0), label="test damping k", unit="N m s/rad", shape=(3,), check=_check_dissipative
    )
""",
)
OFFSET = (
    "def external_torque(p, R, w):",
    'P_TEST = plant_offset("test_damping")\n\n\n',
)
TERM = (
    "    friction = (p[P_FRICTION] * w[0], p[P_FRICTION + 1] * w[1], p[P_FRICTION + 2] * w[2])\n",
    "    friction = add(friction, (p[P_TEST] * w[0], p[P_TEST + 1] * w[1], p[P_TEST + 2] * w[2]))\n",
)

SCRIPT = r"""
import dataclasses, json, sys
import numpy as np
import jax.numpy as jnp
import pdav
assert pdav.__file__.startswith(sys.argv[1]), pdav.__file__  # the copy, not the installed pdav
from pdav.model.params import Plant, Scenario, Reference, Segment, Integrator
from pdav.model.implementation import Implementation
from pdav.integrate.simulate import simulate, initial_state
from pdav.integrate import sample_flow
from pdav.integrate.compiled import flow_run, pack
from pdav.integrate.lgvi import closed_loop_torque, lgvi_flow
from pdav.integrate.sampled_loop import simulate_sampled
from pdav.model.closed_loop import closed_loop_rhs, loop_arrays
from pdav.model.equilibria import equilibrium
from pdav.analysis.linear.linear_model import broken_loop

K = (1e-6, 2e-6, 1e-6)
plant = Plant(test_damping=K)
sc = Scenario(
    plant=plant, controller_model=Plant(),
    reference=Reference(kind="consistent", hold=0.05,
                        segments=(Segment(axis=(1.0, 0.0, 0.0), angle_deg=10.0, duration=0.02),)),
    integrator=Integrator(step=1e-4, sample_rate=1000.0),
)
out = {}
for m in ("rkmk4", "adaptive"):
    integ = dataclasses.replace(sc.integrator, method=m)
    out[m] = simulate(dataclasses.replace(sc, integrator=integ)).omega[-1, 2]
la = loop_arrays(sc)
R0, w0 = initial_state(sc)
n = 700
field = lambda la, t, R, w: (closed_loop_rhs(la, t, R, w), jnp.zeros(()))
R0j, w0j = jnp.asarray(R0), jnp.asarray(w0)
out["jax rkmk4"] = float(sample_flow(field, la, 0.0, R0j, w0j, 1e-4, 1, n)[2][-1, 2])
for m in ("rkmk4", "lgvi"):
    # lanes=False: one trajectory, not a block of 64 lanes of which 63 are padding (18 s here,
    # where the kernels run as Python); the lanes' RKMK4 is the same rkmk4_increment of
    # kernel_source, pinned to this loop by tests/test_lanes.py
    _, w, *_ = flow_run(R0[None], w0[None], 0.0, 1e-4, 1e-9, n, pack(la), integrator=m, lanes=False)
    out["numba " + m] = float(w[0, 2])
flow = lgvi_flow(closed_loop_torque, la, la.plant.J, 0.0, R0j, w0j, 1e-4, 1, n)
out["jax lgvi"] = float(flow.w[-1, 2])
sampled = dataclasses.replace(sc, implementation=Implementation(sample_rate=5000.0))
for engine in ("numba", "jax"):
    run = simulate_sampled(sampled, steps_per_sample=2, engine=engine)
    out["sampled " + engine] = float(run.omega[-1, 2])
known = dataclasses.replace(sc, controller_model=None)
A_known = broken_loop(equilibrium(known), known).A_p
A_bare = broken_loop(equilibrium(known), Scenario()).A_p
print(json.dumps({"spin": {k: float(v) for k, v in out.items()}, "dA": (A_known - A_bare).tolist(),
                  "J": np.asarray(plant.J).tolist(), "K": K}))
"""


def _edit(path: Path, anchor: str, text: str, *, before: bool = True) -> None:
    s = path.read_text()
    assert s.count(anchor) == 1, f"{path.name}: the anchor {anchor!r} moved; update this test"
    new = text + anchor if before else anchor + text
    path.write_text(s.replace(anchor, new))


def test_a_term_added_in_one_place_reaches_every_integrator_and_the_linearization(tmp_path):
    copy = tmp_path / "pdav"
    shutil.copytree(SRC, copy, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    _edit(copy / "model" / "params.py", DECLARATION[0], DECLARATION[1])
    _edit(copy / "model" / "equations.py", OFFSET[0], OFFSET[1])
    _edit(copy / "model" / "equations.py", TERM[0], TERM[1], before=False)
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "NUMBA_DISABLE_JIT": "1",
           "XDG_CACHE_HOME": str(tmp_path / "cache"), "JAX_PLATFORMS": "cpu"}  # fmt: skip
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(copy)], env=env, cwd=tmp_path, capture_output=True, text=True,
        timeout=600,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    k3, j33 = res["K"][2], res["J"][2][2]
    lag = -k3 * 1000.0 / (500.0 * j33 + k3)  # -0.0329 rad/s
    assert len(res["spin"]) == 8
    for name, w3 in res["spin"].items():
        # 25 time constants of hold (e^-25) and RK4 at gamma h = 0.05: 1e-4 of the lag
        assert w3 - 1000.0 == pytest.approx(lag, rel=1e-4), name
    import numpy as np

    expected = np.zeros((6, 6))
    expected[3:, 3:] = -np.linalg.inv(np.asarray(res["J"])) @ np.diag(res["K"])
    np.testing.assert_allclose(res["dA"], expected, rtol=0, atol=1e-9 * np.abs(expected).max())
