"""`pdav reproduce`'s studies in worker processes: the same report, files and cache as in
one process; errors, collisions and a killed parent handled."""

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from pdav import PdavError
from pdav.io.scenario import paper_scenario
from pdav.report import Row, Section, reproduce
from pdav.report.workers import picklable, report_workers


# module-level, so that a spawned worker can import them by name
def alpha_study(sc, out, progress=None):
    if progress is not None:
        progress(1, 2)
    (out / "alpha.txt").write_text(f"pid {os.getpid()} gamma {sc.gains.gamma}\n")
    return Section("alpha", "alpha", "writes alpha.txt", {"gamma": sc.gains.gamma}, [Row("g", "", "1")])


def beta_study(sc, out):
    (out / "beta.txt").write_text(f"pid {os.getpid()} eta {sc.gains.eta}\n")
    return Section("beta", "beta", "writes beta.txt", {"eta": sc.gains.eta}, files=["beta.txt"])


def warning_study(sc, out):
    import warnings

    warnings.warn("a study's own warning", UserWarning, stacklevel=1)
    (out / "warned.txt").write_text("w")
    return Section("warned", "warned", "", {})


def clash_study(sc, out):
    (out / "alpha.txt").write_text("also alpha\n")
    return Section("clash", "clash", "", {})


def failing_study(sc, out):
    (out / "half.txt").write_text("half")
    raise PdavError("study failed in a worker")


def _studies(closure_too: bool = True):
    def gamma_here(sc, out):  # a closure: cannot be sent to a worker, runs in the parent
        (out / "here.txt").write_text(f"pid {os.getpid()}\n")
        return Section("here", "here", "", {"pid": os.getpid()})

    s = {"alpha": alpha_study, "beta": beta_study}
    if closure_too:
        s["here"] = gamma_here
    return s


def _pid(path):
    return int(path.read_text().split()[1])


def test_workers_give_the_in_process_report_and_cache(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    a = reproduce(paper_scenario(), one, _studies(), workers=1)
    events = []
    b = reproduce(
        paper_scenario(),
        two,
        _studies(),
        workers=2,
        on_start=lambda n: events.append(("start", n)),
        on_step=lambda n, d, t: events.append(("step", n)),
        on_done=lambda n, c, s: events.append(("done", n)),
    )
    assert [s.key for s in b.sections] == ["alpha", "beta", "here"]  # the studies' order
    assert b.cached == {"alpha": False, "beta": False, "here": False}
    assert [s.to_dict() for s in a.sections] == [s.to_dict() for s in b.sections]
    # alpha and beta ran in other processes, the closure in this one
    assert _pid(two / "alpha.txt") != os.getpid() and _pid(two / "beta.txt") != os.getpid()
    assert _pid(two / "here.txt") == os.getpid()
    # the same files and cache entries (keys: scenario, code, name) as in one process
    names = {p.name for p in one.iterdir()} - {"report.html"}
    assert names == {p.name for p in two.iterdir()} - {"report.html"}
    assert sorted(p.name for p in (one / ".pdav-cache").iterdir()) == sorted(
        p.name for p in (two / ".pdav-cache").iterdir()
    )
    assert not [p for p in two.iterdir() if p.name.startswith(".study-")]
    # every study started once, before it was done; alpha's sub-step came through
    for n in ("alpha", "beta", "here"):
        assert events.count(("start", n)) == 1 and events.count(("done", n)) == 1
        assert events.index(("start", n)) < events.index(("done", n))
    assert ("step", "alpha") in events
    sc = paper_scenario()
    summary = json.loads((two / "summary.json").read_text())
    assert summary["alpha"] == {"gamma": sc.gains.gamma} and summary["beta"] == {"eta": sc.gains.eta}
    # a second run restores every study from the verified cache, computing nothing
    written = (two / "alpha.txt").read_text()
    again = reproduce(paper_scenario(), two, _studies(), workers=2)
    assert again.cached == {"alpha": True, "beta": True, "here": True}
    assert (two / "alpha.txt").read_text() == written  # the first worker's pid: not rerun


def test_a_study_failing_in_a_worker_leaves_the_folder_as_it_was(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, _studies(closure_too=False), workers=2)
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    with pytest.raises(PdavError, match="study failed in a worker"):
        reproduce(
            paper_scenario(), out, {"alpha": alpha_study, "bad": failing_study}, workers=2, use_cache=False
        )
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert after == before and not (out / "half.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".rep.tmp")]


def test_a_warning_in_a_worker_reaches_the_parent(tmp_path):
    # the parent shows it as its own (the CLI: one line after the command), not the worker
    with pytest.warns(UserWarning, match="a study's own warning"):
        res = reproduce(
            paper_scenario(), tmp_path / "rep", {"alpha": alpha_study, "w": warning_study}, workers=2
        )
    assert res.cached == {"alpha": False, "w": False}


def test_two_studies_writing_one_name_is_an_error(tmp_path):
    with pytest.raises(PdavError, match="alpha.txt, which another study wrote too"):
        reproduce(paper_scenario(), tmp_path / "rep", {"alpha": alpha_study, "clash": clash_study}, workers=2)
    assert not (tmp_path / "rep").exists()


def test_worker_count_from_the_environment(monkeypatch):
    monkeypatch.setenv("PDAV_REPORT_WORKERS", "1")
    assert report_workers() == 1
    monkeypatch.setenv("PDAV_REPORT_WORKERS", "two")
    with pytest.raises(PdavError, match="PDAV_REPORT_WORKERS='two' is not a positive whole number"):
        report_workers()
    monkeypatch.delenv("PDAV_REPORT_WORKERS")
    assert 1 <= report_workers() <= 2
    assert picklable(alpha_study) and not picklable(lambda sc, out: None)


SLEEPER = textwrap.dedent(
    """
    import sys
    from pdav.io.scenario import paper_scenario
    from pdav.report import reproduce
    sys.path.insert(0, sys.argv[2])
    import sleepers

    if __name__ == "__main__":
        reproduce(paper_scenario(), sys.argv[1], {"a": sleepers.sleep_a, "b": sleepers.sleep_b}, workers=2)
    """
)
SLEEPERS = textwrap.dedent(
    """
    import os, time
    from pathlib import Path

    def _sleep(tag, out):
        Path(os.environ["PIDS"], tag).write_text(str(os.getpid()))
        time.sleep(120)

    def sleep_a(sc, out):
        _sleep("a", out)

    def sleep_b(sc, out):
        _sleep("b", out)
    """
)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purpose
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return True


@pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")
def test_workers_die_with_a_killed_parent(tmp_path):
    pids = tmp_path / "pids"
    pids.mkdir()
    (tmp_path / "sleepers.py").write_text(SLEEPERS)
    (tmp_path / "main.py").write_text(SLEEPER)
    p = subprocess.Popen(
        [sys.executable, str(tmp_path / "main.py"), str(tmp_path / "rep"), str(tmp_path)],
        env={**os.environ, "PIDS": str(pids)},
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while len(list(pids.iterdir())) < 2 and time.monotonic() < deadline and p.poll() is None:
        time.sleep(0.05)
    assert p.poll() is None, p.communicate()
    children = [int(f.read_text()) for f in pids.iterdir()]
    assert len(children) == 2
    p.send_signal(signal.SIGKILL)  # no unwinding: the workers must notice by themselves
    p.wait(timeout=30)
    deadline = time.monotonic() + 10
    while any(_alive(c) for c in children) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(c) for c in children)
