"""Exact nearest points of a mostly flat surface, on a grid of columns over its plane.

A reference surface is queried once per frame of a sequence, for every valid
pixel, so its search structure is built once and read many times. The
reference points are binned into square columns over their least-squares
plane (a dense 2-D array of column starts, so a column is found in O(1)); a
query reads the columns around its own, ring by ring, until the nearest point
found is closer than anything outside the rings can be (every point of an
unread column lies at least the in-plane distance to the rings' border away:
projecting onto a plane never lengthens a distance). Distances are those of
the original coordinates, summed as a kd-tree sums them, so the nearest
points are the kd-tree's up to exact ties. Queries far off the surface (more
than ``MAX_RINGS`` columns, or whose nearest point found so far is too far to
settle within them) go to a kd-tree.
"""

from __future__ import annotations

import numba
import numpy as np

from .stats import bounds, pca_plane

__all__ = ["ColumnGrid", "MAX_RINGS", "POINTS_PER_COLUMN"]

#: Rings of columns read around a query before it is handed to the kd-tree.
MAX_RINGS = 8
#: Mean reference points per occupied column the column edge is chosen for.
POINTS_PER_COLUMN = 2.0
#: Columns at most, per reference point (a sparse cloud over a wide plane gets wider columns).
_COLUMNS_PER_POINT = 4.0


@numba.njit(cache=True)
def _nearest_task(
    t, queries, rows, origin, axes, lo0, lo1, edge, nx, ny, head, pts, slack, out
):  # pragma: no cover
    """One index ``t`` of :func:`_nearest`'s parallel loop."""
    i = rows[t]
    qx, qy, qz = queries[i, 0], queries[i, 1], queries[i, 2]
    dx, dy, dz = qx - origin[0], qy - origin[1], qz - origin[2]
    u = dx * axes[0, 0] + dy * axes[0, 1] + dz * axes[0, 2]
    v = dx * axes[1, 0] + dy * axes[1, 1] + dz * axes[1, 2]
    fx, fy = np.floor((u - lo0) / edge), np.floor((v - lo1) / edge)
    # far outside the grid: straight to the kd-tree (also keeps the casts in range)
    if not (-MAX_RINGS - 1.0 <= fx <= nx + MAX_RINGS and -MAX_RINGS - 1.0 <= fy <= ny + MAX_RINGS):
        out[t] = -1
        return
    cx, cy = np.int64(fx), np.int64(fy)
    best = np.inf
    found = -1
    settled = False
    for r in range(MAX_RINGS + 1):
        for gx in range(max(cx - r, 0), min(cx + r, nx - 1) + 1):
            edge_x = gx == cx - r or gx == cx + r
            step = 1 if edge_x else 2 * r  # inside the ring only its two ends in y are new
            gy = cy - r
            while gy <= cy + r:
                if 0 <= gy < ny:
                    col = gx * ny + gy
                    for j in range(head[col], head[col + 1]):
                        ex = qx - pts[j, 0]
                        ey = qy - pts[j, 1]
                        ez = qz - pts[j, 2]
                        d = ex * ex + ey * ey + ez * ez
                        if d < best:
                            best = d
                            found = j
                gy += step
        # in-plane distance from the query to the border of the rings read
        # (no columns beyond the grid's sides: nothing to bound there)
        g = np.inf
        if cx - r > 0:
            g = min(g, u - (lo0 + (cx - r) * edge))
        if cx + r < nx - 1:
            g = min(g, lo0 + (cx + r + 1) * edge - u)
        if cy - r > 0:
            g = min(g, v - (lo1 + (cy - r) * edge))
        if cy + r < ny - 1:
            g = min(g, lo1 + (cy + r + 1) * edge - v)
        g -= slack
        if found >= 0 and (g == np.inf or (g > 0.0 and best <= g * g)):  # inf: every column read
            settled = True
            break
        # the border moves out by one edge a ring: a query whose nearest point so far
        # would need more than MAX_RINGS rings to settle goes to the kd-tree now
        if found >= 0 and r + (np.sqrt(best) - g) / edge > MAX_RINGS:
            break
    out[t] = found if settled else -1


@numba.njit(parallel=True, cache=True)
def _nearest(
    queries, rows, origin, axes, lo0, lo1, edge, nx, ny, head, pts, slack, out
):  # pragma: no cover
    """Index (into ``pts``) of the nearest point of every ``queries[rows[t]]``; -1 if not
    settled within ``MAX_RINGS`` rings."""
    for t in numba.prange(rows.shape[0]):  # the body compiled once: see compiling.py
        _nearest_task(
            np.int64(t), queries, rows, origin, axes, lo0, lo1, edge, nx, ny, head, pts, slack, out
        )


def _columns(uv, lo, edge):
    """Column key of every point (row-major over the grid) and the grid's ``(nx, ny)``."""
    ij = np.floor((uv - lo) / edge).astype(np.int64)
    nx, ny = (int(x) + 1 for x in ij.max(axis=0))
    return ij[:, 0] * ny + ij[:, 1], nx, ny


def _column_edge(uv, lo, extent, m):
    """Column edge for ``POINTS_PER_COLUMN`` points per occupied column, at most
    ``_COLUMNS_PER_POINT`` columns per point."""
    span = float(extent.max())
    if span == 0.0:  # all points project to one spot
        return 1.0
    area = float(extent[0] * extent[1])
    edge = np.sqrt(POINTS_PER_COLUMN * area / m) if area > 0 else span * POINTS_PER_COLUMN / m
    edge = max(float(edge), 1e-9 * span)
    for _ in range(3):  # a surface filling part of its bounding box: narrower columns
        occupied = np.unique(_columns(uv, lo, edge)[0]).size
        narrower = edge * float(np.sqrt(POINTS_PER_COLUMN * occupied / m))
        if narrower >= 0.95 * edge:
            break
        edge = narrower
    while (extent[0] / edge + 2) * (extent[1] / edge + 2) > _COLUMNS_PER_POINT * m + 16:
        edge *= 1.5
    return edge


class ColumnGrid:
    """Nearest-point search over the points of a mostly flat surface (see the module notes)."""

    def __init__(self, points):
        pts = np.ascontiguousarray(points, dtype=np.float64)
        self.origin, _, self.axes = pca_plane(pts)
        self.axes = np.ascontiguousarray(self.axes)
        uv = (pts - self.origin) @ self.axes.T
        lo, hi = bounds(uv)
        extent = np.maximum(hi - lo, 0.0)
        edge = _column_edge(uv, lo, extent, len(pts))
        key, nx, ny = _columns(uv, lo, edge)
        order = np.argsort(key, kind="stable")
        head = np.zeros(nx * ny + 1, dtype=np.int64)
        np.cumsum(np.bincount(key, minlength=nx * ny), out=head[1:])
        self.order = order
        self.points = np.ascontiguousarray(pts[order])
        self.lo, self.edge, self.nx, self.ny, self.head = lo, edge, nx, ny, head
        # the in-plane coordinates of a query carry round-off of the offset from the origin
        self.slack = 1e-12 * (float(np.abs(self.points - self.origin).max()) + edge)
        self._tree = None

    def nearest(self, queries, rows):
        """Index (into the points given) of the point nearest to each ``queries[rows]`` (finite)."""
        q = np.ascontiguousarray(queries, dtype=np.float64)
        rows = np.asarray(rows, dtype=np.int64)
        found = np.empty(len(rows), dtype=np.int64)
        _nearest(
            q,
            rows,
            self.origin,
            self.axes,
            float(self.lo[0]),
            float(self.lo[1]),
            self.edge,
            self.nx,
            self.ny,
            self.head,
            self.points,
            self.slack,
            found,
        )
        far = np.flatnonzero(found < 0)
        if far.size:
            if self._tree is None:
                from scipy.spatial import cKDTree

                self._tree = cKDTree(self.points)
            found[far] = self._tree.query(q[rows[far]], k=1, workers=-1)[1]
        return self.order[found]
