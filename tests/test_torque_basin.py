"""The basin under a torque limit (issue 14 item 4): the sampled loop from the basin map's
initial attitudes, fraction converged against the limit.

Setting (paper scenario, 16 lattice points, R_d = I held, tol 1e-3 on eq:dmet): a horizon of
28 ms, where the continuous map's final distances straddle the tolerance (2 of 16 below it),
so that a fraction can differ at all; the sampled loop at 25 and 50 kHz with the
continuous map's step (5 us) inside each period.
"""

import json
import math

import numpy as np
import pytest

from pdav.analysis.flows.basin import convergence_map, fibonacci_sphere
from pdav.analysis.flows.torque_basin import auto_limits, limit_vectors, torque_basin
from pdav.errors import ParameterError
from pdav.integrate.batch import FlowSettings
from pdav.io.output import dumps_json
from pdav.io.scenario import paper_scenario

POINTS, HORIZON, TOL = 16, 0.028, 1e-3
#: above every demand of these runs (they peak near 300 N m), and far below any of them
HUGE, TINY = 1e4, 1e-3
MID = (200.0, 100.0)


@pytest.fixture(scope="module")
def maps():
    sc = paper_scenario()
    cont = convergence_map(sc, POINTS, settings=FlowSettings(horizon=HORIZON, step=5e-6, tol=TOL))
    coarse = torque_basin(
        sc, [HUGE, *MID, TINY], POINTS, horizon=HORIZON, tol=TOL, sample_rate=25000.0, steps_per_sample=8
    )
    fine = torque_basin(
        sc, [math.inf], POINTS, horizon=HORIZON, tol=TOL, sample_rate=50000.0, steps_per_sample=4
    )
    return cont, coarse, fine


def test_the_map_starts_from_the_basin_lattice_and_ends_on_a_sample(maps):
    cont, coarse, fine = maps
    np.testing.assert_array_equal(coarse.points, fibonacci_sphere(POINTS))
    np.testing.assert_allclose(coarse.psi0, cont["psi0"].values, rtol=0, atol=1e-15)
    assert coarse.samples == 700 and coarse.horizon_s == pytest.approx(HORIZON, rel=1e-12)
    assert fine.samples == 1400 and cont.attrs["horizon_s"] == pytest.approx(HORIZON, rel=1e-12)


def test_without_a_limit_the_sampled_map_tends_to_the_continuous_one(maps):
    """The zero-order hold perturbs the loop to first order in T: halving T halves the
    relative difference of the final eq:dmet distances from the continuous map's. The
    second-order term is about omega T (Lambda/eta T = 0.08 at 25 kHz) of the first, so the
    ratio lies within 20 % of 2. The fractions can then differ only by points whose
    continuous distance lies within that difference of the tolerance."""
    cont, coarse, fine = maps
    d_c = cont["d_final"].values[:, 0]
    e25 = np.max(np.abs(coarse.d_final_free / d_c - 1.0))
    e50 = np.max(np.abs(fine.d_final_free / d_c - 1.0))
    assert 1.6 < e25 / e50 < 2.4
    assert e25 < 0.2  # the sampled map is the continuous one, perturbed
    f_c = float(cont["converged"].values.mean())
    assert 0.0 < f_c < 1.0  # the horizon straddles the tolerance: the comparison can fail
    for tb, e in ((coarse, e25), (fine, e50)):
        ambiguous = int(np.sum(np.abs(d_c - TOL) <= e * d_c))
        assert abs(tb.fraction_free - f_c) <= ambiguous / POINTS


def test_a_limit_above_every_demand_is_the_free_run_and_a_tiny_one_converges_fewer(maps):
    _, tb, _ = maps
    assert HUGE > tb.peak_demand.max() and TINY < tb.peak_demand.min()
    np.testing.assert_array_equal(tb.d_final[0], tb.d_final_free)  # clip(x) = x: bit for bit
    assert tb.fraction_free > 0.0
    assert tb.fraction_converged[-1] < tb.fraction_free
    assert tb.fraction_unsaturated[0] == tb.fraction_free and tb.fraction_unsaturated[-1] == 0.0


def test_runs_that_never_saturate_are_unchanged_so_the_lower_bound_holds(maps):
    """What is exact (the fraction's monotonicity is not: a saturated run may do better):
    a run whose unlimited commands stay within the limit is the unlimited run, so the
    fraction converged is at least the fraction that converge and never saturate."""
    _, tb, _ = maps
    un = tb.unsaturated
    assert un[1].any() and not un[1].all()  # the middle limits split the points
    for k in range(tb.limits.shape[0]):
        np.testing.assert_array_equal(tb.d_final[k][un[k]], tb.d_final_free[un[k]])
    assert np.all(tb.fraction_converged >= tb.fraction_unsaturated)
    assert np.all(np.diff(tb.fraction_unsaturated) <= 0.0)  # limits given largest first


def test_results_serialize(maps):
    _, tb, _ = maps
    d = json.loads(dumps_json(tb.to_dict()))
    assert d["points"] == POINTS and len(d["fraction_converged"]) == 4 and d["rate_source"] == "given"
    ds = tb.to_xarray()
    assert ds["converged"].shape == (4, POINTS) and ds["peak_demand"].shape == (POINTS, 3)


def test_auto_limits_start_above_the_demand_and_repeat_on_a_command_line():
    lim = auto_limits(300.2465, 8, 0.0598)
    assert lim[0] >= 1.01 * 300.2465 and lim[-1] == 0.0598 and len(lim) == 8
    assert all(float(f"{x:.3g}") == x for x in lim)
    assert np.all(np.diff(lim) < 0)


@pytest.mark.parametrize("bad", [[-1.0], [0.0], [(1.0, 2.0)], [float("nan")], []])
def test_bad_limits_are_refused(bad):
    with pytest.raises(ParameterError):
        limit_vectors(bad)


def test_cli_bad_limits_are_one_line_and_exit_2(capsys):
    from pdav.cli import main

    with pytest.raises(SystemExit) as e:
        main(["basin", "--torque-limits", "1,abc"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--torque-limits" in err


@pytest.mark.parametrize("spin", [1000.0, 600.0, 333.3, -750.0])
def test_the_report_sweep_is_the_one_pdav_sampling_draws(spin):
    """The section's "Shown by" command must give its spins: the scenario's among them."""
    import dataclasses

    from pdav.analysis.sampled.implementing import round_up, sweep_option, sweep_spins
    from pdav.cli.linearize import parse_range

    sc = paper_scenario()
    sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, spin=spin))
    spins = sweep_spins(sc)
    np.testing.assert_allclose(spins, parse_range(sweep_option(sc)), rtol=1e-12)
    assert spin in spins
    fs = round_up(2.0 * 1386.3591464507813, 4)
    assert fs == 2773.0 and float(f"{fs:.4g}") == fs


def test_cli_writes_the_map_and_its_figure(tmp_path, capsys):
    from pdav.cli import main

    out = tmp_path / "tb"
    main(["basin", "--torque-limits", "1000,0.001", "--points", "4", "--horizon", "0.004",
          "--sample-rate", "25000", "--out", str(out), "--json"])  # fmt: skip
    d = json.loads(capsys.readouterr().out)
    assert d["limits_n_m"] == [[1000.0] * 3, [0.001] * 3] and d["samples"] == 100
    assert {p.name for p in out.iterdir()} >= {"torque_basin.nc", "torque_basin.png", "torque_basin.json"}


def test_slicing_the_points_changes_nothing(maps, monkeypatch):
    """The points run in slices (bounded memory); every run is independent, so slices of 3
    give the map of one batch bit for bit."""
    import pdav.analysis.flows.torque_basin as tb

    _, coarse, _ = maps
    monkeypatch.setattr(tb, "SLICE_POINTS", 3)
    again = torque_basin(
        paper_scenario(), [HUGE, *MID, TINY], POINTS, horizon=HORIZON, tol=TOL, sample_rate=25000.0,
        steps_per_sample=8,
    )  # fmt: skip
    for name in ("d_final", "d_final_free", "peak_demand", "converged"):
        np.testing.assert_array_equal(getattr(again, name), getattr(coarse, name), err_msg=name)
