"""What a report is made of: sections with figures, comparison tables and findings.

Every study of ``pdav reproduce`` returns one :class:`Section`; sections are plain data
(JSON round-trip), so a cached section can be rebuilt without recomputing it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

__all__ = ["Figure", "Row", "Finding", "Section", "section_from_dict", "difference", "bound"]


@dataclass(frozen=True)
class Figure:
    """A figure file (relative to the report folder) beside the paper's caption."""

    path: str  # .png (embedded) or .plotly.json (rendered with the one inline plotly.js)
    paper: str  # which panel of the paper, and its caption
    caption: str  # what pdav shows


@dataclass(frozen=True)
class Row:
    """One line of a "paper | pdav | difference" table.

    ``paper`` empty: the paper gives nothing comparable for this scenario (a section whose
    rows all have it empty is shown as "quantity | pdav | note"). Quantities carry their
    unit in the text.
    """

    quantity: str
    paper: str
    pdav: str
    difference: str = ""
    note: str = ""


@dataclass(frozen=True)
class Finding:
    """A plain statement where pdav finds something other than the paper."""

    statement: str
    evidence: str
    command: str


@dataclass(frozen=True)
class Section:
    key: str  # the summary.json key (simulate, linearize, frequency, manifold)
    title: str  # follows the paper's section
    intro: str
    summary: dict[str, Any]  # the command's --json object
    rows: list[Row] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    findings: list[Finding] = field(default_factory=list)
    files: list[str] = field(default_factory=list)  # data files written (relative paths)
    banner: str = ""  # which paper comparisons do not apply to this scenario, and why

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def section_from_dict(d: dict[str, Any]) -> Section:
    return Section(
        key=d["key"],
        title=d["title"],
        intro=d["intro"],
        summary=d["summary"],
        rows=[Row(**r) for r in d["rows"]],
        figures=[Figure(**f) for f in d["figures"]],
        findings=[Finding(**f) for f in d["findings"]],
        files=list(d["files"]),
        banner=str(d.get("banner", "")),
    )


def difference(paper: float, pdav: float, unit: str = "") -> str:
    """``pdav - paper`` (in ``unit``) and the relative difference, as text."""
    d = pdav - paper
    rel = abs(d) / abs(paper) if paper else float("inf")
    u = f" {unit}" if unit else ""
    return f"{d:+.4g}{u} ({100 * rel:.3g} %)"


def bound(limit: float, value: float) -> str:
    """A bound compared as such: "meets the bound" (``value <= limit``) or "exceeds the bound"."""
    ratio = value / limit if limit else float("inf")
    return ("meets the bound" if value <= limit else "exceeds the bound") + f" ({ratio:.2g} of it)"
