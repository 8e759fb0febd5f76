"""The "Gains for this vehicle" study of ``pdav reproduce`` (issue 24; not in the paper): on a
scenario with ``[implementation]``, the gains :func:`pdav.design` finds for its sample rate,
delay and actuator under its ``[design]`` spec, beside the scenario's own. Every sentence is
built from the numbers of :class:`pdav.analysis.robustness.design.GainDesign`."""

from __future__ import annotations

from pathlib import Path

from pdav.io.output import atomic_write_text, dumps_json, write_netcdf
from pdav.model.params import Scenario
from pdav.report.model import Finding, Row, Section
from pdav.report.scenario_text import Commands

__all__ = ["design_study"]


def _binds(w: dict) -> str:
    kind, v = w["kind"], w["value"]
    what = {
        "gain": f"torque scale {v:.3g}",
        "delay": f"delay {1e6 * v:.4g} us",
        "inertia": f"inertia {v:.3g} J",
    }
    return f"{what[kind]} (spectral radius {w['spectral_radius']:.4g})"


def design_study(sc: Scenario, out: Path, progress=None) -> Section:
    """Robust gains for this scenario's hardware (docs/design_gains.md)."""
    from pdav.analysis.robustness.design import design
    from pdav.io.scenario import scenario_toml
    from pdav.plots.design import write_design_figures
    from pdav.report.study_files import SCENARIO_FILE, captioned

    cmd = Commands.for_scenario(sc, SCENARIO_FILE)
    r = design(sc, progress=None if progress is None else (lambda f: progress(int(100 * f), 100)))
    d = r.to_dict()
    atomic_write_text(out / "design.json", dumps_json(d))
    write_netcdf(r.to_xarray(), out / "design.nc")
    atomic_write_text(
        out / "design.toml", scenario_toml(r.designed_scenario(), "pdav design: the designed gains")
    )
    write_design_figures(r, out)
    g, g0, s = r.gains, sc.gains, r.spec
    own = "fails the spec" if r.scenario_decay_rate is None else f"{r.scenario_decay_rate:.4g} 1/s"
    rows = [
        Row("meets the spec", "", "yes" if r.feasible else "no gains can", note=""),
        Row("designed Lambda, eta, gamma", "", f"{g.Lambda:.4g} 1/s^2, {g.eta:.4g} 1/s, {g.gamma:.4g} 1/s",
            note=f"the scenario's: {g0.Lambda:.4g}, {g0.eta:.4g}, {g0.gamma:.4g}"),
        Row("worst-case decay rate sigma", "", f"{r.decay_rate:.4g} 1/s",
            note=f"the scenario's gains: {own}"),
        Row("where it binds", "", _binds(r.worst_case),
            note=f"the scenario's: {_binds(r.scenario_worst_case)}"),
        Row("lowest sample rate any gains meet it", "",
            r.rate_answer,
            note=f"this scenario's: {r.sample_rate_hz:g} Hz (delay kept at {r.delay_s:g} s)"),
    ]  # fmt: skip
    c = r.confirmation
    if c is not None:
        rows.append(
            Row("manoeuvre at each family's worst value (simulated)", "",
                "settles" if c.converged else "does NOT settle in every family",
                note=", ".join(f"{k}: {m['final_pointing_error_deg']:.2g} deg at the end"
                               for k, m in c.manoeuvre.items()))
        )  # fmt: skip
        rows.append(
            Row("decay of a 0.1 degree step (simulated)", "", f"{c.measured_decay_rate:.4g} 1/s",
                note=("within 5 % of sigma" if c.decay_agrees else "NOT within 5 % of sigma"))
        )  # fmt: skip
        lim = "no torque limit given" if c.torque_limit is None else f"limit {max(c.torque_limit):.4g} N m"
        rows.append(Row("peak torque of the manoeuvre", "", f"{c.peak_torque:.4g} N m", note=lim))
    findings = []
    if r.feasible and r.scenario_decay_rate is not None and r.decay_rate > 1.5 * r.scenario_decay_rate:
        findings.append(
            Finding(
                f"Under the same spec, the designed gains decay {r.decay_rate / r.scenario_decay_rate:.1f} "
                "times faster in the worst case than the scenario's.",
                f"sigma {r.decay_rate:.4g} against {r.scenario_decay_rate:.4g} 1/s "
                f"at {r.sample_rate_hz:g} Hz.",
                cmd("design", "--json"),
            )
        )
    if not r.feasible:
        findings.append(
            Finding(
                f"No gains meet the spec at {r.sample_rate_hz:g} Hz; the lowest rate at which some do: "
                f"{r.rate_answer}.",
                f"best worst-case sigma {r.decay_rate:.4g} 1/s; {_binds(r.worst_case)} binds.",
                cmd("design", "--json"),
            )
        )
    figures = [
        captioned(out, "design_plane.png", "(no counterpart)", "worst-case decay over the gain plane"),
        captioned(out, "design_rates.png", "(no counterpart)", "worst-case decay against the sample rate"),
    ]
    return Section(
        key="design",
        title="Gains for this vehicle (not in the paper)",
        intro=(
            "The gains that make this scenario's sampled loop "
            f"({r.sample_rate_hz:g} Hz, delay {r.delay_s:g} s"
            + (f", actuator lag {r.bandwidth_hz:g} Hz" if r.bandwidth_hz else "")
            + f") decay fastest in the worst case of its [design] spec: the applied torque scaled within "
            f"+-{s.gain_margin_db:g} dB, {s.delay_margin_s:g} s more delay, the inertia within "
            f"+-{100 * s.inertia_uncertainty:g} %, one family at a time (docs/design_gains.md). "
            "At linear order the loop depends on the gains only through Lambda/eta and gamma, so the "
            "search is over that plane, with eta kept; the answer is confirmed by simulating the "
            "nonlinear sampled loop. The designed scenario is design.toml. Shown by: "
            + cmd("design", "--json")
        ),
        summary=d,
        rows=rows,
        figures=figures,
        findings=findings,
        files=["design.json", "design.nc", "design.toml"],
    )
