"""Sampling eq:elocs / eq:deslocs, flows near the equilibria, eq:dmet reductions, CLI.

All studies use 4 points, t_max = 0.01 s and t_forward = 0.03 s at h = 5e-6 s (the
scenario step; the CLI test uses the LGVI default, a quarter of it), so every flow has 2000
stored samples and the flow kernel compiles once per integrator.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pdav import so3
from pdav.analysis.flows import manifold as mf
from pdav.analysis.linear.floquet import true_linearization
from pdav.cli import main
from pdav.errors import ParameterError
from pdav.model.equilibria import equilibrium
from pdav.model.params import Scenario

N, T_MAX, T_FWD, H = 4, 0.01, 0.03, 5e-6
# the true unstable exponent at the saddle: (Lambda + Psi) / eta with Psi = 2 there (1/s)
LAMBDA_U = (25e6 + 2.0) / 12e3


@pytest.fixture(scope="module")
def sc():
    return Scenario()


@pytest.fixture(scope="module")
def saddle(sc):
    return mf.study(sc, "antipodal", "paper", N, T_MAX, T_FWD, h=H)


@pytest.fixture(scope="module")
def saddle_true(sc):
    return mf.study(sc, "antipodal", "true", N, T_MAX, T_FWD, h=H)


@pytest.fixture(scope="module")
def focus(sc):
    return mf.study(sc, "desired", "paper", N, T_MAX, T_FWD, h=H)


def test_paper_points_follow_the_printed_eigenvectors(sc):
    pts = mf.saddle_points(sc, n=10)
    # Sec. anti prints v1 = (-0.0005+0.0005i, 0.0005+0.0005i, 0, -0.7071i, 0.7071, 0), so
    # Re((1+i) v1) = (-0.0010, 0.0000, 0, 0.7071, 0.7071, 0) to the printed 4 decimals
    printed = np.array([-0.0010, 0.0, 0.0, 0.7071, 0.7071, 0.0])
    theta = pts.theta
    expected = 2e-6 * np.cos(theta)[:, None] * printed[None, :]
    expected[:, 5] = 1e-6 * np.sin(theta)  # varsigma sin(theta) v4, v4 = e6
    assert np.allclose(pts.x, expected, rtol=0.0, atol=2e-6 * 1e-4)
    # eq:elocs' q = exp(S(xi)) (-q_d), and R = exp(S(xi)) R_e is a rotation
    q = pts.R[:, :, 2]
    xi = pts.x[:, :3]
    assert np.allclose(q, np.asarray(so3.matvec(so3.expm_so3(xi), np.array([0, 0, -1.0]))), atol=1e-16)
    assert float(np.max(np.asarray(so3.orthogonality_error(pts.R)))) < 1e-14  # a few ulps
    assert np.allclose(pts.w[:, 2], -1000.0 + expected[:, 5], rtol=0, atol=1e-12)


def test_literal_v3_drops_the_varsigma_term(sc):
    pts = mf.saddle_points(sc, n=10, spin_vector="v3")
    assert np.all(pts.x[:, 5] == 0.0)  # v3 = e3 has no omega part and q ignores varsigma
    # so theta_j and theta_{10-j} give the same point
    assert np.allclose(pts.x[1:], pts.x[1:][::-1], atol=1e-22)


def test_true_points_lie_in_the_true_stable_subspace(sc):
    eq = equilibrium(mf.manifold_scenario(sc), "antipodal")
    A = true_linearization(eq, "inertial").A
    lam_r, right = np.linalg.eig(A)
    lam_l, left = np.linalg.eig(A.T)  # left eigenvectors, independent of the Schur split
    vu, wu = right[:, lam_r.real > 1.0], left[:, lam_l.real > 1.0]
    assert vu.shape[1] == 2 and wu.shape[1] == 2
    # spectral projector onto E^u along the other modes: V_u (W_u^H V_u)^-1 W_u^H
    P = vu @ np.linalg.solve(wu.conj().T @ vu, wu.conj().T)
    paper = mf.saddle_points(sc, n=10)
    true = mf.saddle_points(sc, n=10, method="true")
    # tolerance: A's entries span 1 .. 2e6, so eig and Schur agree to ~eps * 1e6
    for k in range(10):
        assert np.linalg.norm(P @ true.x[k]) < 1e-10 * np.linalg.norm(true.x[k])
        u = np.linalg.norm(P @ paper.x[k])
        assert u > 0.1 * np.linalg.norm(paper.x[k])  # the frozen eigenvectors are far from E^s
        assert np.isclose(u, paper.unstable_norm[k], rtol=1e-8)
        # the two differ only by that unstable part
        assert np.allclose(paper.x[k] - true.x[k], (P @ paper.x[k]).real, rtol=0, atol=1e-10 * u)
    assert np.allclose(true.unstable_norm, 0.0, atol=1e-20)


def test_focus_points_follow_eq_deslocs(sc):
    pts = mf.focus_points(sc, n=6)
    c, s = np.cos(pts.theta), np.sin(pts.theta)
    xi = 1e-6 * np.stack([c, s, np.zeros(6)], 1)
    q = np.asarray(so3.matvec(so3.expm_so3(xi), np.array([0, 0, 1.0])))
    assert np.allclose(pts.R[:, :, 2], q, atol=1e-16)
    w = np.stack([1e-6 * c, 1e-6 * s, 1000.0 + 1e-7 + 0 * c], 1)
    assert np.allclose(pts.w, w, rtol=0, atol=1e-12)


def test_online_reductions_match_the_samples(saddle):
    b = saddle.backward  # t_max / h = 2000 steps and 2000 samples: every step is stored
    assert b.t.size == 2001 and np.isclose(b.h, -5e-6)
    for fl in (saddle.backward, saddle.forward_from_sample):
        a = fl.approach
        # the running minimum over steps is at most the minimum over the stored samples
        assert np.all(a.min_distance_to_saddle <= fl.d_saddle.min(axis=1))
        assert np.allclose(a.final_distance_to_desired, fl.d_desired[:, -1])
    k = np.argmin(b.d_saddle, axis=1)
    assert np.allclose(b.approach.min_distance_to_saddle, b.d_saddle[np.arange(N), k])
    assert np.allclose(b.approach.time_of_min_distance, b.t[k])
    for i in range(N):
        after = np.nonzero(b.d_saddle[i, k[i] :] > mf.LEAVE_DISTANCE)[0]
        t_exp = b.t[k[i] + after[0]] if after.size else np.nan
        assert np.isclose(b.approach.time_leaving_saddle[i], t_exp, equal_nan=True)


def test_paper_points_leave_when_the_linear_theory_says(saddle):
    fs = saddle.forward_from_sample
    a = fs.approach
    # their component in the true unstable subspace grows like exp(Lambda/eta t) and
    # reaches d = 1e-3 at ln(1e-3 / |x_u|) / (Lambda/eta) (d ~ |dw| near the saddle)
    pred = np.log(mf.LEAVE_DISTANCE / saddle.points.unstable_norm) / LAMBDA_U
    ok = saddle.points.unstable_norm > 1e-10
    assert ok.sum() == 2  # theta = 0, pi; at pi/2, 3pi/2 only the spin is perturbed
    assert np.allclose(a.time_leaving_saddle[ok], pred[ok], rtol=0.05)
    # the frozen exponent 2367 1/s would predict 12 % earlier exits
    assert np.all(np.abs(a.time_leaving_saddle[ok] - pred[ok] * LAMBDA_U / 2366.96) > 3e-4)
    # then they converge to the desired equilibrium
    assert np.all(a.final_distance_to_desired[ok] < 1e-4)
    assert np.all(a.final_distance_to_saddle > 2000.0)


def test_true_points_stay_until_the_precision_limit(saddle, saddle_true, sc):
    lim = mf.precision_limit(sc)
    assert np.isclose(lim["unstable_exponent_true"], LAMBDA_U, rtol=1e-9)
    ap, at = saddle.forward_from_sample.approach, saddle_true.forward_from_sample.approach
    ok = saddle.points.unstable_norm > 1e-10
    assert np.all(at.time_leaving_saddle[ok] > 2.5 * ap.time_leaving_saddle[ok])
    assert np.all(at.min_distance_to_saddle[ok] < 0.2 * ap.min_distance_to_saddle[ok])
    # rounding of |w| ~ 1000 rad/s bounds the stay by ln(1e-3 / (eps w_d)) / lambda_u
    ratio = at.time_leaving_saddle / lim["max_time_near_saddle"]
    assert np.all(ratio < 1.05)
    # the spin-only points (theta = pi/2, 3pi/2) have no transverse part to leak: at the limit
    assert np.all(np.abs(ratio[~ok] - 1.0) < 0.05)
    # the others leave ~10 % earlier with the LGVI: its discrete stable subspace differs from
    # the continuous one by O((h lambda_u)^2) ~ 1e-4, a leak of ~1e-12 rad/s, above rounding
    assert np.all((ratio[ok] > 0.85) & (ratio[ok] < 0.95))


def test_shooting_extends_the_stay(sc, saddle_true):
    # shooting over T cancels the deterministic rounding that seeds the unstable mode up to
    # T; the stay then grows by about T, up to the resolution of the initial state itself
    lim = mf.precision_limit(sc)
    sh = mf.refine_points(sc, saddle_true.points, T_MAX, 3, h=H)
    res = np.linalg.norm(sh.residuals, axis=2)
    assert np.all(res[:, -1] < 1e-3 * res[:, 0])
    f = mf.flow(sc, sh.points.R, sh.points.w, T_FWD, h=H)
    before = saddle_true.forward_from_sample.approach.time_leaving_saddle
    after = f.approach.time_leaving_saddle
    assert np.all(after > before + 0.7 * T_MAX)
    assert np.all(after < 1.1 * lim["max_time_with_shooting"])
    d_before = saddle_true.forward_from_sample.approach.min_distance_to_saddle
    assert np.all(f.approach.min_distance_to_saddle < 0.1 * d_before)


def test_backward_flow_spirals_at_the_true_pitch(saddle):
    obs = mf.observations(saddle)
    pitch = np.array(obs["backward_spiral_pitch"])
    ok = np.isfinite(pitch)
    assert ok.sum() >= 2
    # in the co-rotating chart the stable exponents are -gamma (real); seen on the sphere
    # they turn with the inertial spin 1000 rad/s: pitch gamma / omega_d = 0.5
    assert np.allclose(pitch[ok], 0.5, rtol=0.01)
    assert np.isclose(obs["predicted_pitch_true"][0], 0.5)
    assert abs(obs["predicted_pitch_frozen"][0] - 783.62 / 751.28) < 1e-3  # the paper's lambda_1


def test_forward_check_returns_at_short_horizons(saddle):
    # the LGVI is symmetric: phi^t(phi^-t(p)) retraces the path and comes as close as p's
    # own forward flow (at t_max = 0.01 s the rounding amplification is still small)
    fb, fs = saddle.forward_from_backward.approach, saddle.forward_from_sample.approach
    assert np.allclose(fb.min_distance_to_saddle, fs.min_distance_to_saddle, rtol=1e-3)
    assert np.allclose(fb.time_of_min_distance - T_MAX, fs.time_of_min_distance, atol=2e-5)


def test_focus_backward_crosses_the_equator_as_the_spin_changes_sign(focus):
    obs = mf.observations(focus)
    t_eq = -np.array(obs["backward_first_equator_time"])
    t_spin = -np.array(obs["backward_first_spin_sign_change_time"])
    # Fig. 5: the colour changes between the snapshots t = 0.0068 and t = 0.0083
    assert np.all((t_eq > 0.0068) & (t_eq < 0.0083))
    assert np.all(np.abs(t_spin - t_eq) < 2e-4)
    assert np.all(np.abs(obs["backward_spin_at_first_equator"]) < 50.0)
    # the spiral out of the focus: the true exponent -Lambda/eta seen at the spin rate
    assert np.allclose(obs["backward_spiral_pitch"], 25e6 / 12e3 / 1000.0, rtol=0.01)


def test_rk4_and_lgvi_agree(sc, saddle):
    pts = saddle.points
    r = mf.flow(sc, pts.R, pts.w, T_FWD, integrator="rk4", h=H)
    a, b = r.approach, saddle.forward_from_sample.approach
    ok = pts.unstable_norm > 1e-10
    assert np.allclose(a.time_leaving_saddle[ok], b.time_leaving_saddle[ok], rtol=1e-3)
    # the closest approach is taken at step instants: halving h moves it by 2e-5 (relative)
    # in RKMK4; the two integrators agree to 6e-6 at this h
    assert np.allclose(a.min_distance_to_saddle, b.min_distance_to_saddle, rtol=1e-4)
    assert r.newton_residual == 0.0 and saddle.forward_from_sample.newton_residual < 1e-14
    assert saddle.backward.orthogonality < 1e-13
    assert saddle.backward.max_angle_per_step < 0.006  # |omega| h = 1000 * 5e-6 at most


def test_bad_input_is_refused(sc):
    with pytest.raises(ParameterError, match="method"):
        mf.saddle_points(sc, method="frozen")
    with pytest.raises(ParameterError, match="spin_vector"):
        mf.saddle_points(sc, spin_vector="v2")
    with pytest.raises(ParameterError, match="points"):
        mf.theta_grid(0)
    with pytest.raises(ParameterError, match="equilibrium"):
        mf.study(sc, "north")
    with pytest.raises(ParameterError, match="integrator"):
        mf.flow(sc, np.eye(3), np.zeros(3), 0.01, integrator="euler")


def test_cli_json_and_files(tmp_path, capsys):
    out = tmp_path / "m"
    main(
        [
            "manifold",
            "--points",
            str(N),
            "--t-max",
            str(T_MAX),
            "--t-forward",
            str(T_FWD),
            "--json",
            "--out",
            str(out),
        ]
    )
    d = json.loads(capsys.readouterr().out)
    for key in ("equilibrium", "method", "points", "t_max", "trajectories", "comparison"):
        assert key in d
    assert d["points"] == N and len(d["trajectories"]) == N
    for tr in d["trajectories"]:
        for side in ("forward_from_sample", "forward_from_backward"):
            assert set(tr[side]) >= {
                "min_distance_to_saddle",
                "time_of_min_distance",
                "time_leaving_saddle",
                "final_distance_to_desired",
            }
    assert set(d["comparison"]) == {"paper", "true"}
    for name in d["files"]:
        assert (out / name).stat().st_size > 0
    assert (out / "saddle_backward.png").exists() and (out / "saddle_backward.html").exists()


def test_cli_bad_horizon(capsys):
    with pytest.raises(SystemExit) as e:
        main(["manifold", "--t-max", "-1"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "t_max" in err[0]


def test_sphere_view_occlusion():
    from pdav.plots.sphere import project, view_basis

    right, up, v = view_basis(-35.0, -60.0)
    basis = np.stack([right, up, v])
    assert np.allclose(basis @ basis.T, np.eye(3), atol=1e-15)
    # the point facing the viewer projects to the centre in front; its antipode is hidden
    xy, depth = project(np.stack([v, -v]), -35.0, -60.0)
    assert np.allclose(xy, 0.0, atol=1e-15) and depth[0] == pytest.approx(1.0) and depth[1] < 0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--step", "-1e-6"], "--step"),
        (["--step", "0"], "--step"),
        (["--step", "nan"], "--step"),
        (["--step", "inf"], "--step"),
        (["--shoot", "-1"], "--shoot"),
        (["--shoot", "nan"], "--shoot"),
        (["--shoot", "inf"], "--shoot"),
    ],
)
def test_cli_bad_step_or_shoot_is_one_line_exit_2(tmp_path, args, needle):
    from _cli import run_pdav

    out = tmp_path / "out"
    p = run_pdav("manifold", "--points", "1", *args, "--out", str(out))
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    assert lines[0].startswith("pdav: error:") and needle in lines[0]
    assert not out.exists()


def test_negative_step_and_bad_shooting_horizon_are_refused(sc):
    for h in (-1e-6, 0.0, float("nan")):
        with pytest.raises(ParameterError, match=r"^h = "):
            mf.study(sc, "antipodal", "true", 1, h=h)
    pts = mf.saddle_points(sc, 1, method="true")
    for horizon in (-1.0, 0.0, float("nan"), float("inf")):
        with pytest.raises(ParameterError, match="horizon"):
            mf.refine_points(sc, pts, horizon)
    with pytest.raises(ParameterError, match=r"^h = "):
        mf.refine_points(sc, pts, 0.005, h=-1e-6)
