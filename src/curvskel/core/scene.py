""":func:`~curvskel.analyze` on a scene: each smooth surface analysed on its own points, the
results put back together over the whole cloud (:mod:`curvskel.core.surfaces`)."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._kernels.compiling import method_clock
from ..cloud import PointCloud
from ._edge_band import edge_band
from ._frame import frame_camera
from ._shadow import shadows
from ._surround import Others
from .adjacency import JUMP_EDGE_RATIO
from .curvature import CurvatureField
from .result import Analysis, Deformation
from .surfaces import (
    CREASE_TURN_DEG,
    SURFACE_MIN_FACTOR,
    SurfaceChoice,
    join_coplanar,
    scene_pieces,
    split_creases,
    surface_record,
)

__all__ = ["analyze_scene", "restricted", "scene_surfaces"]

#: Fewer valid points than this cannot describe a surface with a deformation on it
#: (the same floor as a whole cloud's, ``curvskel.core.pipeline.MIN_CLOUD_POINTS``).
_MIN_SURFACE_POINTS = 20


def restricted(cloud: PointCloud, mask) -> PointCloud:
    """``cloud`` with only the points of ``mask`` valid (the others NaN); same point order."""
    pts = cloud.points.copy()
    pts[~mask] = np.nan
    return dataclasses.replace(cloud, points=pts, valid=np.asarray(mask, dtype=bool).copy())


def analyze_scene(
    cloud: PointCloud, choice: SurfaceChoice, run, probe, *, min_points: int, rng, t0: float
) -> Analysis:
    """Analyse the surfaces of ``cloud`` that ``choice`` picks, each with ``run`` (stages 2-9
    on one surface's cloud), and merge the results.

    Parameters
    ----------
    cloud : PointCloud
        The scene, oriented.
    choice : SurfaceChoice
    run : callable
        ``run(part, stages=None, others=None) -> Analysis`` for a cloud whose valid points are one
        surface (going on from the ``stages`` ``probe`` returned, when it returned some), ``others``
        the points of the scene's other surfaces.
    probe : callable
        ``probe(part) -> (curvature, noise_curvature, noise, stages)``: the crease test's curvature
        per point, the noise's curvature at its scale, the noise (a standard deviation), and stages 2-3 of ``part`` that ``run``
        can go on from (or None).
    min_points : int
        The smallest deformation (pieces with fewer points are outliers).
    rng : int
        Seed of the spacing's sample.
    t0 : float
        ``method_clock()`` (:mod:`curvskel._kernels.compiling`) at the call's start (the total time).

    Returns
    -------
    Analysis
        Over the whole cloud: per-point arrays from each point's surface, the
        deformations of all surfaces (numbered in surface order), ``surface``
        per point and the ``surfaces`` listed; the histogram, thresholds, plane
        and parameters are the largest analysed surface's.
    """
    min_size = max(_MIN_SURFACE_POINTS, SURFACE_MIN_FACTOR * min_points)
    t = method_clock()
    if choice.kind == "points":
        assert choice.mask is not None  # surface_choice() gives "points" its mask
        n = int(np.count_nonzero(choice.mask))
        if n < _MIN_SURFACE_POINTS:
            raise ValueError(
                f"the chosen surface holds {n} valid points; at least {_MIN_SURFACE_POINTS} are "
                "needed: choose a larger box or mask"
            )
        faces = [(choice.mask, run(restricted(cloud, choice.mask)), None)]
        spacing = faces[0][1].parameters["spacing"]
        return _merge(cloud, faces, 0, spacing, choice, min_size, method_clock() - t, t0)
    pieces = scene_pieces(cloud, min_points=min_points, rng=rng)
    t_pieces = method_clock() - t
    if pieces.sizes.size == 0 or pieces.sizes[0] < min_size:
        return run(cloud)  # nothing the size of a surface: the cloud as one, as the paper does
    faces, units = _segment(cloud, pieces, choice, probe, min_size, min_points)
    analysed: list[tuple[np.ndarray, Analysis | None, str | None]] = []
    on_surfaces = pieces.labels >= 0  # every piece's points; outliers hide no ring
    labels = _labels(cloud, units + faces)
    camera = frame_camera(cloud)
    hidden, shadow = shadows(cloud, labels, camera)  # hidden by a nearer surface
    band, band_px = edge_band(cloud, labels, hidden, shadow, camera)
    for mask, part, stages in sorted(
        join_coplanar(cloud, units), key=lambda u: -int(np.count_nonzero(u[0]))
    ):
        others = Others(
            np.concatenate([cloud.points[on_surfaces & ~mask], hidden]), cloud.viewpoint, band
        )
        a = _run(
            lambda p, st=stages, o=others: run(p, st, o),
            restricted(cloud, mask) if part is None else part,
            not analysed,
        )
        (analysed if a is not None else faces).append(
            (mask, a, None if a is not None else "degenerate")
        )
    if not analysed:
        raise ValueError(
            "no surface of the scene could be analysed: the one chosen is too small or "
            "degenerate; choose another `surface`, or `surface='whole'` to analyse the cloud as one"
        )
    faces = analysed + faces  # surface 0 the largest analysed
    return _merge(
        cloud, faces, pieces.n_outliers, pieces.spacing, choice, min_size, t_pieces, t0, band_px
    )


def _segment(
    cloud: PointCloud, pieces, choice: SurfaceChoice, probe, min_size: int, min_points: int
):
    """The scene's pieces cut at their creases: ``(faces, units)``, the surfaces excluded
    ``(points, None, why)`` and those to analyse ``(mask, cloud or None, stages or None)``."""
    target = _target(cloud, choice, pieces.labels)
    order = np.argsort(pieces.labels, kind="stable")
    starts = np.searchsorted(pieces.labels[order], np.arange(pieces.sizes.size + 1))
    faces: list[tuple[np.ndarray, None, str]] = []  # excluded: (points, None, why)
    units: list[
        tuple[np.ndarray, PointCloud | None, object]
    ] = []  # to analyse: (mask, cloud or None, stages or None)
    for pid, size in enumerate(pieces.sizes):
        # The piece's points (no full-size mask for small ones)
        members = order[starts[pid] : starts[pid + 1]]
        if size < min_size:
            faces.append((members, None, "too_small"))
            continue
        mask = np.zeros(cloud.n_points, dtype=bool)
        mask[members] = True
        if not _chosen(choice, pid == 0, mask, target):
            faces.append((members, None, "not_selected"))
            continue
        whole = size == cloud.n_valid
        part = cloud if whole else restricted(cloud, mask)
        probed = _run(probe, part, not units and not faces)
        if probed is None:
            faces.append((mask, None, "degenerate"))
            continue
        curvature, noise_curvature, noise, stages = probed
        parts = split_creases(
            cloud,
            mask,
            curvature,
            noise_curvature,
            pieces.graph,
            noise=noise,
            min_size=min_size,
            min_face=min_points,
        )
        if len(parts) == 1 and parts[0] is mask:
            units.append((mask, part, stages))
            continue
        for i, face in enumerate(parts):
            if np.count_nonzero(face) < min_size:
                faces.append((face, None, "too_small"))
            elif not _chosen(choice, i == 0, face, target):
                faces.append((face, None, "not_selected"))
            else:
                units.append((face, None, None))
    return faces, units


def scene_surfaces(cloud: PointCloud, probe, *, min_points: int, rng=0) -> np.ndarray:
    """Per point the surface of ``cloud`` it lies on (pieces between depth jumps, cut at their
    creases, as :func:`analyze_scene` finds them; numbered from 0), -1 for invalid points and
    outliers. ``probe`` as :func:`analyze_scene`'s. A fixed camera's reference is segmented
    so once, and a frame's pixels are compared within one surface of it
    (:meth:`curvskel.core.change.PixelReference.joint`)."""
    min_size = max(_MIN_SURFACE_POINTS, SURFACE_MIN_FACTOR * min_points)
    pieces = scene_pieces(cloud, min_points=min_points, rng=rng)
    if pieces.sizes.size == 0 or pieces.sizes[0] < min_size:
        return pieces.labels
    faces, units = _segment(cloud, pieces, SurfaceChoice("all"), probe, min_size, min_points)
    return _labels(cloud, units + faces)


def _labels(cloud: PointCloud, surfaces) -> np.ndarray:
    """Per point the index of its surface in ``surfaces`` (``(points, ...)`` tuples), else -1."""
    labels = np.full(cloud.n_points, -1, dtype=np.int32)
    for sid, (members, _, _) in enumerate(surfaces):
        labels[members] = sid
    return labels


def _chosen(choice: SurfaceChoice, largest: bool, mask, target) -> bool:
    """Whether ``choice`` analyses the surface of ``mask`` (``largest``: the largest of its kind)."""
    return (
        choice.kind == "all"
        or (choice.kind == "largest" and largest)
        or (target is not None and mask[target])
    )


def _target(cloud: PointCloud, choice: SurfaceChoice, labels):
    """The point whose surface ``at`` / ``pixel`` chooses (None for the other choices)."""
    if choice.kind == "pixel":
        index = choice.index
    elif choice.kind == "at":
        assert choice.point is not None  # surface_choice() gives "at" its point
        with np.errstate(invalid="ignore"):
            d = np.where(cloud.valid, ((cloud.points - choice.point) ** 2).sum(axis=1), np.inf)
        index = int(np.argmin(d))
    else:
        return None
    if labels[index] < 0:
        raise ValueError(
            f"the chosen {'pixel' if choice.kind == 'pixel' else 'point'} is invalid or an outlier "
            "(on no surface): choose one on the surface to analyse"
        )
    return index


def _run(run, part: PointCloud, first: bool):
    """``run(part)``; None where a surface other than the first turns out degenerate (a strip,
    a line of flying pixels), which then is listed as such instead of failing the scene.
    Warnings of the stages are the analysis's own."""
    try:
        return run(part)
    except ValueError:
        if first:
            raise
        return None


def _merge(
    cloud: PointCloud,
    faces,
    n_outliers: int,
    spacing: float,
    choice: SurfaceChoice,
    min_size: int,
    t_pieces: float,
    t0: float,
    band_px: int = 0,
) -> Analysis:
    analysed = [(m, a) for m, a, _ in faces if a is not None]
    primary = max(analysed, key=lambda ma: int(np.count_nonzero(ma[0])))[1]
    if len(faces) == 1 and primary.cloud.n_valid == cloud.n_valid:  # one surface, the whole cloud
        timings = dict(primary.timings, surfaces=t_pieces, total=method_clock() - t0)
        return dataclasses.replace(
            primary,
            parameters=_scene_parameters(primary, choice, min_size, band_px),
            timings=timings,
            surface=np.where(cloud.valid, 0, -1).astype(np.int32),
            surfaces=(surface_record(cloud, 0, cloud.valid, spacing, analysis=primary),),
            n_outliers=n_outliers,
        )
    n = cloud.n_points
    curvature = np.full(n, np.nan)
    normals = np.full((n, 3), np.nan)
    eigenvalues = np.full((n, 3), np.nan)
    levels = np.full(n, -1, dtype=np.int32)
    region = np.full(n, -1, dtype=np.int32)
    boundary = np.zeros(n, dtype=bool)
    height = np.full(n, np.nan)
    surface = np.full(n, -1, dtype=np.int32)
    deformations: list[Deformation] = []
    rejected: dict[str, int] = {}
    surfaces, timings = [], {}
    n_degenerate = 0
    for sid, (mask, a, excluded) in enumerate(faces):
        surface[mask] = sid
        if a is None:
            surfaces.append(surface_record(cloud, sid, mask, spacing, excluded=excluded))
            continue
        f = a.curvature
        curvature[mask], normals[mask], eigenvalues[mask] = (
            f.curvature[mask],
            f.normals[mask],
            f.eigenvalues[mask],
        )
        n_degenerate += f.n_degenerate
        levels[mask], height[mask] = a.levels[mask], a.height[mask]
        offset = len(deformations)
        region[mask] = np.where(a.region[mask] >= 0, a.region[mask] + offset, -1)
        boundary |= a.boundary & mask
        deformations += [
            dataclasses.replace(d, id=d.id + offset, surface=sid) for d in a.deformations
        ]
        for reason, count in a.rejected.items():
            rejected[reason] = rejected.get(reason, 0) + count
        for stage, seconds in a.timings.items():
            timings[stage] = timings.get(stage, 0.0) + seconds
        surfaces.append(surface_record(cloud, sid, mask, spacing, analysis=a))
    timings.update(surfaces=t_pieces, total=method_clock() - t0)
    field_ = CurvatureField(curvature, normals, eigenvalues, n_degenerate)
    return Analysis(
        cloud=cloud,
        parameters=_scene_parameters(primary, choice, min_size, band_px),
        curvature=field_,
        histogram=primary.histogram,
        thresholds=primary.thresholds,
        levels=levels,
        region=region,
        boundary=boundary,
        height=height,
        plane=primary.plane,
        deformations=deformations,
        rejected=rejected,
        timings=timings,
        surface=surface,
        surfaces=tuple(surfaces),
        n_outliers=n_outliers,
    )


def _scene_parameters(
    primary: Analysis, choice: SurfaceChoice, min_size: int, band_px: int = 0
) -> dict:
    """The largest analysed surface's parameters, with the scene rules that chose the surfaces."""
    return dict(
        primary.parameters,
        scene={
            "surface": choice.kind if choice.kind != "points" else "points",
            "min_surface_points": min_size,
            "surface_min_factor": SURFACE_MIN_FACTOR,
            "crease_turn_deg": CREASE_TURN_DEG,
            "jump_edge_ratio": JUMP_EDGE_RATIO,
            # beside an occluding edge, where no depth is read (pixels; 0: none measured)
            "edge_band_px": band_px,
        },
    )
