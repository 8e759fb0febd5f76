"""Calling one study of the report, in this process or in a worker's."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path

from pdav.model.params import Scenario
from pdav.report.model import Section

__all__ = ["Study", "run_study"]

#: a study of the report: ``study(sc, out)`` writes into ``out`` and returns its section; one
#: that also takes a ``progress`` keyword is handed ``progress(done, total)`` (:func:`run_study`)
Study = Callable[[Scenario, Path], Section]


def run_study(
    study: Callable[..., Section],
    name: str,
    sc: Scenario,
    stage: Path,
    on_step: Callable[[str, int, int], None] | None,
) -> Section:
    """Call ``study(sc, stage)``, handing it a sub-step callback if it takes one."""
    try:
        takes = "progress" in inspect.signature(study).parameters
    except (TypeError, ValueError):
        takes = False
    if takes and on_step is not None:
        return study(sc, stage, progress=lambda done, total: on_step(name, done, total))
    return study(sc, stage)
