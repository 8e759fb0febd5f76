"""`pdav reproduce`'s cache: reused for the same inputs and code, recomputed otherwise."""

import dataclasses
import importlib

import pytest

from pdav import Gains, PdavError
from pdav.io.scenario import paper_scenario
from pdav.report import Figure, Row, Section, reproduce

# the module, not the function of the same name that pdav.report re-exports
reproduce_mod = importlib.import_module("pdav.report.build")

CALLS: list[str] = []


def tiny_study(sc, out):
    CALLS.append("tiny")
    (out / "tiny.txt").write_text(f"gamma = {sc.gains.gamma}\n")
    return Section(
        key="tiny",
        title="tiny",
        intro="a study that only writes a file",
        summary={"gamma": sc.gains.gamma},
        rows=[Row("gamma", "500", str(sc.gains.gamma))],
        figures=[],
        files=["tiny.txt"],
    )


def failing_study(sc, out):
    (out / "half.txt").write_text("half")
    raise PdavError("study failed")


@pytest.fixture(autouse=True)
def _reset():
    CALLS.clear()


def test_same_inputs_reuse_the_cache_and_restore_files(tmp_path):
    out = tmp_path / "rep"
    a = reproduce(paper_scenario(), out, {"tiny": tiny_study})
    (out / "tiny.txt").unlink()
    b = reproduce(paper_scenario(), out, {"tiny": tiny_study})
    assert a.cached == {"tiny": False} and b.cached == {"tiny": True}
    assert CALLS == ["tiny"]
    assert (out / "tiny.txt").read_text() == "gamma = 500.0\n"
    assert (out / "report.html").is_file() and (out / "summary.json").is_file()


def test_changed_scenario_or_code_recomputes(tmp_path, monkeypatch):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, {"tiny": tiny_study})
    other = dataclasses.replace(paper_scenario(), gains=Gains(gamma=400.0))
    assert reproduce(other, out, {"tiny": tiny_study}).cached == {"tiny": False}
    assert (out / "tiny.txt").read_text() == "gamma = 400.0\n"
    monkeypatch.setattr(reproduce_mod, "code_digest", lambda: "edited source")
    assert reproduce(other, out, {"tiny": tiny_study}).cached == {"tiny": False}
    assert CALLS == ["tiny"] * 3
    # only the current entry is kept
    assert len(list((out / reproduce_mod.CACHE).iterdir())) == 1


def test_a_failing_study_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, {"tiny": tiny_study})
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    with pytest.raises(PdavError, match="study failed"):
        reproduce(paper_scenario(), out, {"tiny": tiny_study, "bad": failing_study})
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before and not (out / "half.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".rep.tmp")]


def test_figure_types_are_checked(tmp_path):
    def bad_figure(sc, out):
        (out / "x.svg").write_text("<svg/>")
        return Section("bad", "bad", "", {}, figures=[Figure("x.svg", "p", "c")])

    with pytest.raises(ValueError, match="unsupported type"):
        reproduce(paper_scenario(), tmp_path / "rep", {"bad": bad_figure})


def test_sigterm_unwinds_and_removes_the_staging_folder(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "rep"
    p = subprocess.Popen(
        [sys.executable, "-c", "from pdav.cli import main; main()", "reproduce", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not list(tmp_path.glob(".rep.tmp-*")) and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130 and "pdav: interrupted" in err
    assert not out.exists() and not list(tmp_path.glob(".rep.tmp-*"))
