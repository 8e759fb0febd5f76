"""The collector's first threshold while pdav works (:mod:`pdav._gc`): raised in the block,
the caller's put back after it, a collector the process turned off left alone."""

from __future__ import annotations

import gc

import pytest

from pdav._gc import FIRST_THRESHOLD, fewer_collections


@pytest.fixture
def defaults():
    """CPython's default thresholds for the test (the suite's conftest raises them)."""
    saved = gc.get_threshold()
    gc.set_threshold(700, 10, 10)
    yield
    gc.set_threshold(*saved)


def test_raised_in_the_block_and_put_back_after_it(defaults):
    with fewer_collections():
        assert gc.get_threshold() == (FIRST_THRESHOLD, 10, 10)
    assert gc.get_threshold() == (700, 10, 10)
    with pytest.raises(KeyError), fewer_collections():
        raise KeyError("x")
    assert gc.get_threshold() == (700, 10, 10)


def test_a_callers_own_settings_are_kept(defaults):
    gc.set_threshold(50_000, 3, 4)  # higher already: not lowered
    with fewer_collections():
        assert gc.get_threshold() == (50_000, 3, 4)
    gc.set_threshold(0, 10, 10)  # automatic collection off: stays off
    with fewer_collections():
        assert gc.get_threshold() == (0, 10, 10)
    gc.set_threshold(700, 10, 10)
    gc.disable()
    try:
        with fewer_collections():
            assert gc.get_threshold() == (700, 10, 10) and not gc.isenabled()
    finally:
        gc.enable()


def test_the_command_line_raises_it_for_the_command_only(defaults, monkeypatch):
    import pdav.cli as cli

    seen = []

    def fake_run(argv):
        seen.append(gc.get_threshold())
        return 0

    monkeypatch.setattr(cli, "_run", fake_run)
    cli.main(["--help"])
    assert seen == [(FIRST_THRESHOLD, 10, 10)]
    assert gc.get_threshold() == (700, 10, 10)


def test_a_report_worker_runs_its_study_with_it(defaults, monkeypatch, tmp_path):
    import pdav.report.run_study as rs
    from pdav.report import workers

    seen = []
    monkeypatch.setattr(rs, "run_study", lambda study, name, sc, out, step: seen.append(gc.get_threshold()))
    workers._work("simulate", None, None, str(tmp_path))
    assert seen == [(FIRST_THRESHOLD, 10, 10)]
    assert gc.get_threshold() == (700, 10, 10)
