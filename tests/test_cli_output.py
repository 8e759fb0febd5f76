"""Command output through the one pipeline: tables within 80 columns, the refusals and help
texts of issue 12, and `--json` built from the result objects."""

import dataclasses
import io
import json

import pytest
from rich.console import Console

from pdav.cli import main
from pdav.cli._output import WIDTH, table


def _run(capsys, argv):
    """Exit code (0 when main returns, as it does after --help) and the captured output."""
    try:
        main(argv)
        code = 0
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr()


def test_tables_wrap_long_cells_instead_of_cutting_them():
    buf = io.StringIO()
    con = Console(file=buf, width=WIDTH)
    cells = ["equilibrium-antipodal-" * 3, "asymptotically stable focus", "x" * 120]
    con.print(table("t", ["a", "b", "c"], [cells]))
    out = buf.getvalue()
    assert max(len(line) for line in out.splitlines()) <= WIDTH
    assert "\u2026" not in out and "..." not in out
    assert out.count("x") >= 120  # the long cell is wrapped, every character kept


def test_linearize_table_fits_80_columns(capsys):
    main(["linearize", "--equilibrium", "antipodal"])
    out = capsys.readouterr().out
    assert "true classification" in out and "adm.: admissible" in out
    assert max(len(line) for line in out.splitlines()) <= WIDTH
    assert "\u2026" not in out


def test_linearize_json_is_the_result_objects_dict(capsys):
    from pdav.analysis.linear.linearize_report import linearize_report
    from pdav.io.scenario import paper_scenario

    main(["linearize", "--json"])
    d = json.loads(capsys.readouterr().out)
    rep = linearize_report(paper_scenario(), "desired")
    assert d["classification"] == rep.classification
    assert d["frozen"]["eigenvalues"] == [[z.real, z.imag] for z in map(complex, rep.frozen.eigenvalues)]


def test_linearize_lists_its_equilibria(capsys):
    code, cap = _run(capsys, ["linearize", "--help"])
    assert code == 0 and "desired" in cap.out and "antipodal" in cap.out
    code, cap = _run(capsys, ["linearize", "--equilibrium", "sideways"])
    assert code == 2 and "desired" in cap.err and "antipodal" in cap.err


def test_manifold_refuses_the_true_method_at_the_desired_equilibrium(capsys, tmp_path):
    out = tmp_path / "m"
    code, cap = _run(capsys, ["manifold", "--equilibrium", "desired", "--method", "true", "--out", str(out)])
    assert code == 2 and "saddle" in cap.err and len(cap.err.strip().splitlines()) == 1
    assert not out.exists()


def test_manifold_shoot_help_reads(capsys):
    code, cap = _run(capsys, ["manifold", "--help"])
    text = " ".join(cap.out.split())
    assert code == 0 and "comparison.'true+shooting'" not in text and "true+shooting" in text


def test_frequency_at_another_spin_looks_for_the_line_predicted_there():
    """At omega_d = 600 rad/s the line searched for is eq:freqest's, not the paper's 318.6454 Hz."""
    from pdav.analysis.linear.frequency import PAPER_FFT_HZ, nutation_estimate
    from pdav.analysis.linear.frequency_report import frequency_report
    from pdav.analysis.tracking.actuator import with_spin_and_duration
    from pdav.io.scenario import paper_scenario

    sc = paper_scenario()
    ref = dataclasses.replace(sc.reference.with_segment_duration(0.2), hold=0.1)
    sc = dataclasses.replace(sc, reference=ref)
    rep = frequency_report(with_spin_and_duration(sc, spin=600.0))
    assert rep.line_hz == pytest.approx(nutation_estimate(sc, spin=600.0).nutation_hz, rel=1e-12)
    assert rep.line_hz != PAPER_FFT_HZ and "600" in rep.line_source
    d = rep.to_dict()
    assert d["paper_fft_line"]["hz"] == rep.line_hz
    assert all(c is None or c["minus_paper_fft_hz"] is None for c in d["comparison"].values())
    # lines reported stand 10x above their surroundings: no rounding-noise "peaks"
    for s in rep.spectra.values():
        for p in s.peaks:
            assert p.amplitude > 1e-9 * s.peaks[0].amplitude, (s.name, p)


def test_actuator_chart_prints_its_table(capsys, tmp_path):
    out = tmp_path / "act"
    main(["actuator-chart", "--durations", "0.1", "--spins", "1000", "--out", str(out)])
    text = capsys.readouterr().out
    assert "peak torque (N m)" in text and "1000" in text
    assert max(len(line) for line in text.splitlines()) <= WIDTH
    assert (out / "actuator_demand.png").is_file()
