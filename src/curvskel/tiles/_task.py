"""One tile's task: its window of the survey analysed with the plan, grown until what it owns is whole."""

from __future__ import annotations

import numpy as np

from .._kernels.compiling import method_clock
from ..core.footprint import SMOOTHING_PASSES
from ..core.pipeline import MIN_CLOUD_POINTS, analyze
from ._cut import TileGrid, read_window
from ._epochs import tile_reference

__all__ = ["tile_halo", "analyze_tile", "REACH_RADII", "RING_RADII"]

#: What a footprint's measurement reads beyond the footprint, in curvature radii of the
#: scale that measured it: the reference ring at graph distance (r, 2r] and one radius more
#: for the curvature candidate widened by r.
REACH_RADII = 3.0
#: How far beyond its footprint a deformation's own points reach, in radii of its scale
#: (its curvature candidate and reference ring): a neighbour measured wrongly can change it
#: only by claiming or merging points within this.
RING_RADII = 2.0


def tile_halo(plan) -> float:
    """The halo of every tile: the plan's curvature support (the coarsest radius and
    its voxel) plus the footprint's reach (``REACH_RADII`` first-scale radii and the
    height smoothing's graph rings). A deformation that needs more (a wide one, or
    one measured at a coarser scale, reaching past it) grows its window."""
    return float(_margin(plan, plan.scale.radius))


def _margin(plan, radius: float) -> float:
    """How far beyond its footprint a deformation measured at ``radius`` reads points."""
    return plan.support + REACH_RADII * radius + 2 * SMOOTHING_PASSES * plan.leaf


def _boxes(analysis, plan):
    """Each deformation's XY boxes ``(x0, y0, x1, y1)``: its footprint grown by what its
    measurement reads (``_margin``), and grown by where its points could be claimed by
    another (its candidate, widened by its radius, and its reference ring: ``RING_RADII``)."""
    pts = analysis.cloud.points
    reads, claims = [], []
    for d in analysis.deformations:
        xy = pts[d.region.indices, :2]
        r = d.region.radius if np.isfinite(d.region.radius) else plan.scale.radius
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        m = _margin(plan, r)
        reads.append((lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m))
        m = RING_RADII * r
        claims.append((lo[0] - m, lo[1] - m, hi[0] + m, hi[1] + m))
    return reads, claims


def _overlap(a, b) -> bool:
    return a[0] <= b[2] and b[0] <= a[2] and a[1] <= b[3] and b[1] <= a[3]


def _cut_sides(box, rect, grid: TileGrid) -> list[int]:
    """The sides of the window ``rect`` (0 left, 1 bottom, 2 right, 3 top) that ``box`` reaches
    past, but for the survey's own border."""
    x0, y0, x1, y1 = rect
    lo, hi = grid.lo, grid.hi
    return [
        s
        for s, cut in enumerate(
            (
                box[0] < x0 and x0 > lo[0],
                box[1] < y0 and y0 > lo[1],
                box[2] >= x1 and x1 <= hi[0],
                box[3] >= y1 and y1 <= hi[1],
            )
        )
        if cut
    ]


def _owned(analysis, gid, grid: TileGrid, i: int, j: int):
    pts = analysis.cloud.points
    crit = np.array([d.region.critical for d in analysis.deformations], dtype=np.int64)
    if crit.size == 0:
        return np.zeros(0, dtype=bool)
    ci, cj = grid.cells(pts[crit, :2])
    return (ci == i) & (cj == j)


def analyze_tile(
    cells, grid: TileGrid, i: int, j: int, plan, options: dict, points=None, reference=None
) -> dict:
    """Analyse tile ``(i, j)``: its square and a halo of ``tile_halo(plan)``, read from the
    cut survey in ``cells``, with ``analyze(..., plan=plan, **options)``.

    A deformation is this tile's when its critical point is. When the box a
    deformation's measurement reads (its footprint grown by ``_margin``) reaches
    past a side of the window that is not the survey's border, and that
    deformation is this tile's or its box meets one of this tile's footprints
    grown by ``RING_RADII`` radii (a cut neighbour could claim or merge its
    points), the window grows by one halo on each
    side so reached and the tile is analysed again, until none is (at the
    latest when the window is the whole survey): no deformation is cut.

    Returns
    -------
    dict
        ``tile``, ``window`` (the rectangle analysed last), ``n_points`` (its
        points), ``n_core`` (the tile's own), ``grown`` (times the window grew),
        ``deformations`` (the owned ones' ``analysis.json`` entries, indices into
        the survey, plus ``footprint``: their points), ``seconds``; ``error`` when the
        window could not be analysed (``analyze``'s one-line ValueError); with ``points``
        (a folder), ``max_curvature``: the largest curvature of the tile's own points, whose
        per-point results are written there (:func:`~curvskel.tiles._points.write_tile_points`).
        With ``reference`` (``{"cells", "settings", "source"}``: a second epoch cut into the same
        cells), the window is analysed against it (:func:`~curvskel.tiles._epochs.tile_reference`)
        and the per-point measurements are written with the rest.
    """
    t0 = method_clock()
    halo = tile_halo(plan)
    core = grid.core(i, j)
    pad = [halo] * 4  # left, bottom, right, top
    grown = 0
    while True:
        rect = (core[0] - pad[0], core[1] - pad[1], core[2] + pad[2], core[3] + pad[3])
        pts, gid = read_window(cells, grid, rect)
        ci, cj = grid.cells(pts[:, :2]) if len(pts) else (np.zeros(0, int), np.zeros(0, int))
        core_mask = (ci == i) & (cj == j)
        n_core = int(np.count_nonzero(core_mask))
        measured = None if reference is None else dict.fromkeys(_measured(reference))
        if n_core == 0 or len(pts) < MIN_CLOUD_POINTS:
            top = _points(points, i, j, pts, gid, core_mask, None, plan, measured)
            return _record(i, j, rect, len(pts), n_core, grown, [], t0, top=top)
        try:
            if (
                reference is not None
            ):  # measured per point; the deformations are the curvature's (see _epochs)
                _, measured = tile_reference(
                    reference["cells"],
                    grid,
                    rect,
                    pts,
                    plan,
                    reference["settings"],
                    reference.get("source"),
                )
            analysis = analyze(pts, plan=plan, **options)
        except (
            ValueError
        ) as exc:  # a window of stray points (no neighbourhood fits a plane): said, not fatal
            top = _points(points, i, j, pts, gid, core_mask, None, plan, measured)
            return _record(i, j, rect, len(pts), n_core, grown, [], t0, error=str(exc), top=top)
        owned = _owned(analysis, gid, grid, i, j)
        reads, claims = _boxes(analysis, plan)
        mine = np.flatnonzero(owned)
        sides = set()
        for k, b in enumerate(reads):
            cut = _cut_sides(b, rect, grid)
            if cut and (owned[k] or any(_overlap(b, claims[m]) for m in mine)):
                sides.update(cut)
        if not sides:
            break
        for side in sides:
            pad[side] += halo
        grown += 1
    from ..core.outline import deformation_outline
    from ..io._outlines import outline_feature

    pts_all = analysis.cloud.points
    units = analysis.cloud.units
    spacing = float(analysis.parameters["spacing"])
    found = []
    for k in mine.tolist():
        d = analysis.deformations[k]
        entry = d.to_dict()
        # its outline, traced on the window's points (the footprint and 3 spacings around it: inside it)
        entry["feature"] = outline_feature(
            d,
            deformation_outline(
                pts_all,
                d.region.indices,
                d.region.plane,
                spacing,
                valid=analysis.cloud.valid,
                id=d.id,
            ),
            units,
        )
        entry["critical_point"]["index"] = int(gid[d.region.critical])
        entry["seed_index"] = int(gid[d.region.seed_index])
        entry["boundary_indices"] = gid[d.region.boundary_indices].tolist()
        entry["footprint"] = gid[d.region.indices].tolist()
        for path in entry["paths"]:
            path["indices"] = gid[np.asarray(path["indices"], dtype=np.int64)].tolist()
        entry["tile"] = [i, j]
        if measured is not None:
            entry["change"] = _change(measured, d.region.indices)
        found.append(entry)
    top = _points(points, i, j, pts, gid, core_mask, analysis, plan, measured)
    rec = _record(i, j, rect, len(pts), n_core, grown, found, t0, top=top)
    # What the window was analysed with (the survey report's)
    rec["parameters"] = analysis.parameters
    return rec


def _change(measured: dict, members) -> dict:
    """What the comparison with the other epoch measured over a deformation's footprint."""
    d = np.asarray(measured["displacement"])[members]
    ok = np.isfinite(d)
    out = {
        "displacement_median": float(np.median(d[ok])) if ok.any() else None,
        "displacement_min": float(d[ok].min()) if ok.any() else None,
        "displacement_max": float(d[ok].max()) if ok.any() else None,
        "measured_fraction": float(ok.mean()) if len(d) else 0.0,
    }
    if "significant" in measured:
        out["significant_fraction"] = (
            float(np.asarray(measured["significant"])[members].mean()) if len(d) else 0.0
        )
    return out


def _measured(reference) -> list:
    """The per-point measurements a comparison with ``reference`` gives."""
    if reference["settings"]["distance"] == "m3c2":
        return ["displacement", "m3c2_distance", "lod95", "significant"]
    return ["displacement"]


def _points(folder, i, j, pts, gid, core_mask, analysis, plan, measured=None):
    """The tile's own points' results written into ``folder`` (when given): their largest curvature."""
    if folder is None:
        return None
    from ._points import write_tile_points

    return write_tile_points(folder, i, j, pts, gid, core_mask, analysis, plan.plane, measured)


def _record(i, j, rect, n_points, n_core, grown, found, t0, error=None, top=None) -> dict:
    rec = {
        "tile": [i, j],
        "window": [float(v) for v in rect],
        "n_points": int(n_points),
        "n_core": int(n_core),
        "grown": int(grown),
        "deformations": found,
        "seconds": method_clock() - t0,
    }
    if top is not None:
        rec["max_curvature"] = top
    if error is not None:
        rec["error"] = error
    return rec
