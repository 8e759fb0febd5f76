"""The files of a Monte Carlo campaign: the worst samples as scenario files, and the
staged output folder of ``pdav montecarlo``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from pdav.analysis.robustness.campaign import (
    draw_sample,
)
from pdav.io.scenario import scenario_toml

if TYPE_CHECKING:
    from pdav.analysis.robustness.montecarlo import MonteCarloResult

__all__ = ["WORST_PREFIX", "worst_scenario_toml", "worst_file_name", "write_montecarlo"]

#: where :func:`write_montecarlo` puts the worst samples' scenario files (their names' start)
WORST_PREFIX = "worst/sample_"


def worst_scenario_toml(res: MonteCarloResult, j: int) -> str:
    """Sample at position ``j`` as a scenario file, with how to reproduce its metrics."""
    camp = res.campaign
    i = int(res.index[j])
    d = res._sample_dict(j)
    header = (
        f"sample {i} of the Monte Carlo campaign {camp.source} (seed {camp.settings.seed}, "
        f"digest {camp.digest()[:16]})\n"
        f"utilisation {d['utilisation']:.6g} ({'passed' if d['passed'] else 'FAILED'}); "
        f"max Psi% {d['metrics']['pointing_error_percent']:.6g} %, spin error "
        f"{d['metrics']['spin_error']:.6g} rad/s, peak torque {d['metrics']['torque']} N m\n"
        f"reproduce: pdav.analysis.robustness.montecarlo.evaluate_scenarios([load_scenario(this file)], "
        f"duration={camp.duration!r}, steps_per_sample={camp.steps_per_sample!r}, specification=...)"
    )
    return scenario_toml(draw_sample(camp, i).scenario, header)


def worst_file_name(index: int, prefix: str = WORST_PREFIX) -> str:
    """The scenario file of sample ``index`` among the worst (relative to the output folder)."""
    return f"{prefix}{index:05d}.toml"


def write_montecarlo(
    res: MonteCarloResult, folder: str | Path, worst_prefix: str = WORST_PREFIX
) -> list[str]:
    """Write ``montecarlo.nc`` and the worst samples' scenario files (``worst_prefix`` +
    the sample number + ``.toml``; by default in ``worst/``) into ``folder`` (a staging
    folder); returns the names written. The figures are
    :func:`pdav.plots.montecarlo.write_montecarlo_figures`."""
    from pdav.io.output import atomic_write_text, write_netcdf

    folder = Path(folder)
    names = ["montecarlo.nc"]
    write_netcdf(res.to_xarray(), folder / "montecarlo.nc")
    for j in res.worst_indices():
        name = worst_file_name(int(res.index[j]), worst_prefix)
        (folder / name).parent.mkdir(exist_ok=True)
        atomic_write_text(folder / name, worst_scenario_toml(res, int(j)))
        names.append(name)
    return names
