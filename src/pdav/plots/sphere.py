"""Trajectories of the pointing axis on S^2, coloured by the spin (the paper's Figs. 3-5).

PNG (matplotlib): each panel is an orthographic view of the unit sphere drawn in 2-D, so
occlusion is exact rather than left to mplot3d's painter's algorithm (which draws lines
behind the sphere on top of it). For a view direction ``v`` (from the centre towards the
viewer) a point ``p`` of the sphere faces the viewer when ``p . v >= 0``; path segments
and grid lines on the far side are drawn faded and dashed, the near side solid. The colour
is ``omega . e3`` (rad/s) on a diverging scale centred at 0, so a change of sign of the
spin is a change of hue.

HTML (plotly): the sphere is an opaque surface, so the browser's depth buffer hides what
is behind it while the reader rotates the view; the plotly library is embedded in the
file (it works offline).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import path as mpath  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import Normalize, TwoSlopeNorm  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pdav.io.output import atomic_write_text  # noqa: E402
from pdav.plots._common import save_png, set_caption  # noqa: E402

__all__ = [
    "view_basis",
    "project",
    "sphere_panels",
    "sphere_png",
    "sphere_figure",
    "sphere_html",
    "distance_figure",
    "distance_png",
    "spin_norm",
    "DMET_UNITS",
]

#: (elevation, azimuth) in degrees of the two sides the paper shows.
FRONT = (25.0, -60.0)
BACK = (-25.0, 120.0)
CMAP = "coolwarm"


def view_basis(elev: float, azim: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(right, up, v)``: screen axes and the unit view direction for angles in degrees."""
    el, az = np.deg2rad(elev), np.deg2rad(azim)
    v = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    z = np.array([0.0, 0.0, 1.0])
    right = np.cross(z, v)
    if np.linalg.norm(right) < 1e-9:
        right = np.array([0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    return right, np.cross(v, right), v


def project(p: np.ndarray, elev: float, azim: float) -> tuple[np.ndarray, np.ndarray]:
    """Screen coordinates (..., 2) and depth (...) of points ``p`` (..., 3)."""
    right, up, v = view_basis(elev, azim)
    return np.stack([p @ right, p @ up], axis=-1), p @ v


def spin_norm(spin: np.ndarray) -> Normalize:
    """Colour scale for ``omega . e3``: centred at 0 when the values change sign."""
    lo, hi = float(np.nanmin(spin)), float(np.nanmax(spin))
    if lo < 0.0 < hi:
        return TwoSlopeNorm(vcenter=0.0, vmin=lo, vmax=hi)
    if lo == hi:
        lo, hi = lo - 1.0, hi + 1.0
    return Normalize(lo, hi)


def _segments(xy: np.ndarray) -> np.ndarray:
    return np.stack([xy[:-1], xy[1:]], axis=1)


def _draw_sphere(ax, elev: float, azim: float) -> None:
    """Disk, outline and a 30-degree graticule; the hidden half of the graticule omitted."""
    a = np.linspace(0.0, 2.0 * np.pi, 361)
    ax.fill(np.cos(a), np.sin(a), color="0.96", zorder=0)
    ax.plot(np.cos(a), np.sin(a), color="0.35", lw=0.8, zorder=1)
    lines = []
    for lat in np.deg2rad([-60, -30, 0, 30, 60]):
        c = np.cos(lat)
        lines.append(np.stack([c * np.cos(a), c * np.sin(a), np.full_like(a, np.sin(lat))], -1))
    b = np.linspace(-np.pi / 2, np.pi / 2, 181)
    for lon in np.deg2rad(np.arange(0, 180, 30)):
        for s in (1.0, -1.0):
            lines.append(np.stack([s * np.cos(b) * np.cos(lon), s * np.cos(b) * np.sin(lon), np.sin(b)], -1))
    segs = []
    for pts in lines:
        xy, depth = project(pts, elev, azim)
        segs.append(_segments(xy)[(depth[:-1] >= 0.0) & (depth[1:] >= 0.0)])
    # one collection, the lines in the order they were drawn one collection each
    ax.add_collection(
        _segment_collection(np.concatenate(segs), colors="0.8", linewidths=0.4, zorder=1), autolim=False
    )


def _segment_collection(seg: np.ndarray, **kwargs) -> LineCollection:
    """A :class:`LineCollection` of the segments ``seg`` (M, 2, 2), built without
    :class:`~matplotlib.path.Path`'s per-segment checks.

    The sphere figures draw tens of thousands of two-point segments (one per drawn sample,
    so that each has its own colour; 4e5 before :func:`_kept` merged what no pixel shows);
    the checked constructor costs about 8 us a segment, a third of the manifold figures'
    time then. The paths made here equal the checked constructor's (same
    vertices, no codes, the same simplification settings, copied from one checked path),
    so the picture is the same. Both the constructor and ``_paths`` are matplotlib's
    internals (stable since 2.x); where the constructor is missing, the checked one is used.
    """
    lc = LineCollection([], **kwargs)
    if len(seg) == 0:
        return lc
    seg = np.ascontiguousarray(seg, dtype=float)
    first = mpath.Path(seg[0])
    fast = getattr(mpath.Path, "_fast_from_codes_and_verts", None)
    if fast is None:
        lc.set_segments(seg)  # type: ignore[arg-type]  # the stub wants a Sequence; an (M, 2, 2) array is one
    else:
        # LineCollection.set_paths is set_segments, which would check each path again
        # (_paths is matplotlib's private attribute, not in its stubs: see the docstring)
        lc._paths = [first, *(fast(v, None, first) for v in seg[1:])]  # type: ignore[attr-defined]
        lc.stale = True
    return lc


#: Samples closer together than this fraction of a panel's half-width (along the projected
#: path) are merged into one segment: 1/1000 of the half-width is a quarter of a pixel of
#: :func:`sphere_png`'s panels at 120 dpi, so the picture does not change, and the sphere
#: figures draw a few thousand segments a path instead of one per sample (the manifold
#: study's figures took 11 of its 16 s drawing ~4e5 segments).
MERGE_BELOW = 1e-3


def _kept(xy: np.ndarray, depth: np.ndarray, eps: float) -> np.ndarray:
    """Indices of the samples of one projected path to draw: the first and last, one each
    time the path's projected arc length passes a multiple of ``eps``, and both samples on
    either side of a change of side (so the near/far split is where it was). Every sample
    where the path is not finite is kept (such a path is drawn as it is)."""
    n = len(depth)
    if n <= 2 or not (np.isfinite(xy).all() and np.isfinite(depth).all()):
        return np.arange(n)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    cell = np.floor(arc / eps)
    keep = np.zeros(n, dtype=bool)
    keep[[0, -1]] = True
    keep[1:] |= cell[1:] != cell[:-1]
    flip = (depth[1:] >= 0.0) != (depth[:-1] >= 0.0)
    keep[:-1] |= flip
    keep[1:] |= flip
    return np.flatnonzero(keep)


def _draw_paths(
    ax, q: np.ndarray, spin: np.ndarray, elev: float, azim: float, norm, cmap, half_width: float = 1.08
) -> None:
    """Paths ``q`` (N, n, 3) coloured by ``spin`` (N, n); far-side parts faded and dashed.

    One collection for the far-side parts of every path and one for the near-side parts,
    each path's segments in order after the previous path's (the order separate
    collections per path were drawn in: far sides below near sides by zorder, then by path).
    ``half_width``: of the panel's view, in projected units (sets :data:`MERGE_BELOW`'s scale).
    """
    cm = plt.get_cmap(cmap)
    back, back_c, near, near_c, starts = [], [], [], [], []
    for k in range(q.shape[0]):
        xy, depth = project(q[k], elev, azim)
        idx = _kept(xy, depth, MERGE_BELOW * half_width)
        xy, depth, sp = xy[idx], depth[idx], spin[k, idx]
        seg = _segments(xy)
        colour = cm(norm(0.5 * (sp[:-1] + sp[1:])))
        front = (depth[:-1] >= 0.0) & (depth[1:] >= 0.0)
        back.append(seg[~front])
        back_c.append(colour[~front])
        near.append(seg[front])
        near_c.append(colour[front])
        starts.append(project(q[k, 0], elev, azim))
    if not starts:
        return
    # autolim=False: every panel sets its limits itself, so the data extents (a pass over
    # every segment) are not needed
    ax.add_collection(
        _segment_collection(
            np.concatenate(back),
            colors=np.concatenate(back_c),
            linewidths=0.8,
            alpha=0.3,
            linestyles=(0, (2, 2)),
            zorder=2,
        ),
        autolim=False,
    )
    ax.add_collection(
        _segment_collection(np.concatenate(near), colors=np.concatenate(near_c), linewidths=1.4, zorder=3),
        autolim=False,
    )
    for xy0, d0 in starts:
        ax.plot(*xy0, "o", ms=3, color="k", alpha=1.0 if d0 >= 0 else 0.3, zorder=4)


def _marks(ax, elev: float, azim: float) -> None:
    for p, m, lab in ((np.array([0, 0, 1.0]), "*", "q_d"), (np.array([0, 0, -1.0]), "X", "-q_d")):
        xy, d = project(p, elev, azim)
        ax.plot(*xy, m, ms=8, color="k", alpha=1.0 if d >= 0 else 0.3, zorder=5)
        ax.annotate(
            lab, xy, xytext=(4, 4), textcoords="offset points", fontsize=7, alpha=1.0 if d >= 0 else 0.4
        )


def _auto_caption(t: np.ndarray, spin: np.ndarray) -> str:
    return (
        f"{spin.shape[0]} paths of the pointing axis over |t| <= {t[-1]:.4g} s, coloured by the spin "
        f"omega . e3 from {np.nanmin(spin):.4g} to {np.nanmax(spin):.4g} rad/s; far-side parts are faded."
    )


def sphere_panels(
    t: np.ndarray,
    q: np.ndarray,
    spin: np.ndarray,
    snapshots: Sequence[float] = (),
    *,
    views: Sequence[tuple[float, float]] = (FRONT, BACK),
    title: str = "",
    detail: tuple[Sequence[float], float] | None = None,
    caption: str = "",
) -> Figure:
    """The figure of :func:`sphere_png` (same arguments), with its caption attached."""
    t = np.abs(np.asarray(t, dtype=float))
    q = np.asarray(q, dtype=float)
    spin = np.asarray(spin, dtype=float)
    views = [(el, az) for el, az in views]
    n_end = len(t)
    # (end time, (elev, azim), half-width of a detail panel or None for the whole sphere)
    snaps: list[tuple[float, tuple[float, float], float | None]]
    snaps = [(float(s), views[0], None) for s in snapshots]
    ends = [_n_upto(t, float(s)) for s in snapshots]
    # the whole horizon from each view, unless a snapshot already shows it from that view
    full = [(float(t[-1]), v, None) for v in views if not (v == views[0] and n_end in ends)]
    panels = snaps + full
    if detail is not None:
        centre = np.asarray(detail[0], dtype=float)
        centre = centre / np.linalg.norm(centre)
        el = float(np.degrees(np.arcsin(np.clip(centre[2], -1.0, 1.0))))
        az = float(np.degrees(np.arctan2(centre[1], centre[0])))
        panels.append((float(t[-1]), (el, az), float(detail[1])))
    ncol = 2
    nrow = int(np.ceil(len(panels) / ncol))
    fig = Figure(figsize=(4.2 * ncol + 1.0, 4.2 * nrow))
    axes = np.atleast_2d(fig.subplots(nrow, ncol, squeeze=False))
    norm = spin_norm(spin)
    for ax, (ts, (el, az), half) in zip(axes.flat, panels, strict=False):
        n = _n_upto(t, ts)
        _draw_sphere(ax, el, az)
        _draw_paths(ax, q[:, :n], spin[:, :n], el, az, norm, CMAP, 1.08 if half is None else half)
        _marks(ax, el, az)
        if half is None:
            ax.set_title(f"t = {t[n - 1]:.4f} s (elev {el:g}, azim {az:g} deg)", fontsize=9)
            lim = 1.08
        else:
            assert detail is not None  # only the detail panel has a half-width
            ax.set_title(
                f"detail near {_vec(detail[0])}: +-{half:g}\n(seen from there), t = {t[n - 1]:.4f} s",
                fontsize=9,
            )
            lim = half
            for side in ax.spines.values():
                side.set_visible(True)
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_aspect("equal")
        if half is None:
            ax.axis("off")
        else:
            ax.set_xticks([])
            ax.set_yticks([])
    for ax in list(axes.flat)[len(panels) :]:
        ax.remove()
    sm = ScalarMappable(norm=norm, cmap=CMAP)
    fig.colorbar(sm, ax=list(axes.flat[: len(panels)]), shrink=0.8, label=r"$\omega \cdot e_3$ (rad/s)")
    if title:
        fig.suptitle(title, fontsize=10)
    return set_caption(fig, caption or _auto_caption(t, spin))


def _n_upto(t: np.ndarray, ts: float) -> int:
    """Samples with ``|t| <= ts`` (at least two)."""
    return max(2, int(np.searchsorted(t, ts + 1e-12, side="right")))


def _vec(p: Sequence[float]) -> str:
    return "(" + ", ".join(f"{float(x):g}" for x in p) + ")"


def sphere_png(
    path: str | Path,
    t: np.ndarray,
    q: np.ndarray,
    spin: np.ndarray,
    snapshots: Sequence[float] = (),
    *,
    views: Sequence[tuple[float, float]] = (FRONT, BACK),
    title: str = "",
    detail: tuple[Sequence[float], float] | None = None,
    caption: str = "",
) -> Path:
    """Write a PNG (folders created, caption embedded): one panel per snapshot time (first of
    ``views``, the paths up to ``|t| <=`` that time), then the whole horizon from each of
    ``views`` ((elevation, azimuth) in degrees; the defaults are two opposite sides) except a
    view a snapshot already shows whole, then optionally a ``detail``: ``(point, half_width)``,
    the whole horizon looked at straight along the unit vector ``point`` and zoomed to
    ``+- half_width`` (units of the sphere's radius) around it.

    ``t`` (n,) s (sign ignored: backward flows have negative times), ``q`` (N, n, 3) unit
    pointing axes, ``spin`` (N, n) ``omega . e3`` in rad/s. ``caption``: the one-sentence
    caption (a generic one from the data when empty).
    """
    fig = sphere_panels(t, q, spin, snapshots, views=views, title=title, detail=detail, caption=caption)
    return save_png(fig, path, dpi=130)


def sphere_figure(q: np.ndarray, spin: np.ndarray, *, title: str = ""):
    """An interactive plotly 3-D figure of the paths on an opaque sphere, coloured by spin."""
    import plotly.graph_objects as go

    q = np.asarray(q, dtype=float)
    spin = np.asarray(spin, dtype=float)
    lo, hi = float(np.nanmin(spin)), float(np.nanmax(spin))
    u, v = np.mgrid[0 : 2 * np.pi : 73j, 0 : np.pi : 37j]
    r = 0.985  # just inside the paths, which lie on the unit sphere
    data = [
        go.Surface(
            x=r * np.cos(u) * np.sin(v),
            y=r * np.sin(u) * np.sin(v),
            z=r * np.cos(v),
            colorscale=[[0, "rgb(235,235,235)"], [1, "rgb(235,235,235)"]],
            showscale=False,
            opacity=1.0,
            hoverinfo="skip",
            name="S^2",
        )
    ]
    cmid = 0.0 if lo < 0.0 < hi else None
    for k in range(q.shape[0]):
        data.append(
            go.Scatter3d(
                x=q[k, :, 0],
                y=q[k, :, 1],
                z=q[k, :, 2],
                mode="lines",
                name=f"point {k}",
                line=dict(
                    color=spin[k],
                    colorscale="RdBu_r",
                    cmin=lo,
                    cmax=hi,
                    cmid=cmid,
                    width=4,
                    showscale=k == 0,
                    colorbar=dict(title="ω·e3 (rad/s)"),
                ),
                hovertemplate="spin %{line.color:.1f} rad/s<extra>point " + str(k) + "</extra>",
            )
        )
    for p, name in (((0, 0, 1), "q_d"), ((0, 0, -1), "-q_d")):
        data.append(
            go.Scatter3d(
                x=[p[0]],
                y=[p[1]],
                z=[p[2]],
                mode="markers+text",
                text=[name],
                marker=dict(size=4, color="black"),
                name=name,
            )
        )
    fig = go.Figure(data=data)
    fig.update_layout(
        title=title,
        scene=dict(aspectmode="cube", xaxis_title="E1", yaxis_title="E2", zaxis_title="E3"),
        showlegend=False,
    )
    return fig


def sphere_html(path: str | Path, q: np.ndarray, spin: np.ndarray, *, title: str = "") -> Path:
    """Write a self-contained interactive 3-D HTML of the paths (plotly, library embedded)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    html = sphere_figure(q, spin, title=title).to_html(include_plotlyjs=True, full_html=True)
    atomic_write_text(path, html)
    return path


#: what eq:dmet adds up, for axis labels: Psi is dimensionless, the rate difference is in rad/s
DMET_UNITS = "Psi (dimensionless) + |omega - omega_e| (rad/s), eq:dmet"


def distance_figure(
    t: np.ndarray,
    d: np.ndarray,
    *,
    label: str,
    threshold: float | None = None,
    title: str = "",
    values: np.ndarray | None = None,
    values_label: str = "point index",
    caption: str = "",
) -> Figure:
    """The figure of :func:`distance_png` (same arguments), with its caption attached."""
    fig = Figure(figsize=(7.5, 4.0))
    ax = fig.subplots()
    t = np.asarray(t, dtype=float)
    d = np.asarray(d, dtype=float)
    n = d.shape[0]
    vals = np.arange(n, dtype=float) if values is None else np.asarray(values, dtype=float)
    if values is None:
        norm, cmap = Normalize(-0.5, n - 0.5), plt.get_cmap("viridis", max(n, 1))
    else:  # a sampling angle: a cyclic map, so 0 and 2 pi look alike
        norm, cmap = Normalize(0.0, 2.0 * np.pi), plt.get_cmap("hsv")
    for k in range(n):
        ax.semilogy(t, np.maximum(d[k], 1e-300), lw=1.0, alpha=0.85, color=cmap(norm(vals[k])))
    if threshold is not None:
        ax.axhline(threshold, color="k", ls="--", lw=0.8, label=f"d = {threshold:g} (leaving)")
        ax.legend(fontsize=8, loc="lower right")
    if n > 1:
        # traces drawn on top of each other hide the rest: say so where that happens
        with np.errstate(divide="ignore", invalid="ignore"):
            spread = np.nanmax(np.nanmax(d, axis=0) / np.nanmin(d, axis=0) - 1.0)
        if np.isfinite(spread) and spread < 0.05:
            ax.text(0.99, 0.97, f"the {n} traces coincide (largest relative spread {spread:.1g})",
                    transform=ax.transAxes, ha="right", va="top", fontsize=8,
                    bbox={"fc": "white", "ec": "0.7", "alpha": 0.9})  # fmt: skip
    cb = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=ax, pad=0.02)
    cb.set_label(f"trace: {values_label}", fontsize=8)
    if values is None and n <= 12:
        cb.set_ticks(np.arange(n))  # type: ignore[arg-type]  # the stub wants a Sequence; any array is taken
    ax.set_xlabel("|t| (s)" if np.any(t < 0) else "t (s)")
    ax.set_ylabel(f"{label}\n[{DMET_UNITS}]", fontsize=8)
    ax.grid(True, which="both", alpha=0.3)
    if title:
        ax.set_title(title, fontsize=10)
    fin = d[:, -1]
    default = (
        f"eq:dmet {label} along {n} trajectories, from {np.nanmedian(d[:, 0]):.2g} at the start to "
        f"{np.nanmedian(fin):.3g} (median) at t = {t[-1]:.3g} s; d adds the dimensionless Psi to a rate "
        "in rad/s, so above about 2 it is dominated by the rate difference."
    )
    fig.tight_layout()
    return set_caption(fig, caption or default)


def distance_png(
    path: str | Path,
    t: np.ndarray,
    d: np.ndarray,
    *,
    label: str,
    threshold: float | None = None,
    title: str = "",
    values: np.ndarray | None = None,
    values_label: str = "point index",
    caption: str = "",
) -> Path:
    """Write a PNG (folders created, caption embedded) of the distance metric eq:dmet ``d``
    (N, n) against ``t`` (n,) s on a log scale, one trace per row of ``d``, coloured by
    ``values`` (N,) (a sampling angle in rad, cyclic colours) or by the row index, with a
    colour bar naming the traces. eq:dmet adds the dimensionless ``Psi`` to a rate difference
    in rad/s; the axis label says so.
    """
    fig = distance_figure(
        t, d, label=label, threshold=threshold, title=title, values=values, values_label=values_label,
        caption=caption,
    )  # fmt: skip
    return save_png(fig, path, dpi=130)
