"""The studies of ``pdav reproduce``, one function per paper section.

Each study takes the scenario and a folder to write into, and returns a :class:`Section`:
its ``--json`` summary, a "paper | pdav | difference" table, its figures beside the
paper's captions, and a plain statement wherever pdav finds something other than the paper.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ..io import dumps_json
from ..params import Scenario
from .model import Figure, Finding, Row, Section, difference

__all__ = ["simulate_study", "STUDIES"]


def _bound_row(quantity: str, paper_text: str, bound: float, value: float, unit: str) -> Row:
    ok = value < bound
    return Row(
        quantity,
        paper_text,
        f"{value:.4g} {unit}",
        difference(bound, value),
        "within the paper's bound" if ok else "ABOVE the paper's bound",
    )


def simulate_study(sc: Scenario, out: Path) -> Section:
    """Sec. IV, Fig. 2: the tracking case with the literal and the consistent reference."""
    from ..dataset import simulation_dataset
    from ..io import write_netcdf
    from ..metrics import spectra, tracking_summary
    from ..plots.tracking import fig2_panels
    from ..simulate import simulate

    res = simulate(sc)
    spec = spectra(res)
    summary = tracking_summary(res, spec)
    write_netcdf(simulation_dataset(res), out / "simulation.nc")
    (out / "simulate.json").write_text(dumps_json(summary))
    paths = fig2_panels(res, spec, out)
    cons_sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, kind="consistent"))
    cons = tracking_summary(simulate(cons_sc))
    summary_all = {**summary, "consistent_reference": {k: cons[k] for k in (
        "max_pointing_error_percent", "max_spin_error", "max_torque")}}  # fmt: skip
    rows = [
        _bound_row(
            "max pointing error Psi%", "below 8e-5 %", 8e-5, summary["max_pointing_error_percent"], "%"
        ),  # fmt: skip
        _bound_row("max spin error e_omega3", "below 6e-3 rad/s", 6e-3, summary["max_spin_error"], "rad/s"),
        Row(
            "max control torque |u|",
            "up to about 0.2 N m",
            f"{summary['max_torque']:.4g} N m",
            difference(0.2, summary["max_torque"]),
            "components " + ", ".join(f"{c:.3g}" for c in summary["max_torque_components"]),
        ),  # fmt: skip
        Row("SO(3) drift max |R^T R - I|", "not reported", f"{summary['orthogonality_error']:.2g}"),
        Row(
            "max Psi% with the consistent reference",
            "not reported",
            f"{cons['max_pointing_error_percent']:.3g} %",
            "",
            "DESIGN item 3",
        ),  # fmt: skip
    ]
    captions = [
        ("Fig. 2a: attitude manoeuvre with projections (green)", "pointing path q(t) on S^2, q_d dashed"),
        ("Fig. 2b: top, percentage pointing error; bottom, propeller spin error", "Psi% and e_omega3"),
        (
            "Fig. 2c: precession rate (top), nutation rate (middle), their FFTs (bottom)",
            "Euler 3-1-3 rates by eq:omegaeuler and Hann amplitude spectra",
        ),  # fmt: skip
        ("Fig. 2d: control effort", "u1, u2, u3 and |u| in body axes"),
    ]
    figures = [Figure(p.name, a, b) for p, (a, b) in zip(paths, captions, strict=True)]
    findings = [
        Finding(
            "With the paper's literal reference (R_d without spin, omega_d = spin e3) the sliding "
            "variable s is driven by R_d's rotation; with a dynamically consistent reference "
            "ds/dt = -gamma s holds exactly and the pointing error falls to the numerical floor.",
            f"max Psi% {summary['max_pointing_error_percent']:.3g} % (literal) against "
            f"{cons['max_pointing_error_percent']:.3g} % (consistent); the decay test "
            "tests/test_closed_loop.py::test_sliding_variable_decays_exactly_with_a_consistent_reference",
            "pdav simulate --json --reference consistent",
        )
    ]
    return Section(
        key="simulate",
        title="IV. A PDAV tracking case (Fig. 2)",
        intro=(
            "90 deg about E1 then 90 deg about E3, minimum-snap segments of 2 s each and a 0.5 s hold, "
            f"spin 1000 rad/s, RKMK4 at h = {res.step:g} s ({res.steps} steps, "
            f"{res.wall_time:.2f} s of integration). Maxima are taken over every step."
        ),
        summary=summary_all,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["simulation.nc", "simulate.json"],
    )


STUDIES = {"simulate": simulate_study}
