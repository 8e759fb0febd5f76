"""The reproduction report in a real browser: renders offline, every figure loads.

Needs Debian's Chromium (``apt-get install chromium``; ``.ci/run`` installs it) and the
Python package playwright (the ``test`` extra), which drives it without downloading a
browser of its own.
"""

import json
import shutil

import pytest

from pdav.io.scenario import paper_scenario
from pdav.model.params import Scenario
from pdav.report import reproduce

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def short_paper_scenario() -> Scenario:
    import dataclasses

    sc = paper_scenario()
    return dataclasses.replace(sc, reference=sc.reference.with_segment_duration(0.3))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "pdav-report"
    res = reproduce(short_paper_scenario(), out)
    return out, res


def test_report_is_written_with_its_summary(report):
    out, res = report
    summary = json.loads((out / "summary.json").read_text())
    for s in res.sections:
        assert s.key in summary
    assert (out / "report.html").stat().st_size > 100_000


def test_second_run_reuses_the_cache(report):
    out, _ = report
    again = reproduce(short_paper_scenario(), out)
    assert all(again.cached.values())


def test_report_renders_in_chromium_offline(report):
    if CHROMIUM is None:
        pytest.fail("Chromium is not installed: run `apt-get install chromium` (Debian) to run this test")
    from playwright.sync_api import sync_playwright

    out, res = report
    page_url = (out / "report.html").resolve().as_uri()
    requests, console_errors, page_errors = [], [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.on("request", lambda r: requests.append(r.url))
        page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: page_errors.append(str(e)))
        page.goto(page_url, wait_until="load")
        page.wait_for_timeout(500)
        images = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
        plots = page.evaluate(
            "Array.from(document.querySelectorAll('.pdav-plotly')).map("
            "d => d.classList.contains('js-plotly-plot') && d.querySelector('.main-svg') !== null)"
        )
        shot = out.parent / "report-screenshot.png"
        page.screenshot(path=str(shot), full_page=False)
        browser.close()
    assert not console_errors and not page_errors, (console_errors, page_errors)
    assert [u for u in requests if u != page_url] == [], requests
    n_png = sum(f.path.endswith(".png") for s in res.sections for f in s.figures)
    n_plotly = sum(f.path.endswith(".plotly.json") for s in res.sections for f in s.figures)
    assert len(images) == n_png and all(ok and w > 0 for ok, w in images)
    assert len(plots) == n_plotly and all(plots)
    assert shot.stat().st_size > 10_000
