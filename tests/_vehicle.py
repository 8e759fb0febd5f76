"""Far-from-paper vehicles through every command and the report (issue 25): the helper the
two test files share (one per vehicle, so that the suite's workers run them side by side).

Each command runs in this process, one after the other, so a vehicle's compiled kernels and
Jacobians are built once for all of its commands; its stdout and stderr are captured."""

from __future__ import annotations

import html
import json
import os
import re
from pathlib import Path

from _cli import run_pdav

#: what no text or JSON pdav writes may hold: a number that does not exist, printed
MISSING = re.compile(r"\b(nan|NaN|None|inf|Infinity)\b")
COMMANDS = (
    ("simulate", "--json"),
    ("linearize", "--json"),
    ("frequency", "--json"),
    ("sampling", "--json"),
    ("margins", "--json"),
    ("montecarlo", "--samples", "4", "--json"),
)


def pdav(*args: str) -> tuple[int, str, str]:
    """``pdav ARGS`` in this process: ``(exit code, stdout, stderr)``."""
    r = run_pdav(*args)
    return r.returncode, r.stdout, r.stderr


def report_text(folder: Path) -> str:
    """The report's words (scripts, styles and tags dropped)."""
    t = (folder / "report.html").read_text()
    t = re.sub(r"<(script|style).*?</\1>", "", t, flags=re.S)
    return html.unescape(re.sub(r"<[^>]+>", " ", t))


def run_vehicle(toml: str, folder: Path) -> dict:
    """Every command and the report on the vehicle ``toml``: ``{"json": {command: text},
    "stderr": {command: text}, "report": folder, "rerun": (code, stderr)}``. The report is
    written twice, with a file of the user's put into its folder between the runs."""
    f = folder / "vehicle.toml"
    f.write_text(toml)
    res: dict = {"json": {}, "stderr": {}}
    old = os.environ.get("PDAV_REPORT_WORKERS")
    os.environ["PDAV_REPORT_WORKERS"] = "1"  # this process: its compiled code serves the commands too
    try:
        rep = folder / "report"
        code, _, err = pdav("reproduce", "--scenario", str(f), "--out", str(rep))
        assert code == 0, err
        res["stderr"]["reproduce"] = err
        (rep / "my_notes.txt").write_text("the user's")
        res["rerun"] = pdav("reproduce", "--scenario", str(f), "--out", str(rep))[::2]
        for cmd in COMMANDS:
            code, out, err = pdav(cmd[0], "--scenario", str(f), *cmd[1:])
            assert code == 0, f"{cmd}: {err}"
            json.loads(out)
            res["json"][cmd[0]], res["stderr"][cmd[0]] = out, err
    finally:
        if old is None:
            os.environ.pop("PDAV_REPORT_WORKERS", None)
        else:
            os.environ["PDAV_REPORT_WORKERS"] = old
    res["report"] = rep
    return res


def check_vehicle(res: dict) -> None:
    """What every vehicle's run must show: numbers that exist, in the report and in every
    JSON; figures drawn; the user's file kept by the rerun."""
    rep: Path = res["report"]
    text = report_text(rep)
    bad = [text[max(0, m.start() - 80) : m.end() + 20] for m in MISSING.finditer(text)]
    assert not bad, bad
    for name, out in res["json"].items():
        found = [m.group(0) for m in re.finditer(r"\b(NaN|Infinity)\b", out)]
        assert not found, (name, found)
    for name in ("reproduce", *res["json"]):
        assert "Traceback" not in res["stderr"][name] and "internal error" not in res["stderr"][name]
    pngs = sorted(rep.glob("*.png"))
    from pdav.plots import caption

    assert len(pngs) >= 15 and all(caption(p) for p in pngs)  # every figure says what it shows
    code, err = res["rerun"]
    assert code == 0, err
    assert (rep / "my_notes.txt").read_text() == "the user's"
