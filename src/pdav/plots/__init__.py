"""Figures: matplotlib PNGs (and plotly HTML where interaction helps).

Every figure carries a one-sentence caption saying what to see in it, computed from the data
drawn: :func:`caption` reads it from a matplotlib figure or from a PNG pdav wrote (the PNG's
``Description`` text chunk), :func:`read_captions` from every PNG of a folder. Functions that
write files create the folders they write to.

- :mod:`pdav.plots.tracking`: Fig. 2 (:func:`fig2` gives ``name -> Figure``, :func:`fig2_panels`
  writes the PNGs)
- :mod:`pdav.plots.spectra`: spectra near the nutation band
- :mod:`pdav.plots.stability`: the stability sweep
- :mod:`pdav.plots.sphere`, :mod:`pdav.plots.manifold`: flows on S^2 and eq:dmet distances (Figs. 3-5)
- :mod:`pdav.plots.actuator`: the actuator-demand chart
- :mod:`pdav.plots.basin`: convergence maps

The names below are loaded on first use (PEP 562), so ``import pdav.plots.sphere`` does not
pull in the simulation stack.
"""

from __future__ import annotations

import importlib

__all__ = ["fig2", "fig2_panels", "caption", "read_captions", "save_png", "set_caption"]

_LAZY = {
    "fig2": "pdav.plots.tracking",
    "fig2_panels": "pdav.plots.tracking",
    "caption": "pdav.plots._common",
    "read_captions": "pdav.plots._common",
    "save_png": "pdav.plots._common",
    "set_caption": "pdav.plots._common",
}


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'pdav.plots' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
