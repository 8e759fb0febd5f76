"""The one output pipeline of every command: files into a staged ``--out``, then JSON or text.

A command parses its options, calls one analysis function (which returns a result object
with ``to_dict()``), and hands the result to :func:`publish`, which

1. writes the command's files (``write(stage)``) into a staging folder of ``--out``
   (:func:`pdav.io.output.staged_output`: nothing reaches ``--out`` unless all succeeded),
   with the JSON summary beside them when the command names one (``json_file``);
2. says on stderr what it wrote;
3. prints the result: ``--json`` gives ``to_dict()`` (plus ``files`` where the command lists
   them) as one JSON object on stdout, otherwise ``render(console)`` prints tables.

Tables are made by :func:`table`, which keeps them within 80 columns (cells wrap instead
of being cut to "equili...").
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from rich.console import JustifyMethod

__all__ = ["publish", "table", "stdout_console", "WIDTH"]

#: the width every table must fit (a terminal's default)
WIDTH = 80


def stdout_console():
    """The console tables are printed on: stdout, at most :data:`WIDTH` columns wide."""
    from rich.console import Console

    con = Console()
    if con.width > WIDTH or not con.is_terminal:
        con = Console(width=WIDTH)
    return con


def table(
    title: str | None, columns: Sequence[str | tuple[str, JustifyMethod]], rows: Sequence[Sequence[Any]], **kw
):
    """A rich table that wraps its cells to fit :data:`WIDTH` columns.

    ``columns``: header texts, or ``(header, justify)`` pairs. Cells are never cut short
    (``overflow="fold"``), so a long word wraps instead of ending in an ellipsis.
    """
    from rich.table import Table

    t = Table(title=title, **kw)
    for c in columns:
        justify: JustifyMethod
        name, justify = (c, "left") if isinstance(c, str) else c
        t.add_column(name, justify=justify, overflow="fold")
    for r in rows:
        t.add_row(*(str(x) for x in r))
    return t


def publish(
    result: Any,
    out: Path | None = None,
    *,
    write: Callable[[Path], Sequence[str]] | None = None,
    json_file: str | None = None,
    files: Literal["names", "paths"] | None = None,
    json_: bool = False,
    render: Callable[[Any], None] | None = None,
    keep: Sequence[str] = (),
) -> dict[str, Any]:
    """Write, announce and print ``result`` (see the module docstring); returns the dict printed.

    ``write(stage)`` writes the command's files into ``stage`` and returns their names
    (relative to ``out``), in the order they should be listed; ``json_file`` also writes the
    summary there (after ``write``, so it can list the files); ``files`` adds the key
    ``files`` to the summary, as names or as paths under ``out``; ``keep``: entries of ``out``
    that survive its replacement (:func:`pdav.io.output.staged_output`).
    """
    from rich.console import Console

    from pdav.io.output import atomic_write_text, display_path, dumps_json, staged_output

    d = result.to_dict() if hasattr(result, "to_dict") else dict(result)
    if out is not None and (write is not None or json_file is not None):
        with staged_output(out, keep=keep) as stage:
            names = list(write(stage)) if write is not None else []
            if json_file is not None and json_file not in names:
                names.append(json_file)
            if files == "names":
                d["files"] = sorted(names)
            elif files == "paths":
                d["files"] = [str(Path(out) / n) for n in names]
            if json_file is not None:
                atomic_write_text(stage / json_file, dumps_json(d) + "\n")
        shown = ", ".join(names) if len(names) <= 6 else f"{len(names)} files"
        Console(stderr=True).print(f"wrote {shown} to {display_path(out)}", soft_wrap=True, markup=False)
    if json_:
        from pdav.cli._app import emit

        emit(dumps_json(d))
    elif render is not None:
        render(stdout_console())
    return d
