"""``pdav linearize`` and ``pdav stability-sweep`` from the command line."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import xarray as xr

from pdav.cli import main


def _run(capsys, argv):
    main(argv)
    return capsys.readouterr()


@pytest.fixture(scope="module")
def linearize_json():
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        main(["linearize", "--equilibrium", "antipodal", "--json", "--floquet"])
    return json.loads(buf.getvalue())


def test_linearize_default_skips_floquet_and_checks_the_closed_form(capsys, linearize_json):
    """Without --floquet no monodromy is computed (its values are null, with a note), every
    other key is as with it, and the body-chart exponents match the closed form of
    docs/design.md item 6: 0, -gamma (x3), +(Lambda + 2)/eta (x2) at the antipodal point."""
    rep = json.loads(_run(capsys, ["linearize", "--equilibrium", "antipodal", "--json"]).out)
    fl = rep["floquet"]
    assert fl["computed"] is False and "--floquet" in fl["note"]
    assert all(fl[k] is None for k in ("steps", "multipliers", "exponents", "fd_rel_error"))
    assert linearize_json["floquet"]["computed"] is True
    for key in ("equilibrium", "frozen", "body", "inertial", "jacobian_check", "classification"):
        assert rep[key] == linearize_json[key], key  # same computation, bitwise
    cf = rep["closed_form"]
    want = sorted([0.0, -500.0, -500.0, -500.0, (25e6 + 2.0) / 12e3, (25e6 + 2.0) / 12e3])
    assert sorted(p[0] for p in cf["eigenvalues"]) == want
    # the body-chart Jacobian's eigenvalues carry LAPACK rounding of a matrix whose entries
    # reach 1e6: 1e-12 relative to the largest exponent is a few hundred ulps
    assert cf["body_max_rel_error"] < 1e-12


def test_linearize_json_keys_and_values(linearize_json):
    rep = linearize_json
    for key in ("equilibrium", "frozen", "floquet", "body", "jacobian_check", "classification"):
        assert key in rep
    fr = rep["frozen"]
    assert len(fr["eigenvalues"]) == 6 and all(len(p) == 2 for p in fr["eigenvalues"])
    assert len(fr["eigenvectors"]) == 6
    assert all(len(v) == 6 and all(len(p) == 2 for p in v) for v in fr["eigenvectors"])
    assert fr["classification"] == "saddle"
    # the paper's lambda_2 of Sec. anti, to its printed digits
    assert round(fr["eigenvalues"][1][0] / 1e3, 4) == 2.3670
    assert round(fr["eigenvalues"][1][1] / 1e3, 4) == 0.2487
    fl = rep["floquet"]
    assert len(fl["multipliers"]) == 6 and len(fl["exponents"]) == 6
    body = np.array([complex(*p) for p in rep["body"]["eigenvalues"]])
    expo = np.array([complex(*p) for p in fl["exponents"]])
    assert np.max(np.abs(expo - body)) < 1e-6 * np.max(np.abs(body))
    assert rep["jacobian_check"]["max_rel_error"] < 1e-14
    assert set(rep["jacobian_check"]) == {"max_abs_error", "max_rel_error"}
    assert rep["classification"] == rep["body"]["classification"] == "saddle"


def test_linearize_table(capsys):
    out = _run(capsys, ["linearize", "--omega-d", "1000"]).out
    assert "frozen classification (paper)" in out and "true classification" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["linearize", "--equilibrium", "sideways"], "equilibrium"),
        (["linearize", "--omega-d", "0"], "--omega-d"),
        (["stability-sweep", "--omega-d", "100:oops:3"], "START:STOP:N"),
        (["stability-sweep", "--omega-d", "-100:100:3"], "omega_d = 0"),
    ],
)
def test_bad_input_is_one_line_exit_2(capsys, argv, needle):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err


def test_stability_sweep_writes_table_netcdf_plot(tmp_path, capsys):
    out = tmp_path / "sweep"
    res = _run(capsys, ["stability-sweep", "--omega-d", "900:1500:3", "--out", str(out), "--json"])
    summary = json.loads(res.out)
    for name in ("stability_sweep.csv", "stability_sweep.nc", "stability_sweep.png"):
        assert (out / name).stat().st_size > 0
    rows = list(csv.DictReader(open(out / "stability_sweep.csv")))
    assert len(rows) == 6
    # not computed without --floquet: an empty cell (missing), never the text "nan"
    assert (
        all(r["floquet_max_re"] == "" for r in rows)
        and "nan" not in (out / "stability_sweep.csv").read_text()
    )
    ds = xr.open_dataset(out / "stability_sweep.nc", engine="h5netcdf")
    assert ds["frozen_re"].shape == (3, 2, 6)
    # the frozen analysis turns the desired equilibrium unstable between 900 and 1200 rad/s
    # while the measured nonlinear rate stays negative
    (crit,) = summary["frozen_critical_spins"]
    assert 1000.0 < crit < 1200.0
    assert summary["frozen_false_instability_spins"] == [1200.0, 1500.0]
    des = ds.sel(equilibrium="desired")
    assert np.all(des["nonlinear_rate"].values < 0.0)
    np.testing.assert_allclose(des["nonlinear_rate"], des["true_max_re"], rtol=0.01)
    ds.close()


def test_multiplier_error_survives_under_and_overflow():
    """At low spins exp(lambda T) underflows (omega_d = 5: lambda T = -2618) or overflows:
    the comparison stays finite and warns of nothing (the reviewer saw inf and a warning)."""
    import warnings

    from pdav.cli.linearize import MULTIPLIER_GUARD, multiplier_error

    lam = np.array([0.0, -500.0, -500.0, -500.0, -2083.3, -2083.3], dtype=complex)
    period = 2 * np.pi / 5.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any RuntimeWarning fails the test
        exact = np.exp(lam * period)  # 1 and five exact zeros (underflow)
        mu = exact + np.array([1e-15, 1e-16, -2e-16, 3e-36, 5e-16, -5e-16])  # rounding of M
        err = multiplier_error(mu, lam * period)
        assert np.isfinite(err) and err < 1e-6
        assert err == pytest.approx(5e-16 / MULTIPLIER_GUARD)
        # exp(lambda T) of an unstable mode overflows (and a monodromy cannot hold it): in logs
        # the comparison stays finite and says the multipliers are 100 % off
        lam_u = np.array([2083.3, -500.0, 0.0], dtype=complex)
        mu_u = np.array([1e300, 0.0, 1.0])
        assert multiplier_error(mu_u, lam_u * period) == 1.0
    # resolvable multipliers keep their own relative error (the guard does not enter)
    lt = np.array([0.0, -1.0, -13.0])
    assert multiplier_error(np.exp(lt) * (1 + 1e-9), lt) == pytest.approx(1e-9, rel=1e-6)


def test_multiplier_check_is_reported_finite(linearize_json):
    err = linearize_json["floquet"]["multiplier_vs_body_rel_error"]
    assert err is not None and 0.0 <= err < 1e-6


def test_linearize_json_state_space(linearize_json):
    """Issue 15: ``state_space`` in both charts; its poles are the printed eigenvalues."""
    ss = linearize_json["state_space"]
    assert set(ss) == {"frozen", "body"}
    for frame, eig_key in (("frozen", "frozen"), ("body", "body")):
        m = ss[frame]
        A, B, C, D = (np.array(m[k]) for k in "ABCD")
        assert A.shape == (6, 6) and B.shape == (6, 3) and C.shape == (3, 6) and D.shape == (3, 3)
        assert m["inputs"] == ["d1", "d2", "d3"] and m["outputs"] == ["e_q1", "e_q2", "e_omega3"]
        want = np.array([complex(*p) for p in linearize_json[eig_key]["eigenvalues"]])
        got = np.linalg.eigvals(A)
        # each printed eigenvalue is a pole of the exported A (same matrix, same LAPACK)
        assert max(np.min(np.abs(got - w)) for w in want) < 1e-6 * np.max(np.abs(want))
    assert ss["frozen"]["states"][0] == "xi1" and ss["body"]["states"][0] == "eta1"
