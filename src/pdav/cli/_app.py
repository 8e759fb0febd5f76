"""The Typer application and the helpers every command shares.

Commands live one module each in :mod:`pdav.cli` and register on :data:`app`. Errors a
user can fix are raised as :class:`pdav.PdavError` (or typer/click usage errors) and are
reported by :func:`pdav.cli.main` as one line on stderr with exit code 2.
"""

from __future__ import annotations

import functools
import inspect
import sys
import typing
from collections.abc import Callable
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

from pdav.io.scenario import ScenarioSource, read_scenario
from pdav.model.params import Scenario

ForceOption = typer.Option(
    False,
    "--force",
    help="Write into an existing non-empty --out folder that pdav did not create "
    "(its other files are kept); in a folder pdav wrote, its own files are replaced and "
    "the user's kept without it.",
)


def _with_force(fn: Callable[..., typing.Any], command: str) -> Callable[..., typing.Any]:
    """``fn`` with a ``--force`` option if it takes ``--out``: every command gets it from
    here, through one helper, instead of each command declaring and forwarding it. The
    command's name (``pdav simulate``) is what its output folder's marker records: another
    command does not replace that folder (:func:`pdav.io.output.claim_output`)."""
    sig = inspect.signature(fn, eval_str=True)
    if "out" not in sig.parameters or "force" in sig.parameters:
        return fn
    from pdav.io.output import overwrite_allowed, writing_command

    @functools.wraps(fn)
    def wrapper(*args: typing.Any, force: bool = False, **kwargs: typing.Any) -> typing.Any:
        with overwrite_allowed(force), writing_command(command):
            return fn(*args, **kwargs)

    force = inspect.Parameter("force", inspect.Parameter.KEYWORD_ONLY, default=ForceOption, annotation=bool)
    params = [p.replace(kind=inspect.Parameter.KEYWORD_ONLY) for p in sig.parameters.values()]
    wrapper.__signature__ = sig.replace(parameters=[*params, force])  # type: ignore[attr-defined]
    wrapper.__annotations__ = {**typing.get_type_hints(fn), "force": bool}
    return wrapper


_F = typing.TypeVar("_F", bound=Callable[..., typing.Any])


class _App(typer.Typer):
    """A Typer app whose commands taking ``--out`` also take ``--force``."""

    def command(self, *args: typing.Any, **kwargs: typing.Any) -> Callable[[_F], _F]:
        register = super().command(*args, **kwargs)
        group = "" if self.info.name in (None, "pdav") else f" {self.info.name}"

        def decorator(fn: _F) -> _F:
            name = args[0] if args else kwargs.get("name") or fn.__name__.replace("_", "-")
            register(_with_force(fn, f"pdav{group} {name}"))
            return fn

        return decorator


app = _App(
    name="pdav",
    help="Simulate, linearize and analyse the geometric PDAV controller.",
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion for bash, zsh, fish
    pretty_exceptions_enable=False,
)


def _print_version(value: bool) -> None:
    if value:
        from pdav._version import __version__

        typer.echo(f"pdav {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_print_version, is_eager=True, help="Print pdav's version and exit."
    ),
) -> None:
    """Simulate, linearize and analyse the geometric PDAV controller."""


ScenarioOption = typer.Option(
    None, "--scenario", help="Scenario TOML file (default: the embedded paper scenario)."
)
JsonOption = typer.Option(False, "--json", help="Print one JSON object on stdout.")


def get_scenario(path: Path | None) -> Scenario:
    """The scenario file (default: the paper's), with its hardware warnings raised loudly
    (a gyro range below the spin: :func:`pdav.model.implementation.implementation_warnings`);
    the CLI prints each as one line when the command ends."""
    return get_scenario_and_source(path)[0]


def get_scenario_and_source(path: Path | None) -> tuple[Scenario, ScenarioSource]:
    """:func:`get_scenario` and where the scenario's values came from, the file read once."""
    sc, source = read_scenario(path)
    warn_hardware(sc)
    missing = source.defaulted_physical()
    if missing:
        import warnings

        unit = {"mass": "kg", "arm": "m"}
        given = ", ".join(f"{k} = {getattr(sc.plant, k):g} {unit[k]}" for k in missing)
        warnings.warn(
            f"[plant] gives no {' or '.join(missing)}: the paper scenario's {given} "
            f"{'is' if len(missing) == 1 else 'are'} used, and the gravity torque depends on them",
            stacklevel=3,
        )
    return sc, source


def warn_hardware(sc: Scenario) -> None:
    """Raise the scenario's hardware warnings (one line each, printed when the command ends)."""
    import warnings

    from pdav.model.implementation import implementation_warnings

    for line in implementation_warnings(sc):
        warnings.warn(line, stacklevel=3)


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


def check_out(out: Path | None, *, estimate_bytes: int = 0) -> Path | None:
    """Claim ``--out`` before any work is done (:func:`pdav.io.output.claim_output`):
    refuse one that cannot become pdav's folder, lock it against a second run."""
    from pdav.io.output import claim_output

    if out is not None:  # the running command (writing_command, set by _App) is recorded
        claim_output(out, estimate_bytes=estimate_bytes)
    return out


def emit(text: str) -> None:
    """Print ``text`` on stdout; a failed write (``> /dev/full``, a closed pipe) becomes
    :class:`pdav.errors.OutputError` (one line, exit code 1)."""
    from pdav.errors import OutputError

    try:
        sys.stdout.write(text + "\n")
        sys.stdout.flush()
    except OSError as e:
        raise OutputError(f"cannot write to standard output: {e.strerror or e}") from None
