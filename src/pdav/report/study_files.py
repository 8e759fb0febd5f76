"""What every study of the report shares about its files: the scenario file the "Shown by"
commands read, and a figure's caption as its PNG carries it."""

from __future__ import annotations

from pathlib import Path

from pdav.report.model import Figure

__all__ = ["SCENARIO_FILE", "png_caption", "captioned"]

#: written beside the report; every "Shown by" command reads it (``--scenario scenario.toml``)
SCENARIO_FILE = "scenario.toml"


def png_caption(path: Path) -> str:
    """The caption a pdav PNG carries in its metadata ("" if none, or not a PNG PIL reads)."""
    from pdav.plots._common import caption

    try:
        return caption(path) or ""
    except (OSError, SyntaxError, ValueError, AttributeError):
        return ""


def captioned(out: Path, name: str, paper: str, fallback: str) -> Figure:
    """A figure whose pdav caption is the one its PNG carries (what to see in it)."""
    text = png_caption(out / name) if name.endswith(".png") and (out / name).is_file() else ""
    return Figure(name, paper, text or fallback)
