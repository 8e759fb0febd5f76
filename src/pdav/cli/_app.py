"""The Typer application and the helpers every command shares.

Commands live one module each in :mod:`pdav.cli` and register on :data:`app`. Errors a
user can fix are raised as :class:`pdav.PdavError` (or typer/click usage errors) and are
reported by :func:`pdav.cli.main` as one line on stderr with exit code 2.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from ..params import Scenario
from ..scenario import load_scenario

app = typer.Typer(
    name="pdav",
    help="Simulate, linearize and analyse the geometric PDAV controller.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """Simulate, linearize and analyse the geometric PDAV controller."""


ScenarioOption = typer.Option(
    None, "--scenario", help="Scenario TOML file (default: the embedded paper scenario)."
)
JsonOption = typer.Option(False, "--json", help="Print one JSON object on stdout.")


def get_scenario(path: Path | None) -> Scenario:
    return load_scenario(path)


def progress_bar(console: Console, unit: str | None = None, *, transient: bool = True) -> Progress:
    """A rich progress bar with elapsed time and ETA; ``unit`` labels float progress
    (``"s"`` for simulated seconds), ``None`` counts items as ``done/total``.

    A transient bar on a console that is not interactive (stderr redirected to a file or
    a pipe) would show nothing, yet rich ends it with an empty line; it is disabled there,
    so nothing at all is written.
    """
    counter = (
        MofNCompleteColumn()
        if unit is None
        else TextColumn(f"{{task.completed:.2f}}/{{task.total:.2f}} {unit}")
    )
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        counter,
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=transient,
        disable=transient and not console.is_interactive,
    )


def check_out(out: Path | None) -> Path | None:
    """Refuse an ``--out`` that cannot become a folder, before any work is done."""
    from ..io import check_output_folder

    if out is not None:
        check_output_folder(out)
    return out


def emit(text: str) -> None:
    typer.echo(text)
