"""Figures of the paper mode (``analyze(..., method="paper")``): the level-curve clusters
(Figs. 1, 2b) and the transversal paths (the gradient paths, or the minimum paths) on the
curvature map with their curvature profiles (Fig. 3).
The boundary-growth curve with its onset (Fig. 5) is :func:`~curvskel.viz.plot.plot_sequence`
of a paper-mode sequence, whose onset is the boundary-growth one."""

from __future__ import annotations

import numpy as np

from ._plot_data import ResultView, _deformation, as_view
from ._plot_map import (
    _axes,
    _figure,
    _light,
    _marker_size,
    _matplotlib,
    _plan_map,
    _rgba_image,
    _show,
)
from ._plot_style import CURVATURE_LABEL, display_units, level_colors

__all__ = ["plot_level_clusters", "plot_gradient_paths"]

#: Line style of each branch group of the transversal paths.
_GROUP_STYLES = ("-", "--", ":", "-.")


def _paper_view(analysis) -> ResultView:
    v = as_view(analysis)
    if v.level_cluster is None:
        raise ValueError(
            "the result has no level-curve clusters: they are computed by the paper mode; "
            "analyse with method='paper' (--method paper)"
        )
    return v


def plot_level_clusters(analysis, *, ax=None, title: str | None = None):
    """The level curves as clusters (Figs. 1, 2b): each connected piece of a level, coloured by
    its level, neighbouring pieces of one level told apart by shade.

    Parameters
    ----------
    analysis : Analysis or path
        A paper-mode result (``method="paper"``).
    ax : matplotlib Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib Axes
    """
    _matplotlib()
    from matplotlib.lines import Line2D

    v = _paper_view(analysis)
    ax = _axes(ax, (7.8, 5.0))
    lc = v.document["level_clusters"]
    level = np.asarray(lc["level"], dtype=np.int64)
    colors = level_colors(v.n_levels)
    # category per cluster: its level's colour, lighter for odd clusters; -1 (undefined) magenta
    palette = [
        colors[int(lv)] if k % 2 == 0 else _light(colors[int(lv)], 0.35)
        for k, lv in enumerate(level)
    ]
    _, _, near, extent, flip = _plan_map(ax, v)
    assert v.level_cluster is not None  # _paper_view() raised without it
    cats = np.where(v.level_cluster < 0, len(palette), v.level_cluster)
    _show(ax, _rgba_image(near, cats, [*palette, "#ff00ff"]), extent, flip)
    parent = np.asarray(lc["parent"], dtype=np.int64)
    nested = int((parent >= 0).sum())
    handles = [
        Line2D([], [], marker="s", ls="none", color=colors[lv], ms=8, label=f"level {lv}")
        for lv in range(v.n_levels)
    ]
    ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        fontsize="small",
        title="level curves",
        frameon=False,
        borderaxespad=0.0,
    )
    ax.set_anchor("W")
    ax.set_title(
        f"{lc['n_clusters']} level-curve clusters, {nested} enclosed by another"
        if title is None
        else title
    )
    return ax


#: The paths :func:`plot_gradient_paths` draws: its ``paths`` argument, and their name.
_PATH_NAMES = {"gradient": "gradient paths", "minimum": "minimum (Dijkstra) paths"}


def plot_gradient_paths(
    analysis, deformation: int = 0, *, fig=None, title: str | None = None, paths: str = "gradient"
):
    """The transversal paths on the curvature map, and curvature against distance along them
    (Fig. 3): the gradient paths (default) or the minimum paths, with Sect. 4.1's reading.

    Parameters
    ----------
    analysis : Analysis or path
        A paper-mode result.
    deformation : int
        Deformation id.
    fig : matplotlib Figure, optional
    paths : {"gradient", "minimum"}
        The gradient paths (steepest descent of the curvature) or the minimum
        (Dijkstra) paths from the critical point to the boundary, each read as
        Sect. 4.1 reads them (``Deformation.paper`` and ``.paper.minimum``).

    Returns
    -------
    matplotlib Figure
        Left: the curvature map around the deformation, the paths (gid
        ``"gradient-<j>"`` or ``"minimum-<j>"``), the boundary points where c = ε and the critical
        point. Right: curvature against distance along each path, line style
        per branch group, the level ε dotted.
    """
    _matplotlib()
    v = _paper_view(analysis)
    d = _deformation(v, deformation)
    if d.paper is None:
        raise ValueError(
            f"deformation {d.id} has no paper-mode description; analyse with method='paper'"
        )
    if paths not in _PATH_NAMES:
        raise ValueError(f"`paths` must be 'gradient' or 'minimum'; got {paths!r}")
    reading = d.paper if paths == "gradient" else d.paper.get("minimum_paths")
    if reading is None:
        raise ValueError(
            f"deformation {d.id} has no minimum-path reading (a result of an older curvskel); "
            "analyse it again with method='paper'"
        )
    fig = _figure(fig, (12.0, 4.8))
    a1, a2 = fig.subplots(1, 2)
    xy, _, _ = v.plan()
    lo, hi = xy[d.indices].min(axis=0), xy[d.indices].max(axis=0)
    margin = 0.25 * (hi - lo).max() + 3 * v.spacing
    box = (lo - margin, hi + margin)
    xy, idx, near, extent, flip = _plan_map(a1, v, box)
    import matplotlib as mpl

    c = np.where(np.isfinite(v.curvature), v.curvature, 0.0)
    top = float(np.nanmax(c[d.indices])) if d.indices.size else 1.0
    _show(
        a1,
        np.where(near >= 0, c[np.maximum(near, 0)], np.nan),
        extent,
        flip,
        cmap="viridis",
        vmin=0.0,
        vmax=top,
    )
    s = _marker_size(a1, box[1] - box[0], v.spacing, idx.size)
    b = d.boundary_indices
    a1.scatter(
        xy[b, 0],
        xy[b, 1],
        s=float(np.clip(0.5 * s, 2.0, 12.0)),
        color="#ff3030",
        linewidths=0,
        zorder=3,
        gid="boundary",
        label="boundary (c = ε)",
    )
    profiles = reading["transversal_paths"]
    group = reading["branches"]["group"]
    palette = mpl.colormaps["tab20"].colors  # type: ignore[attr-defined]  # tab20 is a ListedColormap
    unit, f = display_units(v.units)["length"]
    for j, p in enumerate(profiles):
        ind = np.asarray(p["indices"], dtype=np.int64)
        color = palette[(2 * j) % 20]
        a1.plot(xy[ind, 0], xy[ind, 1], color=color, lw=1.4, gid=f"{paths}-{j}")
        a1.annotate(
            str(j), xy[ind[-1]], fontsize="x-small", color="white", ha="center", va="center"
        )
        curv = np.array([np.nan if x is None else x for x in p["curvature"]])
        a2.plot(
            np.asarray(p["distance"]) * f,
            curv,
            color=color,
            ls=_GROUP_STYLES[group[j] % 4],
            lw=1.4,
            label=f"path {j} · group {group[j]} · {p['slope_class']}",
        )
    cx, cy = xy[d.critical]
    a1.plot(
        [cx],
        [cy],
        marker="*",
        ms=14,
        mfc="#ffd400",
        mec="#000000",
        ls="none",
        zorder=5,
        gid="critical",
    )
    a1.set_title(
        f"Deformation {d.id}: {len(profiles)} {_PATH_NAMES[paths]}, "
        f"{reading['n_branches']} branch(es)",
        fontsize="medium",
    )
    eps = v.thresholds["seed"]
    a2.axhline(eps, color="0.35", lw=0.9, ls=":", label=f"ε = {eps:.3g}")
    a2.set_xlabel(f"distance along the path [{unit}]")
    a2.set_ylabel(CURVATURE_LABEL)
    a2.set_xlim(left=0.0)
    a2.grid(True, color="0.9", lw=0.6)
    a2.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="x-small", frameon=False)
    a2.set_title(
        f"Curvature along the {_PATH_NAMES[paths]}" if title is None else title, fontsize="medium"
    )
    return fig
