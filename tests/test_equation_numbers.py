"""The table of equation numbers (pdav.equation_numbers, docs/equations.md) is complete and
agrees with the paper's LaTeX source."""

from __future__ import annotations

import re
import runpy
from pathlib import Path

import pytest

from pdav.equation_numbers import EQUATIONS, cite, number

ROOT = Path(__file__).resolve().parents[1]
PAPER = Path("/work/shared/paper/000_d584cf2d92902850.txt")
#: labels pdav spells differently from the paper: pdav label -> the paper's label
ALIASES = {"eq:iso": "iso", "eq:expm": "expm", "eq:solreexp_as_printed": "eq:solreexp"}


def _labels_in(paths) -> set[str]:
    found = set()
    for path in paths:
        found |= set(re.findall(r"eq:[A-Za-z0-9_]+", path.read_text()))
    return found


def test_every_label_the_code_cites_has_a_number():
    src = [p for p in (ROOT / "src" / "pdav").rglob("*.py") if p.name != "equation_numbers.py"]
    used = _labels_in(src)
    assert len(used) > 30  # the scan sees the citations
    assert not used - set(EQUATIONS), sorted(used - set(EQUATIONS))


def test_docs_table_matches_the_module():
    text = (ROOT / "docs" / "equations.md").read_text()
    rows = dict(re.findall(r"^\| `(eq:[A-Za-z0-9_]+)` \| \(([0-9]+[a-z]?)\) \|", text, flags=re.M))
    assert rows == {k: v[0] for k, v in EQUATIONS.items()}


def test_number_and_cite():
    assert number("eq:cld_1") == "(8a)" and cite("eq:dmet") == "eq:dmet (43)"
    assert cite("eq:nonesuch") == "eq:nonesuch"
    with pytest.raises(KeyError):
        number("eq:nonesuch")


@pytest.mark.skipif(not PAPER.is_file(), reason="the paper's LaTeX source is not on this machine")
def test_numbers_agree_with_the_latex_source():
    """Re-derive the numbers from the LaTeX (tools/equation_numbers.py), independently of
    the hand-written table, and compare every entry."""
    derive = runpy.run_path(str(ROOT / "tools" / "equation_numbers.py"))["number"]
    derived = dict(derive(PAPER.read_text()))
    for label, (num, _) in EQUATIONS.items():
        assert derived[ALIASES.get(label, label)] == num, label
    # spot checks by hand: the appendix continues the count; (7d) is the sliding variable
    assert derived["eq:deoe"] == "51" and derived["eq:S"] == "7d" and derived["eq:cle"] == "9"
