"""The scene split into smooth surfaces, before any deformation is sought.

A robot's camera sees the table, the floor beyond it, boxes on the table, the
pressing finger and stray points. One histogram, one noise estimate and one
scale for all of them lose the dent on the table (the floor sets the scale,
box edges set the threshold) and report objects as deformations. So the scene
is cut into **surfaces** first, and each is analysed on its own points, with
its own spacing, noise, scale and thresholds:

- **Depth jumps** cut the adjacency graph (pixels: an edge longer than
  ``JUMP_EDGE_RATIO`` local spacings, :func:`~curvskel.core.adjacency.adjacency_grid`;
  unstructured clouds: the octree graph, whose leaf keeps a sampled surface in
  one piece, :func:`~curvskel.core.adjacency.adjacency_connected`). Its
  connected pieces are the candidate surfaces.
- **Outliers** are the pieces smaller than the smallest deformation
  (``min_points``) that do not lie below the largest surface: isolated points,
  flying pixels and stray clusters off every surface, as statistical outlier
  removal finds them. They are left out of every statistic and counted. A small
  piece below the surface (a pothole's floor cut off by its steep walls) joins it.
- **Creases** (a box's edges, where it stands on the table) split a piece where
  the surface turns by more than ``CREASE_TURN_DEG`` within one neighbourhood of
  the analysis scale: there the surface variation exceeds that of a disc folded
  by that angle (:func:`fold_curvature`) plus what the noise alone gives at that
  scale (:math:`2\\sigma^2/r^2`). A smooth dent, a cap or a pothole with smooth
  walls turns by less within one neighbourhood, so it stays inside its surface.
  The crease band is as wide as those neighbourhoods, and around a pressing finger
  it holds most of the dent: its points that continue the largest face within the
  noise, and do not stand in front of it, go back to that face; the rest is a
  border, on no surface (:func:`~curvskel.core._band.reclaim_band`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._kernels.graph import grow_in_place, mask_components
from .._kernels.pixelgraph import _edge_ratios
from .._kernels.stats import median
from ..cloud import PointCloud
from ._band import RECLAIM_SIGMAS, in_front, reclaim_band
from .adjacency import JUMP_EDGE_RATIO, adjacency_connected, adjacency_grid
from .neighbors import point_spacing
from .plan import LEAF_SPACINGS
from .reference import Plane, fit_plane

__all__ = [
    "Surface",
    "ScenePieces",
    "scene_pieces",
    "split_creases",
    "fold_curvature",
    "fine_grid",
    "probe_step",
    "crease_curvature",
    "SURFACE_MIN_FACTOR",
    "CREASE_TURN_DEG",
    "join_coplanar",
    "face_plane",
]

#: A surface is analysed when it has at least this many times ``min_points`` points: room
#: for the smallest deformation and the ring of surface around it that its depth is measured from.
SURFACE_MIN_FACTOR = 10
#: A turn of the surface normal by more than this within one neighbourhood is a crease: the
#: edges of boxes and cans (90 degrees) are; smooth dents and caps, whose walls turn over
#: several neighbourhoods, are not.
CREASE_TURN_DEG = 45.0
#: Graph steps the crease band is widened by.
CREASE_GROWTH = 1
#: Two pieces are one surface (cut apart by a shadow or an occluder) when their planes' normals
#: agree within this angle and each lies on the other's plane within COPLANAR_SIGMAS robust
#: deviations of its residual.
COPLANAR_DEG = 3.0
COPLANAR_SIGMAS = 3.0
#: A frame is probed for creases on a coarser pixel grid that keeps at least this many
#: pixels a side, with a step of at most ``MAX_PROBE_STEP`` (:func:`probe_step`).
COARSE_PROBE_MIN_SIDE = 60
MAX_PROBE_STEP = 2
_FOLD_SAMPLES = 4096
_EDGE_SAMPLE_STEP = 7  # every 7th pixel edge for a frame's typical spacing
_PLANE_SAMPLE = 2000


@dataclass(frozen=True)
class Surface:
    """One smooth surface of the scene.

    Attributes
    ----------
    id : int
        Its number (``Analysis.surface`` holds it per point).
    n_points : int
        Its points.
    area : float
        About ``n_points`` times its spacing squared (in the cloud's units squared).
    plane : Plane or None
        Its base plane (None for a surface too degenerate to fit one).
    noise : float or None
        The noise measured on it (None where it was not analysed).
    radius : float or None
        The curvature scale it was analysed at (its neighbourhoods' reach).
    seed_threshold : float or None
        Its seed threshold.
    n_deformations : int
        Deformations found on it.
    peak_curvature : float or None
        Its largest curvature (against ``seed_threshold``: how near a seed it came).
    excluded : str or None
        Why it was not analysed (``"too_small"``, ``"not_selected"``), None if it was.
    base : str or None
        What its heights are over: ``"plane"``, or ``"quadric"`` where it is curved (a can, a
        pipe: :mod:`curvskel.core._base`); None where it was not analysed.
    """

    id: int
    n_points: int
    area: float
    plane: Plane | None
    noise: float | None = None
    radius: float | None = None
    seed_threshold: float | None = None
    n_deformations: int = 0
    excluded: str | None = None
    peak_curvature: float | None = None
    base: str | None = None

    def to_dict(self, units: str) -> dict:
        return {
            "id": self.id,
            "n_points": self.n_points,
            "area": {"value": self.area, "unit": f"{units}^2"},
            "plane": None if self.plane is None else self.plane.to_dict(),
            "noise": None if self.noise is None else {"value": self.noise, "unit": units},
            "radius": None if self.radius is None else {"value": self.radius, "unit": units},
            "seed_threshold": self.seed_threshold,
            "peak_curvature": self.peak_curvature,
            "n_deformations": self.n_deformations,
            "excluded": self.excluded,
            "base": self.base,
        }


@dataclass(frozen=True, eq=False)
class ScenePieces:
    """The connected pieces of a scene's adjacency graph (depth jumps cut).

    Attributes
    ----------
    labels : (N,) ndarray of int32
        Piece per point, numbered by size (0 the largest); -1 for invalid
        points and outliers.
    sizes : (P,) ndarray of int64
        Points per piece.
    n_outliers : int
        Valid points in pieces smaller than ``min_points``.
    graph : scipy.sparse.csr_matrix
        The adjacency graph the pieces are the components of.
    spacing : float
        The cloud's mean point spacing (an organized frame's: its median pixel edge).
    """

    labels: NDArray[np.int32]
    sizes: NDArray[np.int64]
    n_outliers: int
    graph: sp.csr_matrix
    spacing: float


def scene_pieces(cloud: PointCloud, *, min_points: int, rng=0) -> ScenePieces:
    """The scene's pieces separated by depth jumps, and its outliers.

    Parameters
    ----------
    cloud : PointCloud
    min_points : int
        The smallest deformation: a piece with fewer points is outliers.
    rng : int, optional
        Seed of the spacing's sample.

    Returns
    -------
    ScenePieces
    """
    pts, valid = cloud.points, cloud.valid
    some = None if cloud.n_valid == cloud.n_points else valid
    if cloud.shape is not None:
        graph = adjacency_grid(pts, cloud.shape, valid=valid)
        spacing = float(np.median(graph.data[::_EDGE_SAMPLE_STEP])) if graph.nnz else 0.0
        if cloud.viewpoint is not None:
            graph = _cut_range_jumps(graph, pts, cloud.viewpoint, cloud.shape[1])
    else:
        spacing = point_spacing(pts, valid=some, rng=rng, shape=cloud.shape)
        graph = adjacency_connected(pts, LEAF_SPACINGS * spacing, valid=some, lengths=False).graph
    raw = np.empty(cloud.n_points, dtype=np.int32)
    n = mask_components(graph.indptr, graph.indices, graph.data, valid, raw)
    sizes = np.bincount(raw[raw >= 0], minlength=n)
    order = np.argsort(-sizes, kind="stable")
    if n > 1 and sizes[order[0]] >= min_points:
        _join_sunken(cloud, raw, sizes, order[0], min_points)
    kept = order[sizes[order] >= min_points]
    rank = np.full(n + 1, -1, dtype=np.int32)  # the last entry maps -1 (invalid) to -1
    rank[kept] = np.arange(kept.size, dtype=np.int32)
    labels = rank[raw]
    n_out = int(np.count_nonzero(valid & (labels < 0)))
    return ScenePieces(labels, sizes[kept].astype(np.int64), n_out, graph, spacing)


def _join_sunken(cloud: PointCloud, raw, sizes, largest: int, min_points: int) -> None:
    """Small pieces of an organized frame next to the largest one (and no other) and below its plane join it
    (``raw`` and ``sizes`` changed in place): the floor of a pothole seen through its steep
    walls is cut off by depth jumps, and is the deformation, not outliers. Flying pixels and
    stray points lie in front."""
    small = np.flatnonzero((sizes > 0) & (sizes < min_points))
    if small.size == 0 or not cloud.organized:  # an octree's leaf grows until a pothole is joined
        return
    # next to the largest piece and to no other surface: a pothole's floor is enclosed by its
    # road, flying pixels at a table's edge touch the floor beyond it too
    other = (raw >= 0) & (raw != largest) & (sizes[np.maximum(raw, 0)] >= min_points)
    small = small[
        np.isin(small, _pixel_neighbours_of(raw, cloud.shape, largest))
        & ~np.isin(small, _pixel_neighbours_of(raw, cloud.shape, other))
    ]
    plane = face_plane(cloud, np.flatnonzero(raw == largest))
    if plane is None:
        return
    at = np.flatnonzero(np.isin(raw, small))
    h = plane.height(cloud.points[at])
    total = np.bincount(raw[at], weights=h, minlength=len(sizes))
    sunken = small[total[small] < 0]  # the piece's mean height: below the surface
    join = at[np.isin(raw[at], sunken)]
    raw[join] = largest
    sizes[largest] += join.size
    sizes[sunken] = 0


def _pixel_neighbours_of(raw, shape, piece) -> NDArray[np.int64]:
    """The labels of ``raw`` found in the 8 pixels around the pixels of ``piece`` (a label, or
    a mask of pixels)."""
    grid = raw.reshape(shape)
    inside = np.pad(grid == piece if np.ndim(piece) == 0 else np.asarray(piece).reshape(shape), 1)
    near = np.zeros(shape, dtype=bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            near |= inside[1 + dr : 1 + dr + shape[0], 1 + dc : 1 + dc + shape[1]]
    return np.unique(grid[near])


def _cut_range_jumps(graph: sp.csr_matrix, pts, viewpoint, width: int) -> sp.csr_matrix:
    """``graph`` without the edges longer than ``JUMP_EDGE_RATIO`` pixel footprints at their
    range: the sensor's angular pitch (the median of length over range and pixel step) times
    the nearer point's range, times the pixel step. Around silhouettes the pixels left between
    a foreground and the background have their neighbours across the jump, so their own
    spacing (which :func:`~curvskel.core.adjacency.adjacency_grid` compares with) is the jump."""
    ranges = np.linalg.norm(pts - viewpoint, axis=1)
    ratios = np.empty(graph.nnz)
    _edge_ratios(graph.indptr, graph.indices, graph.data, ranges, width, ratios)
    pitch = float(np.median(ratios[::_EDGE_SAMPLE_STEP]))
    data = np.where(ratios <= JUMP_EDGE_RATIO * pitch, graph.data, 0).astype(graph.data.dtype)
    cut = sp.csr_matrix((data, graph.indices.copy(), graph.indptr.copy()), shape=graph.shape)
    cut.eliminate_zeros()  # scipy's compiled compaction (masking the arrays into a new CSR took 3 times as long)
    cut.has_sorted_indices = True
    return cut


def probe_step(shape) -> int:
    """The pixel step a frame's creases are probed at: the largest power of two up to
    ``MAX_PROBE_STEP`` that leaves ``COARSE_PROBE_MIN_SIDE`` pixels a side. A crease turns
    the surface by more than ``CREASE_TURN_DEG`` within one neighbourhood at any scale, and a
    coarser grid measures its curvature where the noise's is lower; faces smaller than a few
    coarse pixels are not faces anyway."""
    step = 1
    while step < MAX_PROBE_STEP and min(shape) >= 2 * step * COARSE_PROBE_MIN_SIDE:
        step *= 2
    return step


def fine_grid(coarse, shape, step: int) -> NDArray[np.float64]:
    """Per-pixel values of every ``step``-th pixel (``PointCloud.decimate(step)``) back on the
    full ``shape``: each pixel takes its block's kept pixel (0 where that one is invalid)."""
    h, w = shape
    grid = np.nan_to_num(np.asarray(coarse).reshape(-(-h // step), -(-w // step)), nan=0.0)
    return np.repeat(np.repeat(grid, step, axis=0), step, axis=1)[:h, :w].reshape(-1)


def crease_curvature(noise_curvature: float) -> float:
    """The curvature above which a point's neighbourhood spans a crease: a fold by
    ``CREASE_TURN_DEG`` plus what the noise alone gives at that scale."""
    return _FOLD_CREASE + noise_curvature


def fold_curvature(turn_deg: float) -> float:
    """Surface variation of a disc folded along a diameter so that its normal turns by ``turn_deg``.

    The two half-discs are sampled on a fixed lattice; the value depends on the
    angle only (the disc's radius scales out).

    >>> round(fold_curvature(90.0), 3)
    0.085
    """
    t = np.radians(turn_deg) / 2
    g = (np.arange(_FOLD_SAMPLES) + 0.5) / _FOLD_SAMPLES * 2 - 1
    x, y = np.meshgrid(g[::16], g[::16])
    inside = x * x + y * y < 1
    x, y = x[inside], y[inside]
    p = np.column_stack([np.abs(x) * np.cos(t) * np.sign(x), y, np.abs(x) * np.sin(t)])
    ev = np.linalg.eigvalsh(np.cov(p.T))
    return float(ev[0] / ev.sum())


def split_creases(
    cloud: PointCloud,
    piece_mask,
    curvature,
    noise_curvature: float,
    graph: sp.csr_matrix,
    *,
    min_size: int,
    min_face: int,
    noise: float = 0.0,
) -> list[NDArray[np.bool_]]:
    """The faces of one piece separated by its creases, each a point mask, the largest first;
    ``[piece_mask]`` when its creases separate nothing but depressions.

    Faces are the pieces left when the crease band is taken out, of at least ``min_face``
    points. One that lies below the largest face (a pothole's floor, a sharp dent) is part
    of it: a depression in a surface is what is sought. One in front of it is an object
    met along a crease (a box, the pressing finger), even when too small to analyse. The
    crease band (points whose neighbourhood spans the crease) belongs to no face: its
    curvature, normals and heights mix both sides, and a face's rim taken from it would show
    as a dent or bulge along every border between surfaces (given to the one face it meets,
    a band around a small object makes that object a bulge of the table). But the band is as
    wide as the probe's neighbourhoods, and around a pressing finger it holds most of the dent
    the finger makes: its points that continue a face within the ``noise`` (a standard
    deviation) are given back to that face (:func:`~curvskel.core._band.reclaim_band`)."""
    crease = np.zeros_like(piece_mask)
    crease[piece_mask] = ~(curvature[piece_mask] <= crease_curvature(noise_curvature))
    # one graph step wider: a pixel window cut by invalid pixels can see a crease point as flat
    # and leave a one-pixel gap in the band, through which two faces would stay one
    grow_in_place(graph.indptr, graph.indices, crease, CREASE_GROWTH)
    raw = np.empty(len(piece_mask), dtype=np.int32)
    n = mask_components(graph.indptr, graph.indices, graph.data, piece_mask & ~crease, raw)
    if n == 0:
        return [piece_mask]
    sizes = np.bincount(raw[raw >= 0], minlength=n)
    faces = np.flatnonzero(sizes >= min_face)
    faces = faces[np.argsort(-sizes[faces], kind="stable")]
    if faces.size == 0 or sizes[faces[0]] < min_size or (faces.size < 2 and noise <= 0):
        return [piece_mask]
    main = raw == faces[0]
    plane = face_plane(cloud, np.flatnonzero(main))
    owner = np.full(len(piece_mask), -1, dtype=np.int64)
    for f in faces:
        below = (
            sizes[f] < min_size
            and plane is not None
            and median(plane.height(cloud.points[raw == f])) < 0
        )
        owner[raw == f] = faces[0] if below else f
    if noise > 0 and plane is not None:
        reclaim_band(cloud.points, piece_mask & (owner < 0), owner, faces[0], noise, graph, plane)
    kept = np.unique(owner[owner >= 0])
    if kept.size < 2:
        # one face: what is left of the band is part of it, but for what stands in front of it
        # (a finger seen only along its crease, too thin for a face of its own)
        if noise <= 0 or plane is None:
            return [piece_mask]
        front = in_front(
            cloud.points, piece_mask & (owner < 0), plane, graph, RECLAIM_SIGMAS * noise
        )
        return [piece_mask & ~front] if front.any() else [piece_mask]
    return [owner == f for f in [faces[0]] + [f for f in faces[1:] if f in kept]]


def face_plane(cloud: PointCloud, idx) -> Plane | None:
    """The plane of the points ``idx``, its normal up (towards the sensor, else ``cloud.up``)."""
    sample = cloud.points[_spread(idx)]
    up = cloud.up if cloud.viewpoint is None else cloud.viewpoint - sample.mean(axis=0)
    try:
        return fit_plane(sample, up=up)
    except ValueError:
        return None


def join_coplanar(cloud: PointCloud, units) -> list:
    """Surfaces cut apart by a shadow or an occluder (the robot's arm across the table) made
    one again: ``units`` (``(mask, ...)`` tuples) whose planes agree -- normals within
    ``COPLANAR_DEG`` and each median height over the other's plane within ``COPLANAR_SIGMAS``
    of the larger robust residual -- are joined (a joined unit is ``(mask, None, None)``)."""
    if len(units) < 2:
        return list(units)
    planes = [face_plane(cloud, np.flatnonzero(u[0])) for u in units]
    samples = [cloud.points[_spread(np.flatnonzero(u[0]))] for u in units]
    parent = list(range(len(units)))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i

    for i in range(len(units)):
        for j in range(i + 1, len(units)):
            if _coplanar(planes[i], planes[j], samples[i], samples[j]):
                parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(len(units)):
        groups.setdefault(root(i), []).append(i)
    out = []
    for members in groups.values():
        if len(members) == 1:
            out.append(units[members[0]])
        else:
            out.append((np.logical_or.reduce([units[i][0] for i in members]), None, None))
    return out


def _spread(idx) -> NDArray[np.int64]:
    return idx[np.linspace(0, idx.size - 1, min(idx.size, _PLANE_SAMPLE)).astype(np.int64)]


def _coplanar(a: Plane | None, b: Plane | None, pa, pb) -> bool:
    if a is None or b is None:
        return False
    if abs(float(a.normal @ b.normal)) < np.cos(np.radians(COPLANAR_DEG)):
        return False
    tol = COPLANAR_SIGMAS * max(a.residual, b.residual)
    return abs(median(a.height(pb))) <= tol and abs(median(b.height(pa))) <= tol


def surface_record(
    cloud: PointCloud, sid: int, mask, spacing: float, *, analysis=None, excluded: str | None = None
) -> Surface:
    """The :class:`Surface` of the points ``mask`` (a boolean mask or their indices), with its
    analysis's numbers if it had one."""
    idx = np.flatnonzero(mask) if np.asarray(mask).dtype == bool else np.asarray(mask)
    n = int(idx.size)
    if analysis is not None:
        p = analysis.parameters
        c = analysis.curvature.curvature[idx]
        peak = float(np.nanmax(c)) if np.isfinite(c).any() else None
        return Surface(
            sid,
            n,
            n * p["spacing"] ** 2,
            analysis.plane,
            noise=float(p["noise"]),
            radius=float(p["neighborhood"]["reach"]),
            seed_threshold=float(analysis.thresholds.seed),
            n_deformations=analysis.n_deformations,
            peak_curvature=peak,
            base=p.get("base"),
        )
    return Surface(sid, n, n * spacing**2, face_plane(cloud, idx), excluded=excluded)


@dataclass(frozen=True, eq=False)
class SurfaceChoice:
    """What ``analyze(surface=...)`` asked for.

    Attributes
    ----------
    kind : str
        ``"all"``, ``"largest"``, ``"whole"``, ``"at"`` (the surface nearest
        ``point``), ``"pixel"`` (the surface of pixel ``index``) or ``"points"``
        (exactly ``mask``, as one surface).
    point : (3,) ndarray of float or None
    index : int or None
    mask : (N,) ndarray of bool or None
    """

    kind: str
    point: NDArray[np.float64] | None = None
    index: int | None = None
    mask: NDArray[np.bool_] | None = None


_SURFACE_HELP = (
    "`surface` must be 'all', 'largest', 'whole', 'at:X,Y,Z', 'pixel:U,V', "
    "'box:X0,Y0,Z0,X1,Y1,Z1' or a boolean mask with one entry per point"
)


def _numbers(text: str, n: int, what: str) -> NDArray[np.float64]:
    try:
        v = np.array([float(t) for t in text.split(",")])
    except ValueError:
        v = np.empty(0)
    if v.size != n or not np.isfinite(v).all():
        raise ValueError(
            f"`surface` '{what}:{text}' needs {n} comma-separated finite numbers; {_SURFACE_HELP}"
        )
    return v


def surface_choice(surface, cloud: PointCloud) -> SurfaceChoice:
    """``surface`` checked against ``cloud`` (an error naming what is expected)."""
    if isinstance(surface, str):
        kind, _, rest = surface.partition(":")
        kind = kind.strip().lower()
        if kind in ("all", "largest", "whole") and not rest:
            return SurfaceChoice(kind)
        if kind == "at":
            return SurfaceChoice("at", point=_numbers(rest, 3, kind))
        if kind == "pixel":
            if cloud.shape is None:
                raise ValueError(
                    "`surface` 'pixel:U,V' needs an organized frame; this cloud is unstructured "
                    "(choose with 'at:X,Y,Z' instead)"
                )
            u, v = _numbers(rest, 2, kind)
            h, w = cloud.shape
            if not (u == int(u) and v == int(v) and 0 <= u < w and 0 <= v < h):
                raise ValueError(
                    f"`surface` 'pixel:{rest}': U must be a column in 0..{w - 1} and V a row "
                    f"in 0..{h - 1}"
                )
            return SurfaceChoice("pixel", index=int(v) * w + int(u))
        if kind == "box":
            b = _numbers(rest, 6, kind)
            lo, hi = np.minimum(b[:3], b[3:]), np.maximum(b[:3], b[3:])
            with np.errstate(invalid="ignore"):
                inside = cloud.valid & np.all((cloud.points >= lo) & (cloud.points <= hi), axis=1)
            return SurfaceChoice("points", mask=inside)
        raise ValueError(f"{_SURFACE_HELP}; got {surface!r}")
    mask = np.asarray(surface)
    if mask.dtype != bool or mask.shape != (cloud.n_points,):
        raise ValueError(
            f"{_SURFACE_HELP}; got an array of dtype {mask.dtype} and shape {mask.shape} "
            f"for a cloud of {cloud.n_points} points"
        )
    return SurfaceChoice("points", mask=mask & cloud.valid)


_FOLD_CREASE = fold_curvature(CREASE_TURN_DEG)
