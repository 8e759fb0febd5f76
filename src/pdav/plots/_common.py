"""What every pdav figure shares: the Agg backend, saving, and the caption that travels with it.

Every figure function gives its figure a one-sentence caption (what to see in it),
computed from the data drawn, so it speaks of the scenario at hand. The caption is kept
on the matplotlib figure (:func:`caption` reads it) and written into each PNG as its
standard ``Description`` text chunk, so whoever shows a PNG (the report) can read what
to see in it from the file itself: :func:`caption` of a path, or :func:`read_captions`
for every PNG of a folder.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display is assumed anywhere in pdav
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pdav.io.output import atomic_write_bytes  # noqa: E402

__all__ = ["set_caption", "caption", "read_captions", "save_png"]

_ATTR = "pdav_caption"
#: the PNG text chunk the caption is stored under (a standard PNG keyword)
PNG_KEY = "Description"


def set_caption(fig: Figure, text: str) -> Figure:
    """Attach the one-sentence caption ``text`` to ``fig``; returns ``fig``."""
    setattr(fig, _ATTR, " ".join(str(text).split()))
    return fig


def caption(obj: Figure | str | Path) -> str:
    """The caption of a figure, or of a PNG file pdav wrote (``""`` if it has none)."""
    if isinstance(obj, Figure):
        return str(getattr(obj, _ATTR, ""))
    from PIL import Image  # pillow is a dependency of matplotlib

    with Image.open(Path(obj)) as im:
        return str(getattr(im, "text", {}).get(PNG_KEY, ""))


def read_captions(folder: str | Path) -> dict[str, str]:
    """``file name -> caption`` for every PNG in ``folder`` (sorted by name)."""
    return {p.name: caption(p) for p in sorted(Path(folder).glob("*.png"))}


def save_png(fig: Figure, path: str | Path, *, dpi: int = 120, close: bool = True, **kwargs) -> Path:
    """Write ``fig`` as a PNG at ``path`` with its caption embedded; creates missing folders.

    The bytes are rendered in memory and written by :func:`pdav.io.output.atomic_write_bytes`
    (temporary name, then rename), so no half-written PNG is ever left behind.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    meta = {PNG_KEY: caption(fig)} if caption(fig) else {}
    fig.savefig(buf, format="png", dpi=dpi, metadata=meta, **kwargs)
    atomic_write_bytes(path, buf.getvalue())
    if close:
        plt.close(fig)
    return path
