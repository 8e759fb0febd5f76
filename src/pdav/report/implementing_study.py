"""The "Implementing PDAV" study of ``pdav reproduce`` (issue 14 item 5; not in the paper).

What a vehicle needs to run this scenario's PDAV loop on hardware: the critical
zero-order-hold rate against the spin, the delay margin and the lowest actuator lag
bandwidth at a hardware rate, the torque limit the manoeuvre survives, the fraction of
initial attitudes that converge under a torque limit, and the pointing error the gyro noise
causes. Every number comes from :func:`pdav.analysis.sampled.implementing.implementing_pdav` for the
report's scenario; every sentence is built from them (the paper gives none of these).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pdav.io.output import atomic_write_text, dumps_json, write_netcdf
from pdav.model.implementation import MAX_DELAY_PERIODS
from pdav.model.params import Scenario
from pdav.report.model import Finding, Row, Section
from pdav.report.scenario_text import Commands, eq

__all__ = ["implementing_study"]


def _us(s: float) -> str:
    return f"{1e6 * s:.4g} us"


#: where the critical-rate scan looks (pdav.analysis.sampled.critical.critical_sample_rate)
_SCAN_WORDS = (
    "scanned down from 50 times the fastest closed-loop rate, and no higher than the rate at which "
    f"the delay is {MAX_DELAY_PERIODS} sample periods (the delay is held in seconds, never shortened)"
)


def _no_crit(crit: float) -> str:
    """A critical rate that is not a number, in words (NaN: unstable at the scan's top; 0:
    stable to its bottom)."""
    if crit == 0.0:
        return "none: stable at every rate scanned, down to 1e-3 of the top"
    return (
        "none: unstable at every rate scanned (sampling faster does not stabilize this loop, its delay "
        "or its actuator)"
    )


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:.3g}" for x in v) + ")"


def _float_rows(sc: Scenario, cmd, run=None) -> list[Row]:
    """Whether the C export in single precision flies this scenario as well as pdav's law
    (``run(sc, "c32")``, default :func:`pdav.analysis.sampled.controller_in_loop.controller_in_loop`):
    only for a scenario with real hardware (``[implementation]``), and only where a C
    compiler exists."""
    shown = cmd("simulate", "--controller", "c32", "--json")
    what = "the C export (pdav export c) in float, in the sampled loop"
    if sc.implementation is None:
        return [Row(f"{what}: single precision suffices?", "", "not run", "",
                    "the scenario has no [implementation] section (its loop rate)")]  # fmt: skip
    from pdav.analysis.sampled.controller_in_loop import controller_in_loop
    from pdav.integrate.c_controller import CompilerError

    try:
        res = (controller_in_loop if run is None else run)(sc, "c32")
    except CompilerError as e:
        return [Row(f"{what}: single precision suffices?", "", "not run", "", str(e))]
    c, m = res.exported, res.model
    if m.diverged:
        return [Row(f"{what}: single precision suffices?", "", "not compared", "",
                    "the sampled loop diverges with pdav's own law here: nothing to match")]  # fmt: skip
    verdict = {True: "yes", False: "NO"}[bool(res.single_precision_suffices)]
    return [
        Row(
            f"{what}: single precision suffices?",
            "",
            verdict,
            "",
            f"float against double: max Psi% {c.max_pointing_error_percent:.4g} against "
            f"{m.max_pointing_error_percent:.4g} %, max spin error {c.max_spin_error:.4g} against "
            f"{m.max_spin_error:.4g} rad/s (suffices: each within 10 %, or the spin error within float's "
            f"resolution at the spin; diverged: {'YES' if c.diverged else 'no'}). Shown by: {shown}",
        ),
        Row(
            "float controller against pdav's: largest differences over the run",
            "",
            f"{res.max_rotation_difference:.3g} in R, {res.max_omega_difference:.3g} rad/s",
            "",
            f"commands differ by up to {res.max_command_difference:.3g} N m",
        ),
    ]


def _basin_and_noise(tb, ne, peak: float | None, least: float | None, cmd) -> tuple[list[Row], str, Finding]:
    """The rows of the torque-limited basin and of the gyro noise, the basin's command, and
    its finding."""
    x, f = tb.limit_scale, tb.fraction_converged
    full = x[f >= tb.fraction_free]
    k_peak = None if peak is None else int(np.argmin(np.abs(np.log(x / peak))))
    rows = [
        Row(
            f"basin: peak demand from {tb.points.shape[0]} initial attitudes (largest axis)",
            "",
            f"up to {np.nanmax(tb.peak_demand):.4g} N m "
            f"(median {np.median(tb.peak_demand.max(axis=1)):.3g} N m)",
            "",
            f"R_d = I held, {tb.horizon_s:.3g} s at {tb.sample_rate_hz:.4g} Hz; converged: {eq('eq:dmet')} "
            f"below {tb.tol:g} at the last sample",
        ),
        Row(
            "basin: fraction converged without a limit / with every limit down to",
            "",
            f"{tb.fraction_free:.3g} / " + (f"{full.min():.4g} N m" if full.size else "none of the limits"),
            "",
            "fraction against the limit: "
            + ", ".join(f"{a:.3g} N m: {b:.2f}" for a, b in zip(x, f, strict=True)),
        ),
        Row(
            "basin: fraction converged at about the manoeuvre's peak demand",
            "",
            "-" if k_peak is None else f"{f[k_peak]:.2f} at {x[k_peak]:.3g} N m",
            "",
            "the fraction " + ("never rises" if tb.monotone else "is NOT monotone") + " as the limit shrinks",
        ),
    ]
    for nd, mx, rms in zip(ne.densities, ne.max_deg, ne.rms_deg, strict=True):
        rows.append(
            Row(
                f"pointing error with gyro noise {nd:g} rad/s/sqrt(Hz)",
                "",
                f"{rms:.3g} deg RMS, {mx:.3g} deg max" if math.isfinite(mx) else "the loop diverges",
                "",
                f"over a {ne.hold_s:g} s hold at the desired equilibrium, seed {ne.seed}",
            )
        )
    basin_cmd = cmd(
        "basin",
        "--torque-limits",
        ",".join(f"{v:.12g}" for v in x),
        "--sample-rate",
        f"{tb.sample_rate_hz:.12g}",
        "--points",
        str(tb.points.shape[0]),
        "--horizon",
        f"{tb.horizon_s:g}",
        "--json",
    )
    finding = Finding(
        (
            f"Recovering from a large initial error demands far more torque than the manoeuvre: up to "
            f"{np.nanmax(tb.peak_demand):.3g} N m against the manoeuvre's {peak:.3g} N m; under a limit "
            f"near the manoeuvre's peak {f[k_peak]:.0%} of the initial attitudes converge."
            if peak is not None
            else f"Recovering from a large initial error demands up to {np.nanmax(tb.peak_demand):.3g} N m."
        ),
        f"{tb.points.shape[0]} attitudes of the basin map's lattice, sampled loop at "
        f"{tb.sample_rate_hz:.4g} Hz, {tb.horizon_s:.3g} s"
        + ("" if least is None else f"; the manoeuvre survives limits down to {least:.3g} N m"),
        basin_cmd,
    )
    return rows, basin_cmd, finding


def implementing_study(sc: Scenario, out: Path, progress=None) -> Section:
    """Sample rate, delay, actuator and sensor requirements of this scenario's loop."""
    from pdav.analysis.sampled.implementing import STEPS, implementing_pdav, sweep_option
    from pdav.plots.implementing import write_noise_figure, write_torque_basin_figure
    from pdav.plots.sampling import write_sampling_figure
    from pdav.report.study_files import SCENARIO_FILE, captioned

    cmd = Commands.for_scenario(sc, SCENARIO_FILE)

    def say(what: str) -> None:
        if progress is not None:
            progress(STEPS.index(what), len(STEPS))

    r = implementing_pdav(sc, progress=say)
    sw, at, tm, tb, ne = r.sweep, r.at_spin, r.torque, r.basin, r.noise
    atomic_write_text(out / "implementing.json", dumps_json(r.to_dict()))
    write_netcdf(sw.to_xarray(), out / "sampling.nc")
    write_sampling_figure(sw, out / "sampling.png")
    peak = None if tm is None else float(max(tm.peak_torque))
    least = None if tm is None else float(max(tm.min_limit))
    if tb is not None:
        write_netcdf(tb.to_xarray(), out / "torque_basin.nc")
        write_torque_basin_figure(tb, out / "torque_basin.png", manoeuvre_peak=peak, manoeuvre_min=least)
    if ne is not None:
        write_netcdf(ne.to_xarray(), out / "gyro_noise.nc")
        write_noise_figure(ne, out / "gyro_noise.png")
    if progress is not None:
        progress(len(STEPS), len(STEPS))

    spin, fs, T = at.spin, r.sample_rate_hz, 1.0 / r.sample_rate_hz
    crit = at.critical_sample_rate_hz
    lam_s, lam_g = at.continuous_exponents
    conf = {True: "yes", False: "NO", None: "not run"}
    both = None if at.confirmed_below is None else (at.confirmed_below and at.confirmed_above)
    rate_words = {
        "scenario": "the scenario's [implementation] rate",
        "2x critical": "twice the critical rate rounded up; the scenario has no [implementation] section",
        "given": "the rate asked for",
    }[r.rate_source]
    has_crit = math.isfinite(crit) and crit > 0.0
    found = sw.critical_hz[np.isfinite(sw.critical_hz) & (sw.critical_hz > 0.0)]
    sweep_range = (
        "none at any spin"
        if found.size == 0
        else f"{found.min():.5g} .. {found.max():.5g} Hz"
        + ("" if found.size == sw.spins.size else f" (none at {sw.spins.size - found.size} of the spins)")
    )
    if has_crit:
        rows = [
            Row(
                f"critical zero-order-hold rate at omega_d = {spin:g} rad/s",
                "",
                f"{crit:.6g} Hz",
                "",
                f"exact one-sample map; python-control ZOH of the body-frame model {at.critical_zoh_hz:.6g} "
                f"Hz (relative difference {at.zoh_agreement:.1g}); a 1-degree step diverges at 0.8x and "
                f"converges at 1.2x: {conf[both]}",
            ),
            Row(
                "critical rate over the nutation estimate",
                "",
                f"{crit / at.nutation_hz:.3g}",
                "",
                f"{eq('eq:freqest')} gives {at.nutation_hz:.4g} Hz at this spin",
            ),
            Row(
                "critical rate over the continuous exponents |lambda|/(2 pi)",
                "",
                f"{2 * math.pi * crit / abs(lam_s):.3g} (Lambda/eta), "
                f"{2 * math.pi * crit / abs(lam_g):.3g} (gamma)",
                "",
                f"Lambda/eta = {abs(lam_s):.4g} 1/s, gamma = {abs(lam_g):.4g} 1/s",
            ),
        ]
    else:
        rows = [Row(f"critical zero-order-hold rate at omega_d = {spin:g} rad/s", "", _no_crit(crit), "",
                    _SCAN_WORDS)]  # fmt: skip
    rows += [
        Row(
            "critical rate by the ZOH of the frozen model (wrong frame)",
            "",
            "no stable rate"
            if not math.isfinite(at.critical_frozen_zoh_hz)
            else f"{at.critical_frozen_zoh_hz:.5g} Hz",
            "",
            "holds the torque in a frame that does not turn with the body",
        ),
        Row(
            f"critical rate over omega_d = {sw.spins.min():g} .. {sw.spins.max():g} rad/s",
            "",
            sweep_range,
            "",
            {
                True: "every boundary confirmed by simulation",
                False: "NOT every boundary confirmed",
                None: "no boundary to confirm" if sw.confirmed_below is not None else "not confirmed",
            }[sw.confirmed],
        ),
        Row("hardware rate of the rows below", "", f"{fs:.6g} Hz (T = {_us(T)})", "", rate_words),
    ]
    if at.spectral_radius is not None:
        rows.append(
            Row(
                "spectral radius of the one-sample map at the scenario's rate",
                "",
                f"{at.spectral_radius:.4g}",
                "",
                ("stable" if at.stable else "UNSTABLE")
                + f"; autodiff against finite differences {at.fd_rel_error:.1g}, exact against ZOH "
                f"{at.zoh_rel_error:.1g}",
            )
        )
    rows += [
        Row(
            "delay margin (ideal actuator)",
            "",
            _us(r.max_delay_s),
            "",
            f"{r.max_delay_s / T:.3g} sample periods; bisection to {r.rtol:g} (the sampling command, given "
            "this rate in [implementation], bisects to 1e-5)",
        ),
        Row(
            "lowest actuator lag bandwidth (no delay)",
            "",
            f"{r.min_actuator_bandwidth_hz:.4g} Hz",
            "",
            f"first-order lag per axis; {r.min_actuator_bandwidth_hz / fs:.3g} of the rate",
        ),
    ]
    if tm is None:
        manoeuvre = [Row("manoeuvre: torque margin", "", "not found", "", r.torque_error)]
    else:
        manoeuvre = [
            Row(
                "manoeuvre: peak torque demand |u1|, |u2|, |u3| without a limit",
                "",
                _vec(tm.peak_torque) + " N m",
                "",
                f"sampled loop at {fs:.4g} Hz; its largest pointing error {tm.unlimited_error_deg:.3g} deg",
            ),
            Row(
                "manoeuvre: smallest torque limit it survives (every axis)",
                "",
                f"{max(tm.min_limit):.4g} N m",
                "",
                f"margin {tm.margin:.3g} (peak over limit); error {tm.max_error_deg:.2g} deg at the limit, "
                f"{tm.failing_error_deg:.3g} deg just below ({tm.failing_limit[0]:.4g} N m); fails: "
                f"error above {tm.tolerance_deg:g} deg",
            ),
        ]
    rows += manoeuvre
    basin_cmd, more = None, []
    if tb is None or ne is None:
        rows.append(
            Row("basin under a torque limit; pointing error with gyro noise", "", "not run", "", r.skipped)
        )
    else:
        part, basin_cmd, finding = _basin_and_noise(tb, ne, peak, least, cmd)
        rows += part
        more.append(finding)
    for w in at.warnings:
        rows.append(Row("sensor warning", "", w))
    rows += _float_rows(sc, cmd)

    fz = at.critical_frozen_zoh_hz
    frozen = "no stable rate" if not math.isfinite(fz) else f"{fz:.4g} Hz"
    if has_crit:
        first = Finding(
            "The sample rate this loop needs is set by its gains and spin, not by the nutation "
            f"frequency alone: at omega_d = {spin:g} rad/s it needs {crit:.4g} Hz, "
            f"{crit / at.nutation_hz:.3g} times the {eq('eq:freqest')} estimate, and {sweep_range} over "
            f"{sw.spins.min():g} .. {sw.spins.max():g} rad/s.",
            f"exact one-sample map against python-control's ZOH: {at.zoh_agreement:.1g} relative; "
            "discretizing the frozen model instead gives "
            + (frozen if not math.isfinite(fz) else f"{frozen} ({fz / crit:.3g} times)"),
            cmd("sampling", "--omega-d", sweep_option(sc), "--json"),
        )
    else:
        first = Finding(
            f"No critical sample rate at omega_d = {spin:g} rad/s: {_no_crit(crit)}"
            + (
                f"; the delay margin at {fs:.4g} Hz is {_us(r.max_delay_s)} against the scenario's "
                f"{_us(sw.delay_s)}."
                if sw.delay_s > 0.0 and math.isfinite(r.max_delay_s)
                else "."
            ),
            _SCAN_WORDS,
            cmd("sampling", "--json"),
        )
    findings = [first, *more]
    figures = [
        captioned(
            out,
            "sampling.png",
            "(no counterpart: the paper assumes a continuous controller)",
            "critical ZOH rate against the spin, with the nutation estimate and the continuous exponents",
        ),
        captioned(
            out,
            "torque_basin.png",
            "(no counterpart)",
            "fraction of initial attitudes converging against the torque limit",
        ),
        captioned(
            out,
            "gyro_noise.png",
            "(no counterpart)",
            "spectrum of Psi over a hold with gyro noise, and the pointing error against the density",
        ),
    ]
    return Section(
        key="implementing",
        title="Implementing PDAV: sample rate, delay, actuator and sensors (not in the paper)",
        intro=(
            "This scenario's controller as hardware runs it: at a finite rate (zero-order hold), through "
            "an actuator with a lag, delay and torque limit, from a noisy gyro (docs/implementation.md). "
            f"Stability at the desired equilibrium (spin omega_d = {spin:g} rad/s) from the exact "
            "one-sample map in the body chart, checked by python-control's ZOH and by simulation on "
            "both sides of each boundary; the "
            f"delay, bandwidth and torque margins at {fs:.4g} Hz ({rate_words}); simulations take "
            f"{r.steps_per_sample} RKMK4 steps per period. Shown by: "
            + cmd("sampling", "--json")
            + "; "
            + cmd("sampling", "--omega-d", sweep_option(sc), "--json")
            + ("" if basin_cmd is None else "; " + basin_cmd)
        ),
        summary=r.to_dict(),
        rows=rows,
        figures=[fg for fg in figures if (out / fg.path).is_file()],
        findings=findings,
        files=[
            n
            for n in ("implementing.json", "sampling.nc", "torque_basin.nc", "gyro_noise.nc")
            if (out / n).is_file()
        ],  # fmt: skip
    )
