"""Plan maps and axes helpers shared by the figures of :mod:`curvskel.viz.plot`."""

from __future__ import annotations

import os
import sys

import numpy as np

from ._plot_data import ResultView, as_view
from ._plot_style import CURVATURE_CMAP, CURVATURE_LABEL

__all__ = ["MAX_PLOT_POINTS", "MARKER_SPACINGS", "SPLAT_REACH", "MAX_MAP_PIXELS"]

#: The 3-D scatter draws at most this many points (all deformation points are
#: kept, the rest is a seeded uniform sample); a figure cannot show more anyway.
MAX_PLOT_POINTS = 50_000
#: Markers (3-D points, boundary dots) are about this many point spacings
#: wide, so that jittered and scanned clouds leave no white gaps.
MARKER_SPACINGS = 1.9
#: Plan maps: a pixel shows the nearest point within this many sampling distances.
SPLAT_REACH = 1.2
#: Plan maps are at most this many pixels wide or high.
MAX_MAP_PIXELS = 1200


def _matplotlib():
    """Import matplotlib (an optional dependency), headless-safe."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "curvskel.viz.plot needs matplotlib; install it with pip install 'curvskel[plot]'"
        ) from exc
    headless = (
        sys.platform.startswith("linux")
        and not os.environ.get("DISPLAY")
        and not os.environ.get("WAYLAND_DISPLAY")
    )
    if headless and "MPLBACKEND" not in os.environ and "matplotlib.pyplot" not in sys.modules:
        matplotlib.use("Agg")
    return matplotlib


def _axes(ax, figsize, projection=None):
    if ax is not None:
        return ax
    _matplotlib()
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize, layout="constrained")
    return fig.add_subplot(projection=projection)


def _figure(fig, figsize):
    if fig is not None:
        return fig
    _matplotlib()
    import matplotlib.pyplot as plt

    return plt.figure(figsize=figsize, layout="constrained")


def _shown(v: ResultView, keep=None) -> np.ndarray:
    """Indices of the valid points to draw: all of them, or a sample that keeps ``keep``."""
    idx = np.flatnonzero(v.valid)
    if idx.size <= MAX_PLOT_POINTS:
        return idx
    must = (v.region >= 0) | v.boundary
    if keep is not None:
        must[keep] = True
    must &= v.valid
    rest = np.flatnonzero(v.valid & ~must)
    n_more = max(MAX_PLOT_POINTS - int(must.sum()), 0)
    pick = np.random.default_rng(0).choice(rest, min(n_more, rest.size), replace=False)
    return np.sort(np.concatenate([np.flatnonzero(must), pick]))


def _finite_max(values, default=1.0) -> float:
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size and values.max() > 0 else default


def _plan_axes(ax, labels, flip, box):
    """Equal-aspect plan view of ``box`` with unit labels; returns the drawn extent."""
    lo, hi = (np.asarray(b, dtype=float) for b in box)
    pad = 0.02 * (hi - lo).max()
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    if flip:
        ax.invert_yaxis()
    ax.set_aspect("equal")
    ax.set_xlabel(labels[0])
    ax.set_ylabel(labels[1])
    return hi - lo + 2 * pad


def _marker_size(ax, extent, spacing, n) -> float:
    """Marker area (points²) of about ``MARKER_SPACINGS`` point spacings."""
    w, h = ax.figure.get_size_inches()
    pos = ax.get_position()
    extent = np.maximum(np.asarray(extent, dtype=float), 1e-300)
    per_unit = min(pos.width * w * 72 / extent[0], pos.height * h * 72 / extent[1])
    if spacing <= 0:
        spacing = float(np.sqrt(extent[0] * extent[1] / max(n, 1)))
    return float(np.clip((MARKER_SPACINGS * spacing * per_unit) ** 2, 0.02, 60.0))


def _splat(xy, spacing, box):
    """Nearest-point index image of a plan view (-1 where no point is near).

    Plan maps are images of the points rather than scatter plots: a marker's
    size in points cannot follow the final axes size, an image pixel can.
    Each pixel is about one point spacing wide and shows the nearest point
    within ``SPLAT_REACH`` times the local sampling distance, so that holes
    and edges of the cloud stay visible but sparser parts (far from a depth
    camera, or rows further apart than columns) do not break into stripes.
    """
    from scipy.spatial import cKDTree

    lo, hi = (np.asarray(b, dtype=float) for b in box)
    span = np.maximum(hi - lo, 1e-300)
    if spacing <= 0:
        spacing = float(np.sqrt(span[0] * span[1] / max(len(xy), 1)))
    tree = cKDTree(xy)
    sample = (
        xy
        if len(xy) <= 20_000
        else xy[np.random.default_rng(0).choice(len(xy), 20_000, replace=False)]
    )
    # the 4th neighbour of a grid point is one step along the coarser grid direction
    d4 = tree.query(sample, k=min(5, len(xy)))[0][:, -1] if len(xy) > 1 else np.array([spacing])
    sampling = max(
        spacing, float(np.percentile(d4[np.isfinite(d4)], 90)) if np.isfinite(d4).any() else spacing
    )
    cell = spacing
    n = np.ceil(span / cell).astype(int)
    if n.max() > MAX_MAP_PIXELS:
        cell *= n.max() / MAX_MAP_PIXELS
        n = np.ceil(span / cell).astype(int)
    n = np.maximum(n, 1)
    gx = lo[0] + (np.arange(n[0]) + 0.5) * cell
    gy = lo[1] + (np.arange(n[1]) + 0.5) * cell
    grid = np.column_stack([np.tile(gx, n[1]), np.repeat(gy, n[0])])
    dist, near = tree.query(grid, distance_upper_bound=SPLAT_REACH * max(cell, sampling))
    near = np.where(np.isfinite(dist), near, -1).reshape(n[1], n[0])
    return near, (lo[0], lo[0] + n[0] * cell, lo[1], lo[1] + n[1] * cell)


def _rgba_image(near, categories, colors):
    """RGBA image of per-point categories (``categories[near]`` indexes ``colors``)."""
    from matplotlib.colors import to_rgba_array

    table = to_rgba_array(colors)
    img = np.zeros(near.shape + (4,))
    ok = near >= 0
    img[ok] = table[categories[near[ok]]]
    return img


def _plan_map(ax, v: ResultView, box=None):
    """Set up a plan view of ``v``; returns (xy, shown indices, nearest-index image, extent, flip)."""
    xy, labels, flip = v.plan()
    idx = np.flatnonzero(v.valid & np.isfinite(xy).all(axis=1))
    if box is None:
        box = (xy[idx].min(axis=0), xy[idx].max(axis=0))
    else:
        inside = np.all((xy[idx] >= box[0]) & (xy[idx] <= box[1]), axis=1)
        idx = idx[inside]
    _plan_axes(ax, labels, flip, box)
    near, extent = _splat(xy[idx], v.spacing, box)
    near = np.where(near >= 0, idx[np.maximum(near, 0)], -1)
    return xy, idx, near, extent, flip


def _show(ax, img, extent, flip, **kw):
    m = ax.imshow(img, origin="lower", extent=extent, interpolation="nearest", aspect="equal", **kw)
    lo, hi = ax.get_ylim()
    if flip and lo < hi:
        ax.invert_yaxis()
    return m


def _light(color: str, amount: float = 0.45) -> tuple:
    """``color`` mixed with white: region fills under black boundary dots and paths."""
    from matplotlib.colors import to_rgb

    return tuple(amount + (1 - amount) * c for c in to_rgb(color))


def plot_curvature(
    analysis,
    *,
    ax=None,
    view: str = "top",
    cmap: str = CURVATURE_CMAP,
    vmax: float | None = None,
    colorbar: bool = True,
    title: str | None = None,
):
    """Points coloured by their curvature (the curvature map of Figs. 3-4).

    Parameters
    ----------
    analysis : Analysis or path
        An analysis, or a result folder written by ``write_results``.
    ax : matplotlib Axes, optional
        A 3-D axes (``projection="3d"``) for ``view="3d"``.
    view : {"top", "3d", "image"}
        ``"top"``: seen from above the reference plane, in real coordinates
        when the plane faces a coordinate axis. ``"3d"``: a 3-D scatter.
        ``"image"``: organized clouds only, the ``H x W`` pixel grid.
    cmap : str
        A perceptually uniform colormap (viridis by default, or cividis).
    vmax : float, optional
        Top of the colour scale (default: the largest curvature); give the
        same value to several maps to compare them.
    colorbar : bool
    title : str, optional

    Returns
    -------
    matplotlib Axes
        The colour bar is ``ax.images[-1].colorbar`` for the plan and image
        views, ``ax.collections[0].colorbar`` for the 3-D view.
    """
    if view not in ("top", "3d", "image"):
        raise ValueError(f"`view` must be 'top', '3d' or 'image'; got {view!r}")
    v = as_view(analysis)
    c = v.curvature
    top = _finite_max(c) if vmax is None else float(vmax)
    if view == "image":
        if v.shape is None:
            raise ValueError(
                "`view='image'` needs an organized cloud (a sensor's pixel grid); "
                "this cloud is unstructured: use view='top'"
            )
        ax = _axes(ax, (6.4, 5.0))
        img = np.where(v.valid & np.isfinite(c), c, np.nan).reshape(v.shape)
        mappable = ax.imshow(img, cmap=cmap, vmin=0.0, vmax=top, interpolation="nearest")
        ax.set_xlabel("column [pixel]")
        ax.set_ylabel("row [pixel]")
    elif view == "3d":
        ax = _axes(ax, (6.8, 5.4), projection="3d")
        if getattr(ax, "name", "") != "3d":
            raise ValueError("`view='3d'` needs a 3-D axes: fig.add_subplot(projection='3d')")
        idx = _shown(v)
        idx = idx[np.argsort(np.nan_to_num(c[idx], nan=-1.0), kind="stable")]
        p = v.points[idx]
        w, _ = ax.figure.get_size_inches()
        size = float(
            np.clip((MARKER_SPACINGS * 0.5 * w * 72 / np.sqrt(max(idx.size, 1))) ** 2, 0.5, 30.0)
        )
        mappable = ax.scatter(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            c=c[idx],
            cmap=cmap,
            vmin=0.0,
            vmax=top,
            s=size,
            linewidths=0,
            depthshade=False,
            rasterized=True,
        )
        ext = np.ptp(p, axis=0)
        z_min = 0.15 * ext[:2].max()
        ax.set_box_aspect((ext[0], ext[1], max(ext[2], z_min)))
        u = v.units
        ax.set_xlabel(f"x [{u}]")
        ax.set_ylabel(f"y [{u}]")
        ax.set_zlabel(f"z [{u}]" + (" (stretched)" if ext[2] < z_min else ""))
        from matplotlib.ticker import MaxNLocator

        ax.zaxis.set_major_locator(MaxNLocator(3))
    else:
        ax = _axes(ax, (6.4, 5.0))
        xy, idx, near, extent, flip = _plan_map(ax, v)
        ok = near >= 0
        if np.any(ok & ~np.isfinite(c[np.maximum(near, 0)])):
            # points of undefined curvature: grey under the (then transparent) colour map
            _show(ax, np.where(ok, 1.0, np.nan), extent, flip, cmap="gray", vmin=0.0, vmax=1.25)
        img = np.where(ok, c[np.maximum(near, 0)], np.nan)
        mappable = _show(ax, img, extent, flip, cmap=cmap, vmin=0.0, vmax=top)
    if colorbar:
        ax.figure.colorbar(
            mappable, ax=ax, label=CURVATURE_LABEL, shrink=0.6 if view == "3d" else 0.9
        )
    ax.set_title("Curvature map" if title is None else title)
    return ax
