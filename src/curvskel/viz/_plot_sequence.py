"""Sequence charts of :mod:`curvskel.viz.plot`: events over the frames, strips of maps, radius sweeps.

They take plain arrays (and per-frame results), so they do not depend on
how a sequence was analysed.
"""

from __future__ import annotations

import numbers

import numpy as np

from ._plot_data import as_view
from ._plot_map import _axes, _figure, _finite_max, _matplotlib, plot_curvature
from ._plot_style import CURVATURE_CMAP, CURVATURE_LABEL, display_units

__all__ = ["plot_sequence", "plot_strip", "plot_radius_sweep"]

#: Contact events: name, colour, line style.
_EVENTS = (("onset", "#2ca02c", "--"), ("peak", "#d62728", "-."), ("release", "#9467bd", ":"))


def _series(name, values, n):
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if arr.size != n:
        raise ValueError(f"`{name}` must have one value per frame ({n}); got {arr.size}")
    return arr


def plot_sequence(
    frames,
    *,
    boundary_points,
    depth,
    area,
    onset=None,
    peak=None,
    release=None,
    units: str = "m",
    fig=None,
    title: str | None = None,
):
    """Boundary points, depth and area of the deformations over a sequence (Fig. 5).

    Parameters
    ----------
    frames : (F,) array_like of float
        Frame numbers (the x axis).
    boundary_points : (F,) array_like
        Boundary points per frame (all deformations).
    depth : (F,) array_like
        Depth per frame (e.g. the largest |depth|), in ``units``.
    area : (F,) array_like
        Footprint area per frame, in ``units`` squared.
    onset, peak, release : float, optional
        Frames of the contact events, marked on every panel.
    units : str
        Length unit of ``depth`` and ``area`` (metres are shown as mm / cm²).
    fig : matplotlib Figure, optional

    Returns
    -------
    matplotlib Figure
        Three panels sharing the frame axis; the event lines carry gids
        ``"onset"``, ``"peak"``, ``"release"``.
    """
    x = np.asarray(frames, dtype=np.float64).reshape(-1)
    n = x.size
    if n == 0:
        raise ValueError("`frames` is empty; give at least one frame")
    bp = _series("boundary_points", boundary_points, n)
    du = display_units(units)
    (lu, lf), (au, af) = du["length"], du["area"]
    dp = _series("depth", depth, n) * lf
    ar = _series("area", area, n) * af
    fig = _figure(fig, (7.6, 7.2))
    axes = fig.subplots(3, 1, sharex=True)
    panels = (
        (bp, "boundary points", "#1f77b4"),
        (dp, f"depth [{lu}]", "#d62728"),
        (ar, f"area [{au}]", "#2ca02c"),
    )
    for ax, (y, label, color) in zip(axes, panels, strict=True):
        ax.plot(x, y, color=color, marker="o", ms=3, lw=1.5)
        ax.set_ylabel(label)
        ax.grid(True, color="0.9", lw=0.6)
    for name, color, ls in _EVENTS:
        value = {"onset": onset, "peak": peak, "release": release}[name]
        if value is None:
            continue
        for i, ax in enumerate(axes):
            ax.axvline(
                float(value),
                color=color,
                ls=ls,
                lw=1.4,
                gid=name,
                label=f"{name}: frame {value:g}" if i == 0 else None,
            )
    if any(e is not None for e in (onset, peak, release)):
        axes[0].legend(fontsize="small", loc="upper left", framealpha=0.9)
    axes[-1].set_xlabel("frame")
    if np.all(x == np.round(x)):
        from matplotlib.ticker import MaxNLocator

        axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    axes[0].set_title("Deformation over the sequence" if title is None else title)
    return fig


def plot_strip(
    analyses,
    frames,
    *,
    fig=None,
    ncols: int | None = None,
    vmax: float | None = None,
    cmap: str = CURVATURE_CMAP,
):
    """Curvature maps of selected frames side by side, on one colour scale (Fig. 4).

    Parameters
    ----------
    analyses : sequence of Analysis or path
        One result per selected frame.
    frames : sequence
        The frame number (titled "frame N") or label of each panel.
    fig : matplotlib Figure, optional
    ncols : int, optional
        Panels per row (default: all in one row, at most 6).
    vmax : float, optional
        Top of the shared colour scale (default: the largest curvature of all).

    Returns
    -------
    matplotlib Figure
        One colour bar for all panels; critical points marked with a star.
    """
    _matplotlib()
    from matplotlib.ticker import MaxNLocator

    views = [as_view(a) for a in analyses]
    labels = list(frames)
    if len(labels) != len(views):
        raise ValueError(
            f"`frames` must have one label per analysis ({len(views)}); got {len(labels)}"
        )
    if not views:
        raise ValueError("`analyses` is empty; give at least one frame")
    ncols = min(len(views), 6) if ncols is None else int(ncols)
    nrows = int(np.ceil(len(views) / ncols))
    fig = _figure(fig, (2.5 * ncols + 1.2, 2.7 * nrows + 0.5))
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    top = vmax if vmax is not None else max(_finite_max(v.curvature) for v in views)
    mappable = None
    for i, (v, label) in enumerate(zip(views, labels, strict=True)):
        ax = axes[i]
        name = f"frame {label}" if isinstance(label, numbers.Number) else str(label)
        plot_curvature(
            v,
            ax=ax,
            cmap=cmap,
            vmax=top,
            colorbar=False,
            title=f"{name} · {len(v.deformations)} def.",
        )
        mappable = ax.images[-1]
        xy, _, _ = v.plan()
        for d in v.deformations:
            ax.plot(
                [xy[d.critical, 0]],
                [xy[d.critical, 1]],
                marker="*",
                ms=9,
                mfc="#ffd400",
                mec="k",
                mew=0.6,
                ls="none",
                gid=f"critical-{d.id}",
            )
        # few ticks: the panels are small and sit side by side
        ax.xaxis.set_major_locator(MaxNLocator(3))
        ax.yaxis.set_major_locator(MaxNLocator(4))
        row, col = divmod(i, ncols)
        if col:
            ax.set_ylabel("")
            ax.tick_params(labelleft=False)
        if row < nrows - 1 and i + ncols < len(views):
            ax.set_xlabel("")
            ax.tick_params(labelbottom=False)
        ax.title.set_fontsize("small")
    for ax in axes[len(views) :]:
        ax.set_visible(False)
    fig.colorbar(mappable, ax=list(axes[: len(views)]), label=CURVATURE_LABEL, shrink=0.9)
    return fig


def plot_radius_sweep(
    radii,
    values,
    *,
    label: str,
    units: str = "m",
    chosen: float | None = None,
    ax=None,
    title: str | None = None,
):
    """A result against the neighbourhood radius (the scale dependence of Fig. 5).

    Parameters
    ----------
    radii : (R,) array_like of float
        Neighbourhood radii, in ``units`` (metres are shown in mm).
    values : (R,) array_like of float
        The quantity at each radius (number of deformations, depth ...).
    label : str
        Name of the quantity, with its unit, for the y axis.
    chosen : float, optional
        The radius actually used (marked with a vertical line).

    Returns
    -------
    matplotlib Axes
    """
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    y = _series("values", values, r.size)
    if r.size == 0:
        raise ValueError("`radii` is empty; give at least one radius")
    unit, f = display_units(units)["length"]
    ax = _axes(ax, (6.0, 4.0))
    order = np.argsort(r)
    ax.plot(r[order] * f, y[order], marker="o", color="#1f77b4", lw=1.6, label=label)
    if chosen is not None:
        ax.axvline(
            float(chosen) * f,
            color="#d62728",
            ls="--",
            lw=1.2,
            gid="chosen",
            label=f"chosen radius {float(chosen) * f:.3g} {unit}",
        )
        ax.legend(fontsize="small")
    ax.set_xlabel(f"neighbourhood radius [{unit}]")
    ax.set_ylabel(label)
    ax.grid(True, color="0.9", lw=0.6)
    ax.set_title("Dependence on the neighbourhood radius" if title is None else title)
    return ax
