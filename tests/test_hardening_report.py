"""Attacks on `pdav reproduce`'s folder and cache (issue 11, items 1-3): each must fail.

The studies here are tiny stand-ins that write a PNG-named file and a plotly spec, so the
tests exercise the cache and the report renderer, not the physics.
"""

from __future__ import annotations

import base64
import hashlib
import importlib
import json
import os
import re
from html.parser import HTMLParser

import pytest

from pdav.errors import PdavError
from pdav.io.scenario import paper_scenario
from pdav.report import Figure, Row, Section, reproduce

rmod = importlib.import_module("pdav.report.build")
CALLS: list[str] = []


def fig_study(sc, out):
    CALLS.append("fig")
    (out / "a.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"x" * 64)
    spec = {"data": [{"type": "scatter", "x": [0, 1], "y": [2, 3], "name": "pdav"}], "layout": {}}
    (out / "a.plotly.json").write_text(json.dumps(spec))
    return Section(
        key="fig",
        title="fig",
        intro="a study with two figures",
        summary={"gamma": sc.gains.gamma},
        rows=[Row("gamma", "500", str(sc.gains.gamma))],
        figures=[Figure("a.png", "p", "c"), Figure("a.plotly.json", "p", "c")],
        files=["a.png", "a.plotly.json"],
    )


STUDIES = {"fig": fig_study}


@pytest.fixture(autouse=True)
def _reset(monkeypatch):
    CALLS.clear()
    # a fixed code digest: source files edited while the suite runs must not change keys
    monkeypatch.setattr(rmod, "code_digest", lambda: "fixed")


def entry_dir(out):
    (entry,) = (out / rmod.CACHE).iterdir()
    return entry


def rehash(entry):
    """What an attacker who edits an entry would do: make the manifest match again."""
    man = json.loads((entry / rmod.MANIFEST).read_text())
    for n in man["sha256"]:
        if (entry / n).is_file():
            man["sha256"][n] = hashlib.sha256((entry / n).read_bytes()).hexdigest()
    (entry / rmod.MANIFEST).write_text(json.dumps(man))


# -- item 1: never delete or write through a link -------------------------------------


def test_symlinked_cache_is_refused_and_the_target_untouched(tmp_path):
    out, victim = tmp_path / "rep", tmp_path / "victim"
    reproduce(paper_scenario(), out, STUDIES)
    (victim / "important").mkdir(parents=True)
    (victim / "important" / "thesis.tex").write_text("years of work")
    import shutil

    shutil.rmtree(out / rmod.CACHE)
    (out / rmod.CACHE).symlink_to(victim)
    with pytest.raises(PdavError, match="symbolic link"):
        reproduce(paper_scenario(), out, STUDIES)
    assert (victim / "important" / "thesis.tex").read_text() == "years of work"
    assert CALLS == ["fig"]  # refused before any work


def test_links_inside_a_replaced_folder_are_not_followed(tmp_path):
    out, victim = tmp_path / "rep", tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "sub" / "keep.txt").write_text("mine")
    reproduce(paper_scenario(), out, STUDIES)
    (out / "link").symlink_to(victim)  # the user's link: kept as a link, never followed
    (out / rmod.CACHE / "stale").symlink_to(victim)  # a stale "entry" that is a link
    reproduce(paper_scenario(), out, STUDIES)
    assert (victim / "sub" / "keep.txt").read_text() == "mine"
    assert (out / "link").is_symlink() and os.readlink(out / "link") == str(victim)
    assert sorted(p.name for p in victim.iterdir()) == ["sub"]


def test_output_folder_that_is_a_link_is_refused(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "rep").symlink_to(real)
    with pytest.raises(PdavError, match="symbolic link"):
        reproduce(paper_scenario(), tmp_path / "rep", STUDIES)
    assert list(real.iterdir()) == [] and CALLS == []


# -- item 2: names from a file stay inside the folder; no script injection --------------


def test_cached_names_outside_the_folder_are_rejected(tmp_path):
    out = tmp_path / "a" / "rep"
    reproduce(paper_scenario(), out, STUDIES)
    entry = entry_dir(out)
    (tmp_path / "X").write_text("attacker")  # the file the entry points at
    sec = json.loads((entry / "section.json").read_text())
    sec["written"].append("../../../X")
    (entry / "section.json").write_text(json.dumps(sec))
    man = json.loads((entry / rmod.MANIFEST).read_text())
    man["sha256"]["../../../X"] = hashlib.sha256(b"attacker").hexdigest()
    (entry / rmod.MANIFEST).write_text(json.dumps(man))
    with pytest.warns(UserWarning, match="fig: cache entry failed verification.*recomputing"):
        res = reproduce(paper_scenario(), out, STUDIES)
    assert res.cached == {"fig": False} and CALLS == ["fig", "fig"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["X", "a"]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["rep"]


def test_figure_path_in_a_cached_section_cannot_read_other_files(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, STUDIES)
    entry = entry_dir(out)
    secret = tmp_path / "secret.png"
    secret.write_bytes(b"SECRET-BYTES")
    sec = json.loads((entry / "section.json").read_text())
    sec["section"]["figures"][0]["path"] = str(secret)
    (entry / "section.json").write_text(json.dumps(sec))
    rehash(entry)
    with pytest.warns(UserWarning, match="not a plain file name"):
        reproduce(paper_scenario(), out, STUDIES)
    html = (out / "report.html").read_text()
    assert base64.b64encode(b"SECRET-BYTES").decode() not in html


class Scripts(HTMLParser):
    """Every <script> element: its attributes and text, as a browser tokenizes them."""

    def __init__(self):
        super().__init__()
        self.scripts, self._open = [], None
        self.csp = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "script":
            self._open = [a, ""]
        if tag == "meta" and a.get("http-equiv") == "Content-Security-Policy":
            self.csp = a["content"]

    def handle_data(self, data):
        if self._open is not None:
            self._open[1] += data

    def handle_endtag(self, tag):
        if tag == "script" and self._open is not None:
            self.scripts.append(tuple(self._open))
            self._open = None


PAYLOAD = "</script><script>document.title='pwned'</script><!--<script>"


def test_injected_script_in_a_cached_plotly_spec_does_not_run(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, STUDIES)
    entry = entry_dir(out)
    spec = json.loads((entry / "a.plotly.json").read_text())
    spec["data"][0]["name"] = PAYLOAD
    (entry / "a.plotly.json").write_text(json.dumps(spec))
    rehash(entry)  # a well-formed entry: the renderer itself must be safe
    res = reproduce(paper_scenario(), out, STUDIES)
    assert res.cached == {"fig": True}
    html = (out / "report.html").read_text()
    parsed = Scripts()
    parsed.feed(html)
    run = [text for attrs, text in parsed.scripts if attrs.get("type") is None]
    data = [text for attrs, text in parsed.scripts if attrs.get("type") == "application/json"]
    # the loader only, nothing the payload opened: plotly.js is a gzip data block
    # (type application/octet-stream) that the loader inflates and runs
    assert len(run) == 1
    assert "pwned" not in "".join(run)
    # the data block still carries the exact string (escaping loses nothing)
    assert json.loads(data[0])["data"][0]["name"] == PAYLOAD
    # the policy runs scripts by hash only; each executable script's hash is listed
    src = re.search(r"script-src ([^;]*)", parsed.csp).group(1)
    assert "'unsafe-inline'" not in src
    for text in run:
        digest = base64.b64encode(hashlib.sha256(text.encode()).digest()).decode()
        assert f"'sha256-{digest}'" in src


# -- item 3: corrupt or edited entries are recomputed ----------------------------------


@pytest.mark.parametrize(
    "damage",
    [
        lambda e: (e / "a.png").write_bytes((e / "a.png").read_bytes()[:10]),  # truncated
        lambda e: (e / "a.plotly.json").write_text('{"data": ['),  # truncated JSON
        lambda e: (e / "section.json").write_text(  # an edited number
            (e / "section.json").read_text().replace('"gamma": 500.0', '"gamma": 123.0')
        ),
        lambda e: (e / rmod.MANIFEST).unlink(),  # an entry of an older pdav
        lambda e: (e / rmod.MANIFEST).write_text("[1, 2"),
    ],
    ids=["truncated-png", "truncated-plotly", "edited-section", "no-manifest", "bad-manifest"],
)
def test_damaged_entries_are_recomputed_with_one_warning(tmp_path, damage):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, STUDIES)
    damage(entry_dir(out))
    with pytest.warns(UserWarning, match="failed verification") as rec:
        res = reproduce(paper_scenario(), out, STUDIES)
    assert len(rec) == 1 and res.cached == {"fig": False} and CALLS == ["fig", "fig"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["fig"]["gamma"] == 500.0
    assert (out / "a.png").stat().st_size == 72
    # and the recomputed entry verifies again
    again = reproduce(paper_scenario(), out, STUDIES)
    assert again.cached == {"fig": True} and CALLS == ["fig", "fig"]


def test_entry_file_replaced_by_a_link_is_not_served(tmp_path):
    out = tmp_path / "rep"
    reproduce(paper_scenario(), out, STUDIES)
    entry = entry_dir(out)
    (tmp_path / "other.png").write_bytes((entry / "a.png").read_bytes())  # same bytes
    os.unlink(entry / "a.png")
    (entry / "a.png").symlink_to(tmp_path / "other.png")
    with pytest.warns(UserWarning, match="not a regular file"):
        assert reproduce(paper_scenario(), out, STUDIES).cached == {"fig": False}
