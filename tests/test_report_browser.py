"""The reproduction report for a scenario of one's own, and in a real browser.

The report is built once (module fixture, about 95 s on one core from a fresh clone) for a
scenario that is not the paper's: another inertia, spin 600 rad/s, one 45 deg segment of 0.3 s. Its text must
speak of that scenario (never of the paper's spin, durations or gains as its own), list its
parameters, echo them in summary.json, show every PNG it wrote, and stay under 5 MB.

The browser test needs Debian's Chromium (``apt-get install chromium``; ``.ci/run`` installs
it) and the Python package playwright (the ``test`` extra), which drives it without
downloading a browser of its own. Without Chromium it is skipped, with the reason in the
summary (``-rs``); where the environment sets ``CI``, a missing browser fails it instead.
Screenshots of the page land in ``tests/artifacts/report/`` (git-ignored), path printed.
"""

import dataclasses
import json
import os
import re
import shutil
from pathlib import Path

import pytest

from pdav.io.scenario import load_scenario, paper_scenario, scenario_to_dict
from pdav.model.params import Initial, Plant, Reference, Scenario, Segment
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
ARTIFACTS = Path(__file__).parent / "artifacts" / "report"
#: the issue's bound for the paper scenario's page; the page's size does not grow with the
#: manoeuvre (interactive traces are decimated to a fixed number of points)
MAX_HTML_BYTES = 5_000_000


def own_scenario() -> Scenario:
    """Not the paper's: other inertia, spin 600 rad/s, one 45 deg segment (cheap: 0.4 s)."""
    sc = paper_scenario()
    return dataclasses.replace(
        sc,
        plant=Plant(inertia=((4.0e-5, 0.5e-5, 0.0), (0.5e-5, 7.0e-5, 0.0), (0.0, 0.0, 6.5e-5))),
        reference=Reference(
            spin=600.0, hold=0.1, segments=(Segment(axis=(1.0, 0.0, 0.0), angle_deg=45.0, duration=0.3),)
        ),
        initial=Initial(),
    )


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report") / "pdav-report"
    # every study in this process: under xdist the other core already runs another test
    # file, and two report workers would each import JAX and compile the kernels they share
    # (measured from a fresh clone: 110 CPU-s against 132 with two workers); the workers
    # have their own tests (test_report_workers.py)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("PDAV_REPORT_WORKERS", "1")
        res = reproduce(own_scenario(), out)
    return out, res


def _text(out: Path) -> str:
    """The page's own text: scripts, data blocks and the paper's captions (which describe the
    paper's figures, labelled "Paper:") removed, tags stripped."""
    import html

    page = (out / "report.html").read_text()
    page = re.sub(r"<span class='paper'>.*?</span>", " ", page, flags=re.S)
    page = re.sub(r"<script[^>]*>.*?</script>", " ", page, flags=re.S)
    page = re.sub(r"<style[^>]*>.*?</style>", " ", page, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", " ", page))


def test_summary_echoes_the_scenario(report):
    out, res = report
    summary = json.loads((out / "summary.json").read_text())
    for s in res.sections:
        assert s.key in summary
    assert summary["scenario"] == json.loads(json.dumps(scenario_to_dict(own_scenario())))
    # the scenario file the "Shown by" commands read gives back the same scenario
    assert load_scenario(out / "scenario.toml") == own_scenario()


def test_the_text_speaks_of_this_scenario_not_the_papers(report):
    out, _ = report
    text = " ".join(_text(out).split())
    # the scenario's own values are stated ...
    assert "spin omega_d = 600 rad/s" in text and "45 deg about E1 (0.3 s)" in text
    assert "Scenario parameters" in text and "4e-05" in text and "kg m^2" in text
    # ... and never the paper's manoeuvre, spin or bounds as this scenario's
    for paper_claim in ("1000 rad/s", "2 s each", "90 deg about", "below 8e-5 %", "within the paper"):
        assert paper_claim not in text, paper_claim
    # every command that shows a result reads this scenario
    commands = r"pdav (?:simulate|linearize|frequency|manifold|stability-sweep|sampling|basin)[^;]*"
    for cmd in re.findall(commands, text):
        assert "--scenario scenario.toml" in cmd, cmd
    # the paper's columns are left out, with the reason
    assert "The paper's printed values are not shown" in text
    assert "DESIGN item" not in text


def test_every_png_is_in_the_page_and_the_page_is_small(report):
    out, res = report
    shown = {f.path for s in res.sections for f in s.figures}
    pngs = {p.name for p in out.glob("*.png")}
    assert pngs and pngs <= shown
    page = (out / "report.html").read_text()
    assert page.count("<img ") == len([f for f in shown if f.endswith(".png")])
    assert (out / "report.html").stat().st_size <= MAX_HTML_BYTES


def test_second_run_reuses_the_cache(report):
    out, _ = report
    again = reproduce(own_scenario(), out)
    assert all(again.cached.values())


def _need_browser():
    """Skip (or, with CI set, fail) unless Chromium and playwright are there."""
    missing = None
    if CHROMIUM is None:
        missing = "Chromium is not installed (Debian: apt-get install chromium; .ci/run installs it)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            missing = "the Python package playwright is missing (pip install 'pdav[test]')"
    if missing is None:
        return
    if os.environ.get("CI"):
        pytest.fail(f"{missing}; CI is set, so the browser test is required")
    pytest.skip(f"browser test skipped: {missing}")


def test_report_renders_in_chromium_offline(report):
    _need_browser()
    from playwright.sync_api import sync_playwright

    out, res = report
    page_url = (out / "report.html").resolve().as_uri()
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    requests, console_errors, page_errors = [], [], []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.on("request", lambda r: requests.append(r.url))
        page.on("console", lambda m: console_errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: page_errors.append(str(e)))
        page.goto(page_url, wait_until="load")
        page.wait_for_selector("html[data-pdav-ready='1']", timeout=60_000)
        images = page.evaluate("Array.from(document.images).map(i => [i.complete, i.naturalWidth])")
        plots = page.evaluate(
            "Array.from(document.querySelectorAll('.pdav-plotly')).map("
            "d => d.classList.contains('js-plotly-plot') && d.querySelector('.main-svg') !== null)"
        )
        shots = {
            "top": ARTIFACTS / "top.png",
            "table": ARTIFACTS / "table.png",
            "figure": ARTIFACTS / "figure.png",
            "interactive": ARTIFACTS / "interactive.png",
        }
        page.screenshot(path=str(shots["top"]), full_page=False)
        page.locator("table.parameters").screenshot(path=str(shots["table"]))
        page.locator("figure img").first.screenshot(path=str(shots["figure"]))
        page.locator(".pdav-plotly").first.screenshot(path=str(shots["interactive"]))
        browser.close()
    print(f"report screenshots in {ARTIFACTS}")
    assert not console_errors and not page_errors, (console_errors, page_errors)
    assert [u for u in requests if u != page_url] == [], requests
    n_png = sum(f.path.endswith(".png") for s in res.sections for f in s.figures)
    n_plotly = sum(f.path.endswith(".plotly.json") for s in res.sections for f in s.figures)
    assert len(images) == n_png and all(ok and w > 0 for ok, w in images)
    assert len(plots) == n_plotly and all(plots)
    for p in shots.values():
        assert p.stat().st_size > 5_000, p
