"""The one convention of pdav's result objects: a frozen dataclass with ``to_dict()``.

:class:`Result` gives a frozen dataclass the JSON-ready ``to_dict()`` of its fields: arrays
become nested lists, complex numbers ``[re, im]`` pairs (as in every pdav JSON output),
NumPy scalars Python numbers, nested results and parameter sets dicts. A result that holds
series adds its own ``to_xarray()`` (units in the variables' attributes). NamedTuples stay
for what is internal: the pytrees of arrays that JAX traces.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["Result", "jsonable"]


def jsonable(value: Any) -> Any:
    """``value`` as JSON-ready Python data (see the module docstring)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        if hasattr(value, "to_dict"):
            return value.to_dict()
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, complex | np.complexfloating):
        return [float(value.real), float(value.imag)]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [jsonable(v) for v in value]
    if hasattr(value, "__array__") and not isinstance(value, str | bytes):
        a = np.asarray(value)
        if np.iscomplexobj(a):
            return np.stack([a.real, a.imag], axis=-1).tolist()
        return a.tolist()
    return value


class Result:
    """Mixin of pdav's frozen result dataclasses: ``to_dict()`` of every field."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: every field, arrays as nested lists, complex numbers ``[re, im]``."""
        assert dataclasses.is_dataclass(self)
        return {f.name: jsonable(getattr(self, f.name)) for f in dataclasses.fields(self)}
