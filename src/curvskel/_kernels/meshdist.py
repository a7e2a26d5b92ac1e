"""Exact point-to-triangle-mesh distances, signed by angle-weighted pseudo-normals.

For every query the nearest point of the mesh is found exactly (not on a
sample of it): the candidates are the triangles whose centroid lies within
``d + r`` of the query, ``d`` the distance to the nearest centroid (an upper
bound of the distance to the surface, a centroid being on its triangle) and
``r`` the largest centroid-to-vertex distance of the mesh; each candidate's
nearest point is Ericson's closed-form region test (vertex, edge or face
Voronoi region) [1]_. The sign is that of the offset along the
angle-weighted pseudo-normal of the feature the nearest point lies on, the
face normal inside a face, the sum of the two face normals on an edge and
the angle-weighted mean at a vertex, which is exact for a closed, consistently
wound mesh whatever its dihedral angles [2]_.

References
----------
.. [1] C. Ericson, *Real-Time Collision Detection*, Morgan Kaufmann, 2005,
   section 5.1.5, "Closest point on triangle to point".
.. [2] J. A. Bærentzen and H. Aanæs, "Signed distance computation using the
   angle weighted pseudonormal", IEEE Transactions on Visualization and
   Computer Graphics 11(3), 243-253, 2005. https://doi.org/10.1109/TVCG.2005.49
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

__all__ = ["MeshQuery", "FACE", "EDGE", "VERTEX"]

#: Region codes of :meth:`MeshQuery.closest`: inside a face, on edge k (k = 0:
#: vertices 0-1, 1: 1-2, 2: 2-0), on vertex k.
FACE, EDGE, VERTEX = 0, 1, 4
_FIRST_K = 16
_RADIUS_CLASS = 4.0


@numba.njit(cache=True)
def _closest_on_triangle(p, a, b, c):  # pragma: no cover - compiled
    """Nearest point of triangle abc to p and its region code (Ericson 2005, 5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = ab @ ap
    d2 = ac @ ap
    if d1 <= 0.0 and d2 <= 0.0:
        return a, VERTEX + 0
    bp = p - b
    d3 = ab @ bp
    d4 = ac @ bp
    if d3 >= 0.0 and d4 <= d3:
        return b, VERTEX + 1
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        return a + (d1 / (d1 - d3)) * ab, EDGE + 0
    cp = p - c
    d5 = ab @ cp
    d6 = ac @ cp
    if d6 >= 0.0 and d5 <= d6:
        return c, VERTEX + 2
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        return a + (d2 / (d2 - d6)) * ac, EDGE + 2
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        return b + ((d4 - d3) / ((d4 - d3) + (d5 - d6))) * (c - b), EDGE + 1
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom), FACE


@numba.njit(cache=True)
def _closest_task(
    i,
    queries,
    rows,
    cand,
    cand_dist,
    tri_index,
    tri,
    tri_radius,
    best,
    out_point,
    out_tri,
    out_region,
):  # pragma: no cover - compiled
    """One index ``i`` of :func:`_closest`'s parallel loop."""
    row = rows[i]
    p = queries[row]
    for j in range(cand.shape[1]):
        t = tri_index[cand[i, j]]
        # no point of triangle t is nearer than its centroid distance less its radius
        lower = cand_dist[i, j] - tri_radius[t]
        if lower > 0.0 and lower * lower >= best[row]:
            continue
        q, region = _closest_on_triangle(p, tri[t, 0], tri[t, 1], tri[t, 2])
        e = p - q
        d = e @ e
        if d < best[row]:
            best[row] = d
            out_point[row] = q
            out_tri[row] = t
            out_region[row] = region


@numba.njit(parallel=True, cache=True)
def _closest(
    queries, rows, cand, cand_dist, tri_index, tri, tri_radius, best, out_point, out_tri, out_region
):  # pragma: no cover - compiled
    """Update the nearest point of every ``queries[rows[i]]`` with candidates ``cand[i]``
    (indices into ``tri_index``, at centroid distances ``cand_dist[i]``)."""
    for i in numba.prange(rows.shape[0]):  # the body compiled once: see compiling.py
        _closest_task(
            np.int64(i),
            queries,
            rows,
            cand,
            cand_dist,
            tri_index,
            tri,
            tri_radius,
            best,
            out_point,
            out_tri,
            out_region,
        )


class MeshQuery:
    """Nearest points, signed distances and normals of a triangle mesh, built once.

    Parameters
    ----------
    vertices : (V, 3) array_like of float
    faces : (F, 3) array_like of int
        Triangles, wound so that the right-hand normal points outwards.

    Attributes
    ----------
    face_normals : (F, 3) ndarray of float64
    boundary_edge : (F, 3) ndarray of bool
        Whether edge k of a face (0: vertices 0-1, 1: 1-2, 2: 2-0) belongs to
        no other face: the open border of the surface.
    boundary_vertex : (V,) ndarray of bool
    """

    def __init__(self, vertices, faces):
        v = np.ascontiguousarray(vertices, dtype=np.float64)
        f = np.ascontiguousarray(faces, dtype=np.int64)
        self.vertices, self.faces = v, f
        self.triangles = np.ascontiguousarray(v[f])  # (F, 3, 3)
        e1 = self.triangles[:, 1] - self.triangles[:, 0]
        e2 = self.triangles[:, 2] - self.triangles[:, 0]
        n = np.cross(e1, e2)
        area2 = np.linalg.norm(n, axis=1)
        self.face_normals = n / np.where(area2 > 0, area2, 1.0)[:, None]
        self.face_areas = 0.5 * area2
        self.centroids = self.triangles.mean(axis=1)
        self.tri_radius = np.linalg.norm(self.triangles - self.centroids[:, None, :], axis=2).max(
            axis=1
        )
        # triangles in classes of radius (factors of 4), one kd-tree each: a few long
        # triangles (a flange, a CAD face) then do not widen every query's candidate ball
        cls = np.floor(
            np.log(np.maximum(self.tri_radius, 1e-300) / max(self.tri_radius.min(), 1e-300))
            / np.log(_RADIUS_CLASS)
        ).astype(np.int64)
        self._classes = []
        for c in np.unique(cls):
            members = np.flatnonzero(cls == c)
            self._classes.append(
                (members, cKDTree(self.centroids[members]), float(self.tri_radius[members].max()))
            )
        # edges as sorted vertex pairs: edge k of a face joins its vertices k and k+1
        pairs = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
        key = np.sort(pairs, axis=1)
        _, edge_id, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        edge_id = edge_id.reshape(-1)
        self.boundary_edge = (counts[edge_id] == 1).reshape(-1, 3)
        self.boundary_vertex = np.zeros(len(v), dtype=bool)
        self.boundary_vertex[pairs[(counts[edge_id] == 1)].ravel()] = True
        # angle-weighted pseudo-normals: edges (sum of the faces'), vertices (angle-weighted)
        edge_normal = np.zeros((len(counts), 3))
        np.add.at(edge_normal, edge_id, np.repeat(self.face_normals, 3, axis=0))
        self._edge_normal = edge_normal[edge_id].reshape(-1, 3, 3)  # (F, edge k, xyz)
        angles = np.empty((len(f), 3))
        for k in range(3):
            a = self.triangles[:, (k + 1) % 3] - self.triangles[:, k]
            b = self.triangles[:, (k + 2) % 3] - self.triangles[:, k]
            cos = (a * b).sum(axis=1) / np.maximum(
                np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-300
            )
            angles[:, k] = np.arccos(np.clip(cos, -1.0, 1.0))
        vertex_normal = np.zeros_like(v)
        np.add.at(
            vertex_normal,
            f.ravel(),
            (angles[:, :, None] * self.face_normals[:, None, :]).reshape(-1, 3),
        )
        self._vertex_normal = vertex_normal

    @property
    def extent(self) -> float:
        return float(np.ptp(self.vertices, axis=0).max())

    def closest(self, points):
        """The nearest mesh point of every query.

        Returns
        -------
        point : (N, 3) ndarray of float64
        triangle : (N,) ndarray of int64
        region : (N,) ndarray of int8
            ``FACE``, ``EDGE + k`` or ``VERTEX + k``.
        """
        q = np.ascontiguousarray(points, dtype=np.float64)
        n = len(q)
        point = np.empty((n, 3))
        tri = np.zeros(n, dtype=np.int64)
        region = np.zeros(n, dtype=np.int8)
        if n == 0:
            return point, tri, region
        # an upper bound of each query's distance to the surface: its nearest centroid's
        upper = np.full(n, np.inf)
        for _, tree, _ in self._classes:
            upper = np.minimum(upper, tree.query(q, k=1, workers=-1)[0])
        best = np.full(n, np.inf)
        for members, tree, rmax in self._classes:
            bound = upper + rmax
            todo = np.arange(n)
            k = min(_FIRST_K, len(members))
            while todo.size:
                dist, cand = tree.query(q[todo], k=k, workers=-1)
                dist, cand = dist.reshape(len(todo), -1), cand.reshape(len(todo), -1)
                # every triangle that can be nearest is among the k when the k-th is beyond the bound
                done = (dist[:, -1] > bound[todo]) | (k >= len(members))
                if done.any():
                    _closest(
                        q,
                        todo[done],
                        np.ascontiguousarray(cand[done]),
                        np.ascontiguousarray(dist[done]),
                        members,
                        self.triangles,
                        self.tri_radius,
                        best,
                        point,
                        tri,
                        region,
                    )
                todo = todo[~done]
                k = min(4 * k, len(members))
        return point, tri, region

    def pseudo_normals(self, triangle, region) -> NDArray[np.float64]:
        """Unit angle-weighted pseudo-normal of the feature (face, edge, vertex) of each nearest point."""
        out = self.face_normals[triangle].copy()
        on_edge = (region >= EDGE) & (region < VERTEX)
        out[on_edge] = self._edge_normal[triangle[on_edge], region[on_edge] - EDGE]
        on_vertex = region >= VERTEX
        out[on_vertex] = self._vertex_normal[
            self.faces[triangle[on_vertex], region[on_vertex] - VERTEX]
        ]
        norm = np.linalg.norm(out, axis=1)
        return out / np.where(norm > 0, norm, 1.0)[:, None]

    def on_boundary(self, triangle, region) -> NDArray[np.bool_]:
        """Whether each nearest point lies on the mesh's open border (a border edge or vertex)."""
        out = np.zeros(len(triangle), dtype=bool)
        on_edge = (region >= EDGE) & (region < VERTEX)
        out[on_edge] = self.boundary_edge[triangle[on_edge], region[on_edge] - EDGE]
        on_vertex = region >= VERTEX
        out[on_vertex] = self.boundary_vertex[
            self.faces[triangle[on_vertex], region[on_vertex] - VERTEX]
        ]
        return out

    def signed_distance(self, points):
        """Signed distance to the mesh, the nearest points, their normals, and which lie beyond its border.

        Returns
        -------
        distance : (N,) ndarray of float64
            ``|p - q|`` signed by the pseudo-normal at ``q`` (positive outside).
        point : (N, 3) ndarray of float64
        normal : (N, 3) ndarray of float64
            The pseudo-normal at the nearest point (the face normal inside a face).
        outside : (N,) ndarray of bool
            The nearest point is on the open border and the offset is more
            sideways than along the normal there (the query is beyond the
            mesh's edge, not over it).
        """
        p = np.ascontiguousarray(points, dtype=np.float64)
        q, tri, region = self.closest(p)
        e = p - q
        normal = self.pseudo_normals(tri, region)
        along = (e * normal).sum(axis=1)
        dist = np.linalg.norm(e, axis=1)
        sideways = np.sqrt(np.maximum(dist * dist - along * along, 0.0))
        outside = self.on_boundary(tri, region) & (sideways > np.abs(along))
        return np.where(along < 0, -dist, dist), q, normal, outside
