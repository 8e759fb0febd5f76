"""Convergence maps over the sphere of initial pointing directions (``pdav basin``).

One row of maps per spin (settling time, closest approach to the saddle, largest pointing
error, on longitude/latitude of ``q(0)``), then the statistics against ``Psi(0)``
(:func:`pdav.analysis.flows.basin.psi0_statistics`) and the distribution of settling times per spin.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import xarray as xr
from matplotlib.figure import Figure

from pdav.analysis.flows.basin import psi0_statistics
from pdav.io.output import atomic_write_text
from pdav.plots._common import save_png, set_caption

__all__ = ["map_figure", "plot_map_png", "plot_map_html"]


def _lonlat(ds: xr.Dataset) -> tuple[np.ndarray, np.ndarray]:
    lon = np.degrees(np.arctan2(ds["y"].values, ds["x"].values))
    lat = np.degrees(np.arcsin(np.clip(ds["z"].values, -1.0, 1.0)))
    return lon, lat


def map_figure(ds: xr.Dataset, stats: list[dict] | None = None) -> Figure:
    """The figure of :func:`plot_map_png`, with its caption attached."""
    lon, lat = _lonlat(ds)
    spins = ds["spin"].values
    rows = len(spins) + 1
    fig = Figure(figsize=(14, 3.5 * rows))
    axes = fig.subplots(rows, 3, squeeze=False)
    fields = [
        ("t_settle", "settling time", "eq:dmet settling time (s)", "viridis"),
        ("d_saddle_min", "closest approach to the saddle",
         "closest eq:dmet d to the saddle\n[Psi (dimensionless) + rad/s]", "magma"),
        ("psi_max", "largest pointing error", "max Psi along the way (dimensionless)", "cividis"),
    ]  # fmt: skip
    size = max(1.0, 6000.0 / max(len(lon), 1))
    for r, spin in enumerate(spins):
        for c, (name, what, label, cmap) in enumerate(fields):
            ax = axes[r, c]
            v = ds[name].values[:, r]
            fin = v[np.isfinite(v) & (v > 0)]
            if name == "d_saddle_min" and fin.size and fin.max() > 10.0 * fin.min():
                v = np.log10(np.maximum(v, 1e-300))  # only where the values span more than a decade
                label = "log10 of " + label
            sc = ax.scatter(lon, lat, c=v, s=size, cmap=cmap, linewidths=0)
            fig.colorbar(sc, ax=ax).set_label(label, fontsize=8)
            ax.set_title(f"{what}, omega(0) = {spin:g} e3 rad/s", fontsize=9)
            ax.set_xlabel("longitude of q(0) (deg)")
            ax.set_ylabel("latitude of q(0) (deg)")
            ax.set_xlim(-180, 180)
            ax.set_ylim(-90, 90)
    stats = psi0_statistics(ds) if stats is None else stats
    mid = [0.5 * (s["psi0_lo"] + s["psi0_hi"]) for s in stats]
    ax = axes[-1, 0]
    ax.plot(mid, [s["fraction_converged"] for s in stats], "o-", label="converged")
    ax.plot(mid, [s["fraction_near_saddle"] for s in stats], "s-", label="came near the saddle")
    ax.plot(mid, [s["fraction_overshoot"] for s in stats], "^-", label="Psi grew first")
    ax.set(
        xlabel="Psi(0) (bin centre; 1 = 90 deg error)", ylabel="fraction of trajectories", ylim=(-0.05, 1.05)
    )
    ax.set_title("outcome against the initial error (all spins)", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[-1, 1]
    ax.plot(mid, [s["t_settle_median"] for s in stats], "o-", label="median")
    ax.plot(mid, [s["t_settle_p90"] for s in stats], "s-", label="90th percentile")
    ax.set(xlabel="Psi(0) (bin centre)", ylabel="settling time (s)")
    ax.set_title("settling time of the converged trajectories", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[-1, 2]
    ts = ds["t_settle"].values
    conv = ds["converged"].values.astype(bool)
    ok = conv & np.isfinite(ts)
    edges = np.histogram_bin_edges(ts[ok], bins=25) if ok.any() else np.linspace(0, 1, 2)
    for r, spin in enumerate(spins):
        ax.hist(ts[ok[:, r], r], bins=edges, histtype="step", lw=1.4,
                label=f"{spin:g} rad/s: {ok[:, r].sum()} of {ts.shape[0]} converged")  # fmt: skip
    ax.set(xlabel="eq:dmet settling time (s)", ylabel="trajectories")
    ax.set_title("distribution of settling times per spin", fontsize=9)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    n = conv.size
    grew = float(np.mean(ds["psi_max"].values > ds["psi0"].values[:, None] + 1e-9))
    near = float(np.mean(ds["near_saddle"].values))
    tsc = ts[ok]
    settle = f"settling in {np.min(tsc):.3g} to {np.max(tsc):.3g} s" if tsc.size else "none settling"
    psi0 = np.broadcast_to(ds["psi0"].values[:, None], ts.shape)[ok]
    if tsc.size > 2 and np.ptp(tsc) > 0 and np.ptp(psi0) > 0:
        rho = float(
            np.corrcoef(np.argsort(np.argsort(psi0)), np.argsort(np.argsort(tsc)))[0, 1]
        )  # rank corr.
        settle += (
            ", longer for larger Psi(0)" if rho > 0.3 else ", shorter for larger Psi(0)" if rho < -0.3 else ""
        )
    return set_caption(
        fig,
        f"{conv.sum()} of {n} trajectories from {ts.shape[0]} initial directions x {len(spins)} spin(s) "
        f"converge ({settle}); {100 * near:.3g} % came near the saddle and "
        f"{100 * grew:.3g} % saw the pointing error grow before it fell.",
    )


def plot_map_png(ds: xr.Dataset, path: str | Path, stats: list[dict] | None = None) -> Path:
    """PNG (folders created, caption embedded): maps on the sphere (one row per spin:
    settling time, closest saddle approach, largest pointing error, on longitude/latitude of
    ``q(0)``), the Psi(0) statistics and the settling-time distribution per spin."""
    return save_png(map_figure(ds, stats), path, dpi=110)


def plot_map_html(ds: xr.Dataset, path: str | Path) -> Path:
    """An interactive 3-D sphere (plotly, self-contained HTML; folders created): one trace per
    spin, coloured by the eq:dmet settling time; hover shows Psi(0) and the saddle approach."""
    import plotly.graph_objects as go

    fig = go.Figure()
    for r, spin in enumerate(ds["spin"].values):
        ts = ds["t_settle"].values[:, r]
        text = [
            f"Psi(0)={p:.3g}<br>t_settle={t:.4g} s<br>d_saddle_min={d:.3g}<br>psi_max={m:.3g}"
            for p, t, d, m in zip(
                ds["psi0"].values,
                ts,
                ds["d_saddle_min"].values[:, r],
                ds["psi_max"].values[:, r],
                strict=True,
            )
        ]
        fig.add_trace(
            go.Scatter3d(
                x=ds["x"].values,
                y=ds["y"].values,
                z=ds["z"].values,
                mode="markers",
                name=f"omega(0) = {spin:g} e3",
                visible=True if r == 0 else "legendonly",
                marker={
                    "size": 3,
                    "color": ts,
                    "colorscale": "Viridis",
                    "colorbar": {"title": "t_settle (s)"},
                },
                text=text,
                hoverinfo="text",
            )
        )
    fig.update_layout(
        title="PDAV convergence map: initial pointing direction q(0) on S^2",
        scene={"aspectmode": "data"},
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, fig.to_html(include_plotlyjs=True, full_html=True))
    return path
