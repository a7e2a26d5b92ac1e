"""The crease band given back to the surface it continues (:func:`~curvskel.core.surfaces.split_creases`).

The crease band is as wide as the crease probe's neighbourhoods (26 mm on a
camera frame of a table); around a pressing finger it holds most of the dent
the finger makes. Its points that continue the piece's largest face within
the noise, and do not stand in front of it, go back to that face.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .._kernels.graph import grow_in_place, mask_components
from .._kernels.stats import median
from .reference import Plane

__all__ = ["reclaim_band", "in_front", "RECLAIM_NEIGHBOURS", "RECLAIM_SUPPORT", "RECLAIM_SIGMAS"]

#: The crease band is as wide as the probe's neighbourhoods; its points are given back to the
#: face they continue (:func:`reclaim_band`): a band point within ``RECLAIM_SIGMAS`` noise
#: deviations of the plane of its ``RECLAIM_NEIGHBOURS`` nearest points (those already on one
#: face, at least ``RECLAIM_SUPPORT`` of them) joins that face.
RECLAIM_NEIGHBOURS = 16
RECLAIM_SUPPORT = 6
RECLAIM_SIGMAS = 3.0


def in_front(points, rest, plane: Plane, graph: sp.csr_matrix, limit: float) -> NDArray[np.bool_]:
    """The connected parts of ``rest`` whose median height over ``plane`` exceeds ``limit``."""
    raw = np.empty(len(rest), dtype=np.int32)
    n = mask_components(graph.indptr, graph.indices, graph.data, rest, raw)
    out = np.zeros(len(rest), dtype=bool)
    if n == 0:
        return out
    idx = np.flatnonzero(raw >= 0)
    order = idx[np.argsort(raw[idx], kind="stable")]
    starts = np.searchsorted(raw[order], np.arange(n + 1))
    h = plane.height(points[order])
    for c in range(n):
        part = slice(starts[c], starts[c + 1])
        if median(h[part]) > limit:
            out[order[part]] = True
    return out


def reclaim_band(
    points, band, owner, main: int, noise: float, graph: sp.csr_matrix, plane: Plane
) -> None:
    """Give the points of ``band`` that continue the piece's largest face (``owner == main``) to
    it, in place.

    Grown from the face's edges inwards, one layer at a time: a band point whose
    ``RECLAIM_NEIGHBOURS`` nearest points (of the band and the faces beside it) include at
    least ``RECLAIM_SUPPORT`` of the face, and lies within ``RECLAIM_SIGMAS`` deviations of the
    ``noise`` of their plane, joins it. Only the largest face, the surface objects stand on or
    press: a smaller face (a box's, seen at a grazing angle) may hold a few points past its
    crease, and growing from them would carry it round the edge. And only the points not in
    front of it (:func:`_not_in_front`): a chain of planes, each fitted to the points the
    last one took, turns a little at each step and could climb a box's side.

    A smooth surface continues its plane from point to point (a dent of curvature k departs
    from its 16-point plane by about k s^2 / 2, a fraction of the noise at a camera's spacing
    s); across a crease the next point lies off it by its distance from the crease times the
    turn's tangent, so the face creeps at most a point or two past a crease of 45 degrees or
    more (given back by :func:`_unclaim_creep`), and a finger stays apart from the dent it
    presses."""
    band_idx = np.flatnonzero(band)
    if band_idx.size == 0:
        return
    near = band.copy()  # the band and the faces' points within a few steps of it
    reach = int(np.ceil(np.sqrt(RECLAIM_NEIGHBOURS)))
    grow_in_place(graph.indptr, graph.indices, near, reach)
    ctx = np.flatnonzero(near)
    k = min(RECLAIM_NEIGHBOURS + 1, ctx.size)
    if k < RECLAIM_SUPPORT + 1:
        return
    _, nbr = cKDTree(points[ctx]).query(points[band_idx], k=k)
    nbr = nbr[:, 1:]  # the point itself first
    lab = owner[ctx]
    at = np.searchsorted(ctx, band_idx)  # band points' positions in ctx
    limit = RECLAIM_SIGMAS * noise
    todo = np.flatnonzero(_not_in_front(points, band_idx, ctx[lab == main], plane, limit))
    while todo.size:
        w = lab[nbr[todo]] == main
        ready = w.sum(axis=1) >= RECLAIM_SUPPORT
        if not ready.any():
            break
        rows, w = todo[ready], w[ready].astype(np.float64)
        p = points[ctx[nbr[rows]]]
        centre = (w[:, :, None] * p).sum(axis=1) / w.sum(axis=1)[:, None]
        d = (p - centre[:, None, :]) * w[:, :, None]
        _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", d, p - centre[:, None, :]))
        off = np.abs(np.einsum("ni,ni->n", points[band_idx[rows]] - centre, vecs[:, :, 0]))
        fits = off <= limit
        if not fits.any():
            break
        lab[at[rows[fits]]] = main
        todo = todo[~np.isin(todo, rows[fits])]
    owner[band_idx] = lab[at]
    _unclaim_creep(owner, band_idx, graph, limit)


def _not_in_front(points, idx, face_idx, plane: Plane, limit: float) -> NDArray[np.bool_]:
    """Whether each point ``idx`` stands at most ``limit`` above (towards the sensor, over the
    face's ``plane``) the highest of the ``RECLAIM_NEIGHBOURS`` points of the face ``face_idx``
    nearest to it: a dent and a curved face's own band lie within the range of the face around
    them, an object standing on it rises above."""
    k = min(RECLAIM_NEIGHBOURS, face_idx.size)
    if k < RECLAIM_SUPPORT:
        return np.zeros(idx.size, dtype=bool)
    _, nbr = cKDTree(points[face_idx]).query(points[idx], k=k)
    around = plane.height(points[face_idx])[nbr.reshape(idx.size, k)].max(axis=1)
    return plane.height(points[idx]) <= around + limit


def _unclaim_creep(owner, band_idx, graph: sp.csr_matrix, limit: float) -> None:
    """Give back to the band the reclaimed points within the creep of a crease, in place.

    Past a crease of ``CREASE_TURN_DEG`` the surface leaves a face's plane by at least one
    spacing per step, so the growth may run ``limit / spacing`` steps past it: the reclaimed
    points that many steps or fewer from a point of another face or of what is left of the
    band go back to the band, and a face ends where its surface did."""
    edges = graph.data[graph.data > 0]
    if edges.size == 0:
        return
    steps = max(1, int(np.ceil(limit / median(edges))))
    rows = np.repeat(np.arange(graph.shape[0]), np.diff(graph.indptr))
    inside = owner[rows] >= 0
    differs = owner[rows] != owner[graph.indices]
    border = np.zeros(len(owner), dtype=bool)
    border[rows[differs & inside]] = True
    border[owner < 0] = False
    if steps > 1:
        grow_in_place(graph.indptr, graph.indices, border, steps - 1)
    back = band_idx[border[band_idx]]
    owner[back] = -1
