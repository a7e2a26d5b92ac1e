"""Figures of an analysis, after Figs. 1-6 of Mateo, Gil & Torres [1]_ (matplotlib).

Every function takes an :class:`~curvskel.Analysis` *or* the path of a result
folder written by :func:`curvskel.io.output.write_results` (the figures are drawn
from ``analysis.json`` + ``points.npz``, without running the analysis again),
draws into ``ax`` (or ``fig`` for multi-panel charts) when given, else into a
new figure, and returns the axes (or figure).

- :func:`plot_curvature`: points coloured by curvature, seen from above, in 3-D
  or as the sensor image (Figs. 3-4);
- :func:`plot_levels`: the curvature levels, one colour each (Figs. 1, 2b);
- :func:`plot_histogram`: :math:`H_P` with Otsu's ε and the thresholds (Fig. 2c);
- :func:`plot_deformations`: regions, boundary points, critical points and the
  skeleton paths (Fig. 3, left);
- :func:`plot_paths`: curvature or height along each skeleton path (Fig. 3
  right, Fig. 6);
- :func:`plot_sequence`: boundary points, depth and area over the frames (Fig. 5);
- :func:`plot_strip`: curvature maps of selected frames on one scale (Fig. 4);
- :func:`plot_radius_sweep`: a result against the neighbourhood radius (Fig. 5);
- :func:`plot_level_clusters`: the paper mode's level curves as clusters (Figs. 1, 2b);
- :func:`plot_gradient_paths`: its gradient paths on the curvature map and the curvature
  along them (Fig. 3).

matplotlib is an optional dependency: ``pip install 'curvskel[plot]'``.

References
----------
.. [1] Mateo, C.M., Gil, P., Torres, F.: Computation of curvature skeleton to
   measure deformations in surfaces. ROBOT 2017 (Iberian Robotics
   Conference); DOI not verified.
"""

from __future__ import annotations

import numpy as np

from ._plot_contact import plot_force_indentation, plot_pressure
from ._plot_data import _deformation, as_view
from ._plot_map import (
    MAX_PLOT_POINTS,
    _axes,
    _light,
    _marker_size,
    _matplotlib,
    _plan_map,
    _rgba_image,
    _show,
    plot_curvature,
)
from ._plot_paper import plot_gradient_paths, plot_level_clusters
from ._plot_sequence import plot_radius_sweep, plot_sequence, plot_strip
from ._plot_style import (
    CURVATURE_LABEL,
    NONE_COLOR,
    display_units,
    format_level,
    level_colors,
    region_color,
)

__all__ = [
    "plot_curvature",
    "plot_levels",
    "plot_histogram",
    "plot_deformations",
    "plot_paths",
    "plot_sequence",
    "plot_strip",
    "plot_radius_sweep",
    "plot_level_clusters",
    "plot_gradient_paths",
    "plot_pressure",
    "plot_force_indentation",
    "MAX_PLOT_POINTS",
]

#: Line style of each path group (Fig. 3: two groups of paths).
GROUP_STYLES = ("-", "--", ":", "-.")
_STYLE_NAMES = {"-": "solid", "--": "dashed", ":": "dotted", "-.": "dash-dot"}
#: Thresholds drawn on the histogram: key, legend name, colour, line style.
_THRESHOLDS = (
    ("otsu", "Otsu ε", "#d62728", "-"),
    ("noise_floor", "noise floor", "#1f77b4", "--"),
    ("seed", "seed", "#ff7f0e", "-."),
    ("boundary", "boundary", "#2ca02c", ":"),
)


def plot_levels(analysis, *, ax=None, legend: bool = True, title: str | None = None):
    """The curvature levels (level curves of Eq. 6), one colour each (Figs. 1, 2b).

    Level 0 is the flat surface (below the boundary threshold); levels
    1 .. n-1 are bands of equal width in log-curvature up to the largest
    curvature (see :func:`curvskel.core.levels.level_edges`).

    Returns
    -------
    matplotlib Axes
        The legend has one entry per level, ``"level i: a ≤ c < b"``.
    """
    _matplotlib()
    from matplotlib.lines import Line2D

    v = as_view(analysis)
    ax = _axes(ax, (7.8, 5.0))
    n = v.n_levels
    colors = level_colors(n)
    edges = v.level_edges
    xy, idx, near, extent, flip = _plan_map(ax, v)
    undefined = np.count_nonzero(v.levels[idx] < 0)
    # category n = undefined curvature (level -1), drawn magenta
    cats = np.where(v.levels < 0, n, v.levels)
    _show(ax, _rgba_image(near, cats, [*colors, "#ff00ff"]), extent, flip)
    handles = [
        Line2D(
            [], [], marker="s", ls="none", color=colors[lev], ms=8, label=format_level(lev, edges)
        )
        for lev in range(n)
    ]
    if undefined:
        handles.append(
            Line2D(
                [],
                [],
                marker="s",
                ls="none",
                color="#ff00ff",
                ms=8,
                label=f"undefined curvature ({undefined})",
            )
        )
    if legend:
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            fontsize="small",
            title="curvature levels",
            frameon=False,
            borderaxespad=0.0,
        )
        ax.set_anchor("W")
    ax.set_title("Curvature levels" if title is None else title)
    return ax


def plot_histogram(
    analysis, *, ax=None, log: bool = False, levels: bool = True, title: str | None = None
):
    """The normalised curvature histogram :math:`H_P` with its thresholds (Fig. 2c).

    Parameters
    ----------
    analysis : Analysis or path
    ax : matplotlib Axes, optional
    log : bool
        Logarithmic fraction axis: shows the sparse high-curvature tail.
    levels : bool
        Shade the curvature band of each level in its level colour.

    Returns
    -------
    matplotlib Axes
        One vertical line per threshold (``ax.lines``), labelled with its
        name and value; thresholds that coincide share a line and a label.

    Notes
    -----
    .. math:: H_P = \\frac{\\mathrm{Number}(c_{ij})}{\\mathrm{size}(\\mathbf{P})}

    Eq. (7) of Mateo, Gil & Torres: the fraction of points per bin (it sums to 1).
    """
    v = as_view(analysis)
    ax = _axes(ax, (7.2, 4.4))
    edges, density = v.edges, v.density
    th = v.thresholds
    if levels:
        bands = [0.0, *v.level_edges.tolist(), float(edges[-1])]
        for lev, color in enumerate(level_colors(v.n_levels)):
            if lev + 1 < len(bands) and bands[lev + 1] > bands[lev]:
                ax.axvspan(bands[lev], bands[lev + 1], color=color, alpha=0.13, lw=0, zorder=0)
    ax.stairs(
        density, edges, fill=True, color="#505050", label="$H_P$ (fraction of points)", zorder=2
    )
    groups: list[list[tuple]] = []
    for spec in _THRESHOLDS:
        value = th.get(spec[0])
        if value is None or not np.isfinite(value):
            continue
        for g in groups:
            if np.isclose(g[0][1], value, rtol=1e-9, atol=0.0):
                g.append((spec, value))
                break
        else:
            groups.append([(spec, value)])
    for g in groups:
        (_, _, color, ls), value = g[0][0], g[0][1]
        label = " = ".join(spec[1] for spec, _ in g) + f" = {value:.3g}"
        ax.axvline(
            value,
            color=color,
            ls=ls,
            lw=1.8,
            label=label,
            zorder=3,
            gid="+".join(spec[0] for spec, _ in g),
        )
    ax.set_xlim(0.0, float(edges[-1]))
    if log:
        ax.set_yscale("log")
        positive = density[density > 0]
        if positive.size:
            ax.set_ylim(positive.min() / 2, positive.max() * 2)
    ax.set_xlabel(CURVATURE_LABEL)
    ax.set_ylabel("fraction of points  $H_P$ (Eq. 7)")
    ax.legend(fontsize="small", loc="upper right", framealpha=0.9)
    ax.set_title("Curvature histogram" if title is None else title)
    return ax


def plot_deformations(
    analysis,
    *,
    ax=None,
    deformation: int | None = None,
    legend: bool = True,
    title: str | None = None,
):
    """Deformation regions, boundary points, critical points and skeleton paths (Fig. 3, left).

    Parameters
    ----------
    analysis : Analysis or path
    ax : matplotlib Axes, optional
    deformation : int, optional
        Zoom onto this deformation (its footprint and a margin).

    Returns
    -------
    matplotlib Axes
        Skeleton paths are lines with gid ``"path-<id>-<j>"``, critical points
        markers with gid ``"critical-<id>"``, in plan coordinates (see
        :func:`plot_curvature`).
    """
    _matplotlib()
    from matplotlib.artist import Artist
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    v = as_view(analysis)
    ax = _axes(ax, (7.8, 5.6))
    defs = v.deformations
    box = None
    if deformation is not None:
        defs = [_deformation(v, deformation)]
        d = defs[0]
        xy, _, _ = v.plan()
        lo, hi = xy[d.indices].min(axis=0), xy[d.indices].max(axis=0)
        margin = 0.25 * (hi - lo).max() + 3 * v.spacing
        box = (lo - margin, hi + margin)
    xy, idx, near, extent, flip = _plan_map(ax, v, box)
    bbox = (xy[idx].min(axis=0), xy[idx].max(axis=0)) if box is None else box
    s = _marker_size(ax, bbox[1] - bbox[0], v.spacing, idx.size)
    ids = sorted(d.id for d in v.deformations)
    palette = [NONE_COLOR] + [_light(region_color(i)) for i in range(max(ids, default=-1) + 1)]
    _show(ax, _rgba_image(near, v.region + 1, palette), extent, flip)
    handles: list[Artist] = []
    for d in v.deformations:
        if d in defs:
            handles.append(
                Patch(color=_light(region_color(d.id)), label=f"deformation {d.id} ({d.kind})")
            )
    bmask = np.zeros(len(v.points), dtype=bool)
    for d in defs:
        bmask[d.boundary_indices] = True
    b = idx[bmask[idx]]
    ax.scatter(
        xy[b, 0],
        xy[b, 1],
        s=float(np.clip(0.5 * s, 2.0, 12.0)),
        color="#202020",
        linewidths=0,
        rasterized=True,
        zorder=3,
        gid="boundary",
    )
    placed: list = []
    for d in defs:
        for j, p in enumerate(d.paths):
            ax.plot(
                xy[p.indices, 0],
                xy[p.indices, 1],
                color="#111111",
                lw=1.1,
                alpha=0.9,
                gid=f"path-{d.id}-{j}",
                solid_capstyle="round",
            )
        cx, cy = xy[d.critical]
        ax.plot(
            [cx],
            [cy],
            marker="*",
            ms=15,
            mfc="#ffd400",
            mec="#000000",
            mew=1.0,
            ls="none",
            gid=f"critical-{d.id}",
            zorder=5,
        )
        if deformation is None:
            top = xy[d.indices, 1].max() if not flip else xy[d.indices, 1].min()
            anchor = (float(xy[d.indices, 0].mean()), float(top))
            # stack labels of neighbouring deformations instead of printing them on top of each other
            rel = (np.array(anchor) - bbox[0]) / np.maximum(bbox[1] - bbox[0], 1e-300)
            lift = sum(1 for q in placed if abs(q[0] - rel[0]) < 0.14 and abs(q[1] - rel[1]) < 0.06)
            placed.append(rel)
            ax.annotate(
                f"{d.id}: {d.kind}",
                anchor,
                xytext=(0, 4 + 12 * lift),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize="small",
                fontweight="bold",
                color=region_color(d.id),
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
            )
    if legend:
        handles += [
            Line2D([], [], marker="o", ls="none", color="#202020", ms=3, label="boundary points"),
            Line2D([], [], color="#111111", lw=1.1, label="skeleton paths"),
            Line2D(
                [],
                [],
                marker="*",
                ls="none",
                ms=12,
                mfc="#ffd400",
                mec="#000000",
                label="critical point",
            ),
        ]
        ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            fontsize="small",
            frameon=False,
            borderaxespad=0.0,
        )
        ax.set_anchor("W")
    if title is None:
        if deformation is not None:
            d = defs[0]
            title = f"Deformation {d.id} ({d.kind}): skeleton of {len(d.paths)} paths"
        elif v.deformations:
            title = f"Deformations ({len(v.deformations)}) and curvature skeletons"
        else:
            title = "No deformation found"
    ax.set_title(title)
    return ax


def plot_paths(
    analysis,
    deformation: int = 0,
    *,
    ax=None,
    quantity: str = "curvature",
    legend: bool = True,
    title: str | None = None,
):
    """Curvature or height along every skeleton path of a deformation (Fig. 3 right, Fig. 6).

    Parameters
    ----------
    analysis : Analysis or path
    deformation : int
        Deformation id.
    ax : matplotlib Axes, optional
    quantity : {"curvature", "height"}
        Height is above the deformation's own reference plane.

    Returns
    -------
    matplotlib Axes
        One line per path (gid ``"path-<j>"``): colour per path, line style
        per group (solid = group 0, the more curved), thick = dominant; a
        dotted reference line (the boundary level, or height 0).
    """
    if quantity not in ("curvature", "height"):
        raise ValueError(f"`quantity` must be 'curvature' or 'height'; got {quantity!r}")
    _matplotlib()
    import matplotlib as mpl

    v = as_view(analysis)
    d = _deformation(v, deformation)
    ax = _axes(ax, (8.4, 4.6))
    unit, f = display_units(v.units)["length"]
    palette = mpl.colormaps["tab20"].colors  # type: ignore[attr-defined]  # tab20 is a ListedColormap
    order = list(range(0, 20, 2)) + list(range(1, 20, 2))
    for j, p in enumerate(d.paths):
        y = p.curvature if quantity == "curvature" else p.height * f
        label = f"path {j} · group {p.group} · {p.slope_class}" + (
            " · dominant" if p.dominant else ""
        )
        ax.plot(
            p.distance * f,
            y,
            color=palette[order[j % 20]],
            ls=GROUP_STYLES[p.group % len(GROUP_STYLES)],
            lw=2.8 if p.dominant else 1.4,
            label=label,
            gid=f"path-{j}",
        )
    if quantity == "curvature":
        b = v.thresholds["boundary"]
        ax.axhline(
            b, color="0.35", lw=0.9, ls=":", label=f"boundary level {b:.3g}", gid="boundary-level"
        )
        ax.set_ylabel(CURVATURE_LABEL)
    else:
        ax.axhline(
            0.0, color="0.35", lw=0.9, ls=":", label="reference plane", gid="reference-plane"
        )
        ax.set_ylabel(f"height above the reference plane [{unit}]")
    ax.set_xlabel(f"distance from the critical point [{unit}]")
    ax.set_xlim(left=0.0)
    ax.grid(True, color="0.9", lw=0.6)
    if legend and d.paths:
        groups = sorted({p.group for p in d.paths})
        note = ", ".join(
            f"{_STYLE_NAMES[GROUP_STYLES[g % len(GROUP_STYLES)]]}: group {g}" for g in groups
        )
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            fontsize="x-small",
            frameon=False,
            borderaxespad=0.0,
            title=f"{note}\nthick: dominant path",
            title_fontsize="x-small",
        )
    if title is None:
        shape = "homogeneous" if d.homogeneous else "heterogeneous"
        title = (
            f"Deformation {d.id} ({d.kind}): {quantity} along {len(d.paths)} paths\n"
            f"{shape} (path length CV {d.length_cv:.2f})"
        )
    ax.set_title(title, fontsize="medium")
    return ax
