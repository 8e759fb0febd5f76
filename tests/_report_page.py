"""The reproduction report's page, read as text and in a real browser: the helpers of the
report-page tests in ``test_vehicle_head.py`` (they read the head's report, which that file
builds once for all its tests; a report of its own cost the suite 45-80 CPU-s more).

The browser test needs Debian's Chromium (``apt-get install chromium``; ``.ci/run`` installs
it) and the Python package playwright (the ``test`` extra), which drives it without
downloading a browser of its own. Without Chromium it is skipped, with the reason in the
summary (``-rs``); where the environment sets ``CI``, a missing browser fails it instead.
Screenshots of the page land in ``tests/artifacts/report/`` (git-ignored), path printed.
"""

from __future__ import annotations

import html
import os
import re
import shutil
from pathlib import Path

import pytest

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
#: the issue's bound for a report page; its size does not grow with the manoeuvre
#: (interactive traces are decimated to a fixed number of points)
MAX_HTML_BYTES = 5_000_000


def page_text(out: Path) -> str:
    """The page's own text, whitespace collapsed: scripts, data blocks and the paper's
    captions (which describe the paper's figures, labelled "Paper:") removed, tags stripped."""
    page = (out / "report.html").read_text()
    page = re.sub(r"<span class='paper'>.*?</span>", " ", page, flags=re.S)
    page = re.sub(r"<script[^>]*>.*?</script>", " ", page, flags=re.S)
    page = re.sub(r"<style[^>]*>.*?</style>", " ", page, flags=re.S)
    return " ".join(html.unescape(re.sub(r"<[^>]+>", " ", page)).split())


def need_browser() -> None:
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


def check_in_chromium(out: Path) -> None:
    """Open ``out/report.html`` offline in Chromium: no request leaves the page, no console
    or page error, every PNG of the folder loaded, every interactive figure drawn; four
    screenshots kept in :data:`ARTIFACTS`."""
    need_browser()
    from playwright.sync_api import sync_playwright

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
    assert len(images) == len(list(out.glob("*.png"))) and all(ok and w > 0 for ok, w in images)
    assert len(plots) == len(list(out.glob("*.plotly.json"))) and all(plots)
    for p in shots.values():
        assert p.stat().st_size > 5_000, p
