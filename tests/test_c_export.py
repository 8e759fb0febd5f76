"""The C export (issue 23): generated from the model source, compiled clean, equal to the model.

The compiling tests need a C compiler; they skip with the reason where none exists and are
required where ``CI`` is set (the CI machine has ``cc``). The comparisons are against the
Numba backend of :mod:`pdav.model.equations`, the code every pdav analysis runs.
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import os
import subprocess
import textwrap

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pdav.integrate.c_controller import STRICT_FLAGS, compile_controller, find_compiler
from pdav.io.scenario import paper_scenario, parse_scenario
from pdav.model.arrays import pack_scenario
from pdav.model.backends import numba_backend
from pdav.model.c_controller import controller_c
from pdav.model.implementation import Implementation
from tests._cli import run_pdav

CC = find_compiler()
needs_cc = pytest.mark.skipif(
    CC is None and not os.environ.get("CI"),
    reason="no C compiler (cc, gcc or clang) on this machine: the C export is not compiled here",
)

#: A vehicle of our own, far from the paper's: a heavier radar-like head with a controller
#: model that differs from the plant, with thrust and propeller torque, on a three-segment
#: manoeuvre of the consistent kind.
OWN = textwrap.dedent(
    """
    [plant]
    inertia = [[2.0e-3, 1.0e-4, -5.0e-5], [1.0e-4, 2.6e-3, 2.0e-5], [-5.0e-5, 2.0e-5, 3.1e-3]]
    mass = 0.4
    arm = 0.01
    gravity = 9.81
    propeller_torque = [1e-4, -2e-4, -3.0e-3]
    thrust = [0.05, -0.02, 4.0]

    [controller_model]
    inertia = [[2.1e-3, 0.9e-4, -4.0e-5], [0.9e-4, 2.5e-3, 1.0e-5], [-4.0e-5, 1.0e-5, 3.0e-3]]
    mass = 0.38
    arm = 0.011
    gravity = 9.8
    propeller_torque = [0.0, 0.0, -2.9e-3]
    thrust = [0.0, 0.0, 3.9]

    [gains]
    Lambda = 4.0e4
    eta = 400.0
    gamma = 40.0

    [reference]
    kind = "consistent"
    spin = 150.0
    hold = 0.05
    segments = [
      { axis = [1.0, 0.0, 0.0], angle_deg = 40.0, duration = 0.1 },
      { axis = [0.0, 1.0, 1.0], angle_deg = -25.0, duration = 0.08 },
      { axis = [0.0, 0.0, 1.0], angle_deg = 60.0, duration = 0.1 },
    ]

    [integrator]
    step = 2e-5
    sample_rate = 5000.0

    [initial]
    omega = [0.0, 0.0, 150.0]

    [implementation]
    sample_rate = 2000.0
    delay = 1.5e-4
    """
)


def own_scenario():
    import tomllib

    return parse_scenario(tomllib.loads(OWN))


def _random_inputs(rng, n: int, near: bool, spin: float):
    """``n`` states and references: ``near`` the tracking regime (R close to R_d, omega close
    to the desired spin) or anywhere on SO(3) with any rates."""
    out = []
    for _ in range(n):
        R_d = Rotation.random(random_state=rng).as_matrix()
        if near:
            R = R_d @ Rotation.from_rotvec(rng.normal(scale=1e-3, size=3)).as_matrix()
            omega = np.array([0.0, 0.0, spin]) + rng.normal(scale=1e-2 * max(abs(spin), 1.0), size=3)
            omega_d = np.array([0.0, 0.0, spin]) + rng.normal(scale=1e-3, size=3)
            q_d_dot = rng.normal(scale=1.0, size=3)
            omega_d_dot = rng.normal(scale=10.0, size=3)
        else:
            R = Rotation.random(random_state=rng).as_matrix()
            omega = rng.normal(scale=2.0 * max(abs(spin), 1.0), size=3)
            omega_d = rng.normal(scale=max(abs(spin), 1.0), size=3)
            q_d_dot = rng.normal(scale=20.0, size=3)
            omega_d_dot = rng.normal(scale=1e3, size=3)
        q_d_dot = q_d_dot - R_d[:, 2] * (R_d[:, 2] @ q_d_dot)  # tangent to the sphere at q_d
        out.append((R.reshape(9), omega, R_d.reshape(9), R_d[:, 2].copy(), q_d_dot, omega_d, omega_d_dot))
    return out


def test_export_is_generated_from_the_source_and_self_describing():
    """No hand-written law: the text changes with the scenario's constants, names the
    digest, and holds exactly the three functions of the API with their documented
    prototypes."""
    sc = own_scenario()
    from pdav.io.scenario import scenario_digest

    code = controller_c(sc, scenario_digest(sc))
    assert scenario_digest(sc) in code.header and scenario_digest(sc) in code.source
    protos = [
        "void pdav_control(const double R[9], const double omega[3], const double R_d[9], "
        "const double q_d[3], const double q_d_dot[3], const double omega_d[3], "
        "const double omega_d_dot[3], double u[3]);",
        "void pdav_control_f32(const float R[9], const float omega[3], const float R_d[9], "
        "const float q_d[3], const float q_d_dot[3], const float omega_d[3], "
        "const float omega_d_dot[3], float u[3]);",
        "void pdav_reference(double t, double R_d[9], double q_d[3], double q_d_dot[3], "
        "double omega_d[3], double omega_d_dot[3]);",
    ]
    for p in protos:
        assert p in code.header
    assert "#include <math.h>" in code.source and code.source.count("#include") == 2
    assert "malloc" not in code.source and "static double" not in code.source
    # the float function is float throughout: no double temporary, literal or call
    f32 = code.source.split("void pdav_control_f32")[1].split("void pdav_reference")[0]
    assert "double" not in f32
    assert "sqrt(" not in f32 and "pow(" not in f32
    # the controller model's eta (not the plant's) is folded in: 1/eta appears as a constant
    assert repr(-1.0 / sc.gains.eta) in code.source
    other = dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, eta=401.0))
    assert controller_c(other).source != code.source


@needs_cc
@pytest.mark.parametrize("which", ["paper", "own"])
def test_export_compiles_warning_free(tmp_path, which):
    sc = paper_scenario() if which == "paper" else own_scenario()
    code = controller_c(sc)
    (tmp_path / "pdav_controller.h").write_text(code.header)
    (tmp_path / "pdav_controller.c").write_text(code.source)
    main = tmp_path / "main.c"
    main.write_text(
        '#include "pdav_controller.h"\nint main(void) {\n'
        "  double R[9] = {1,0,0, 0,1,0, 0,0,1}, w[3] = {0,0,1000};\n"
        "  double Rd[9], qd[3], qdd[3], wd[3], wdd[3], u[3];\n"
        "  float Rf[9] = {1,0,0, 0,1,0, 0,0,1}, wf[3] = {0,0,1000}, z[9] = {1,0,0, 0,1,0, 0,0,1}, uf[3];\n"
        "  float e3[3] = {0,0,1}, zero[3] = {0,0,0}, wdf[3] = {0,0,1000};\n"
        "  pdav_reference(0.25, Rd, qd, qdd, wd, wdd);\n"
        "  pdav_control(R, w, Rd, qd, qdd, wd, wdd, u);\n"
        "  pdav_control_f32(Rf, wf, z, e3, zero, wdf, zero, uf);\n"
        "  return (u[0] == u[0] && uf[0] == uf[0]) ? 0 : 1;\n}\n"
    )
    src = str(tmp_path / "pdav_controller.c")
    cmd = [*CC, *STRICT_FLAGS, "-o", str(tmp_path / "demo"), str(main), src, "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert subprocess.run([str(tmp_path / "demo")], check=False).returncode == 0


@pytest.fixture(scope="module")
def compiled():
    if CC is None:
        if os.environ.get("CI"):
            pytest.fail("no C compiler, but CI is set: the C export must be compiled here")
        pytest.skip("no C compiler (cc, gcc or clang) on this machine")
    sc = own_scenario()
    return sc, compile_controller(sc)


def _model_torques(sc, inputs):
    nb = numba_backend()
    _, model, gains, _, _ = pack_scenario(sc)
    return np.array([nb.control_torque(model, gains, *(tuple(a) for a in x))[0] for x in inputs])


@needs_cc
@pytest.mark.parametrize("near", [True, False], ids=["tracking", "anywhere"])
def test_double_export_equals_the_model(compiled, near):
    """10^4 states and references: the double export equals the Numba model within 1e-12
    relative (both evaluate the same operations in the same order; measured: bit for bit)."""
    sc, ctrl = compiled
    rng = np.random.default_rng(23 if near else 24)
    inputs = _random_inputs(rng, 5000, near, sc.reference.spin)
    u_model = _model_torques(sc, inputs)
    u_c = np.array([ctrl.torque(*x) for x in inputs])
    scale = np.max(np.abs(u_model), axis=1)
    rel = np.max(np.abs(u_c - u_model), axis=1) / scale
    assert np.all(np.isfinite(u_c))
    assert rel.max() <= 1e-12


def _torque_scale(sc, inputs):
    """The magnitude of the two parts of eq:u_1 that cancel, ``|J omega_dot_cmd|`` and
    ``|f|`` (N m): the scale float's rounding acts on."""
    nb = numba_backend()
    _, model, gains, _, _ = pack_scenario(sc)
    out = []
    for R, w, R_d, q_d, q_d_dot, om_d, om_d_dot in inputs:
        R, w = tuple(R), tuple(w)
        err = nb.errors(R, w, tuple(R_d), tuple(q_d), tuple(q_d_dot), tuple(om_d), tuple(om_d_dot), gains)
        psi, psi_dot, e_q, e_q_dot, _, s, alpha = err
        wd = np.array(nb.commanded_omega_dot(psi, psi_dot, e_q, e_q_dot, s, alpha, gains))
        J = np.asarray(model[:9]).reshape(3, 3)
        f = np.array(nb.known_torque(model, R, w))
        out.append(np.max(np.abs(J @ wd)) + np.max(np.abs(f)) + np.max(np.abs(J)) * np.max(np.abs(wd)))
    return np.array(out)


@needs_cc
@pytest.mark.parametrize("near", [True, False], ids=["tracking", "anywhere"])
def test_float_export_error_is_bounded(compiled, near):
    """The float export's error, against the double model, is bounded by float's rounding on
    the scale of the terms that cancel in eq:u_1: ``|u_f32 - u| <= 128 eps_float * scale``.

    Why 128: the longest chain of dependent operations in the generated float law is 19
    deep, so Wilkinson's bound gives about ``20 eps`` (19 roundings and the inputs' own) of
    the law evaluated on absolute values; that evaluation exceeds ``scale`` by the partial
    cancellation inside eq:cld_1 (``Lambda e_q_dot`` against ``gamma s``), a few times on
    these states. Measured: at most 37 eps near tracking, 4.3 anywhere (printed). A wrong
    constant or a term at the wrong precision shows as 1e3-1e4 eps."""
    sc, ctrl = compiled
    rng = np.random.default_rng(25 if near else 26)
    inputs = _random_inputs(rng, 2000, near, sc.reference.spin)
    u_model = _model_torques(sc, inputs)
    u_f = np.array([ctrl.torque(*x, single=True) for x in inputs])
    scale = _torque_scale(sc, inputs)
    err = np.max(np.abs(u_f - u_model), axis=1)
    eps = float(np.finfo(np.float32).eps)
    ratio = err / (eps * scale)
    print(f"float export ({'tracking' if near else 'anywhere'}): median {np.median(ratio):.3g}, "
          f"max {ratio.max():.3g} float epsilons of the cancelling terms' scale")  # fmt: skip
    assert np.all(np.isfinite(u_f))
    assert ratio.max() <= 128.0
    # and it is really float: not equal to the double result
    assert np.mean(err > 0.0) > 0.9


@needs_cc
def test_reference_export_equals_the_model(compiled):
    """``pdav_reference`` against :func:`pdav.model.equations.reference` over the whole
    manoeuvre (every segment, the hold, before the start and after the end)."""
    sc, ctrl = compiled
    nb = numba_backend()
    _, _, _, table, r_start = pack_scenario(sc)
    worst = 0.0
    for t in np.linspace(-0.01, sc.reference.duration + 0.05, 2001):
        a = ctrl.reference(t)
        b = nb.reference(t, table, r_start)
        for x, y in zip(a, b, strict=True):
            y = np.asarray(y).reshape(np.shape(x))
            worst = max(worst, float(np.max(np.abs(x - y)) / max(1.0, np.max(np.abs(y)))))
    assert worst <= 1e-12


@needs_cc
def test_software_in_the_loop_equals_the_python_loop(compiled):
    """``c``: the sampled loop with the compiled controller called at every sample equals the
    Python sampled loop to 1e-9 relative; ``c32`` flies it too and reports beside it."""
    from pdav.analysis.sampled.controller_in_loop import controller_in_loop

    sc, _ = compiled
    res = controller_in_loop(sc, "c")
    m, c = res.model, res.exported
    assert not m.diverged and c.controller == "c" and m.controller == "pdav"
    for k, v in res.relative_differences.items():
        assert v <= 1e-9, k
    assert res.max_rotation_difference <= 1e-9
    assert res.max_omega_difference <= 1e-9 * abs(sc.reference.spin)
    f32 = controller_in_loop(sc, "c32")
    assert f32.exported.controller == "c32" and not f32.exported.diverged
    # the float loop differs (rounding), but by far less than the tracking error itself
    assert 0.0 < f32.max_rotation_difference < 1e-3
    assert f32.single_precision_suffices is True
    assert f32.to_dict()["exported"]["controller"] == "c32"
    # the report's implementing section says so, from these numbers
    from pdav.report.implementing_study import _float_rows
    from pdav.report.scenario_text import Commands

    rows = _float_rows(sc, Commands.for_scenario(sc, "scenario.toml"), run=lambda s, k: f32)
    text = " ".join(str(v) for r in rows for v in dataclasses.astuple(r))
    assert "single precision suffices?" in text and "yes" in text
    assert f"{f32.exported.max_pointing_error_percent:.4g}" in text
    assert "nan" not in text.lower() and "None" not in text
    none = _float_rows(paper_scenario(), Commands.for_scenario(paper_scenario(), "scenario.toml"))
    assert "not run" in " ".join(str(v) for r in none for v in dataclasses.astuple(r))


@needs_cc
def test_cli_export_and_controller(tmp_path):
    """``pdav export c --out DIR`` writes the two files; ``pdav simulate --controller c --json``
    flies them; a scenario without [implementation] is refused in one line, exit 2."""
    p = run_pdav("export", "c", "--out", str(tmp_path / "c"), "--json")
    assert p.returncode == 0, p.stderr
    listed = sorted(n for n in os.listdir(tmp_path / "c") if not n.startswith("."))  # pdav's marker
    assert listed == ["pdav_controller.c", "pdav_controller.h"]
    assert json.loads(p.stdout)["files"] == ["pdav_controller.h", "pdav_controller.c"]
    scen = tmp_path / "own.toml"
    short = OWN.replace("duration = 0.1 }", "duration = 0.02 }")
    short = short.replace("duration = 0.08 }", "duration = 0.02 }")
    scen.write_text(short)
    p = run_pdav("simulate", "--scenario", str(scen), "--controller", "c", "--json")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    assert d["controller"] == "c" and d["max_rotation_difference"] <= 1e-9
    p = run_pdav("simulate", "--controller", "c32", "--json")  # the paper scenario: no hardware
    assert p.returncode == 2 and "[implementation]" in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_no_compiler_is_one_clear_error(monkeypatch):
    """Without a compiler, export still works and the loop says how to get one."""
    from pdav.errors import PdavError

    monkeypatch.setenv("CC", "/nonexistent/cc")
    assert find_compiler() is None
    sc = dataclasses.replace(paper_scenario(), implementation=Implementation(sample_rate=4000.0))
    assert "pdav_control" in controller_c(sc).source
    with pytest.raises(PdavError, match="no C compiler"):
        compile_controller(sc)


def test_ctypes_signature_is_the_documented_one():
    """The prototype the ctypes loader assumes (eight pointers) is the header's."""
    from pdav.model.c_controller import CONTROL_ARGS, control_prototype

    assert control_prototype("double").count("double") == 8
    assert len(CONTROL_ARGS) == 7 and sum(k for _, k in CONTROL_ARGS) == 33
    assert ctypes.sizeof(ctypes.c_double) == 8
