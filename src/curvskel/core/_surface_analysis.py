"""Stages 2-9 of :func:`~curvskel.core.pipeline.analyze` on the whole of one surface: from the
neighbourhoods to the described deformations, and the run's parameters record.

:func:`~curvskel.core.pipeline.analyze` decides where a cloud goes (a plan's cell grids, the
change gate, a fixed camera's reference, the scene's surfaces) and calls :func:`_analyze_cloud`
on each surface with the checked options; the steps follow it here in its order.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._kernels.compiling import method_clock
from .._threads import threads_record
from .._validation import check_positive
from .._version import __version__
from ..cloud import PointCloud
from ..io import as_cloud
from ._base import curved_heights
from ._checks import _Options
from ._stages import _first_stages, _noise_curvature, _Scale, _timed
from .adjacency import adjacency_connected, adjacency_grid, adjacency_voxel
from .curvature import compute_curvature
from .describe import describe_region, point_areas
from .footprint import measure_footprint
from .level_clusters import level_clusters
from .levels import curvature_levels, level_edges
from .multiscale import MAX_OCTAVES, curvature_scales
from .paper import paper_deformations
from .plan import LEAF_SPACINGS
from .reference import Plane, ReferenceSurface
from .regions import RegionNumbers, find_regions
from .result import Analysis, Deformation
from .scale import _neighborhoods
from .skeleton import curvature_skeleton
from .threshold import ROUNDOFF_CURVATURE, Thresholds, hysteresis_thresholds

__all__ = ["reference_surface"]

#: Heights are computed this many points at a time (no (N, 3) temporary at the end of a call).
_HEIGHT_BLOCK = 65_536


def reference_surface(
    data, *, k=None, radius=None, window=None, viewpoint=None, direction=None, units="m", rng=0
) -> ReferenceSurface:
    """The :class:`~curvskel.core.reference.ReferenceSurface` of an undeformed cloud.

    Neighbourhoods as in :func:`~curvskel.core.pipeline.analyze` (automatic radius when none is
    given); normals face the cloud's viewpoint, else ``viewpoint``, else
    ``direction`` (default +z).

    Parameters
    ----------
    data : PointCloud or array_like
        The undeformed cloud (anything :func:`~curvskel.core.pipeline.analyze` takes).
    k, radius, window : optional
        Its neighbourhoods, as in :func:`~curvskel.core.pipeline.analyze`.
    viewpoint : (3,) array_like of float, optional
        Where the normals face when the cloud has no viewpoint of its own.
    direction : (3,) array_like of float, optional
        Else the side they face (default +z).
    units : str, optional
        Length unit of an array's coordinates.
    rng : int, optional
        Seed of the automatic scale's subsamples.

    Returns
    -------
    ReferenceSurface
    """
    cloud = as_cloud(data, units=units)
    nb, _ = _neighborhoods(cloud, k, radius, window, rng)
    vp = cloud.viewpoint if cloud.viewpoint is not None else viewpoint
    field_ = (
        compute_curvature(cloud.points, nb, viewpoint=vp)
        if vp is not None
        else compute_curvature(cloud.points, nb, direction=direction)
    )
    return ReferenceSurface.build(cloud.points, nb, field_.normals, source=cloud.source)


def _analyze_cloud(
    cloud: PointCloud,
    o: _Options,
    *,
    t0: float,
    reference,
    plan,
    orient,
    n_dup: int,
    change=None,
    stages=None,
    others=None,
) -> Analysis:
    """Stages 2-9 on the whole of ``cloud`` (one surface) with the checked options ``o``; from
    ``stages`` 2-3 when they were run already (the scene's crease test). ``reference`` is the
    matched reference (``change``: a fixed camera's pixel comparison), ``orient`` the orientation
    rule applied, ``n_dup`` the duplicate points counted, ``others`` the points of the scene's
    other surfaces."""
    timings: dict[str, float] = {}
    pts, valid = cloud.points, cloud.valid

    # Section 2 and Eq. 1-5: neighbourhoods, the surface's plane, PCA curvature and normals.
    if stages is None:
        stages = _first_stages(cloud, o.k, o.radius, o.window, o.rng, o.scale, plan, t0)
    nb, choice, field_, local, plane, sample = (
        stages.nb,
        stages.choice,
        stages.field,
        stages.local,
        stages.plane,
        stages.sample,
    )
    timings.update(stages.timings)
    # Dropping the stages lets the neighbourhoods go before the graph is built; nb holds them
    # only where the areas of the deformations' points are still to be measured.
    stages = None
    # Eq. 6-7: the histogram, Otsu's and the noise's thresholds, the level curves.
    with _timed(timings, "threshold"):
        c = field_.curvature
        rule = _thresholds(c, o, plan)
        levels = curvature_levels(c, rule.boundary, n_levels=o.n_levels)
    displacement = displacement_noise = None
    if reference is not None:  # footprints are measured as displacement from the undeformed scan
        with _timed(timings, "reference"):
            reference, displacement, displacement_noise = _displacement(
                reference, cloud, plane, local.parameters, change, o.rng
            )
    height = _heights(cloud, plane)
    base = None  # heights over the surface's own quadric, where it is curved (a can, a pipe)
    if _pooled_heights(choice, displacement, plan, local) and o.method != "paper":
        with _timed(timings, "base"):
            base = curved_heights(pts, valid, height, local.noise, plane.normal, o.rng)
        if base is not None:  # measured from it as from a reference
            height = base
    # Fig. 5: coarser curvature scales find the deformations wider than the first scale sees.
    with _timed(timings, "scales"):
        noise_curvature = _noise_curvature(local.noise, local.reach, choice, cloud.units)
        octaves = o.octaves
        if octaves is None:
            # Against a reference scan (or the curved surface's own shape) the displacement's
            # own candidates (patches of significant displacement, of any width) find what the
            # coarser curvature scales would.
            octaves = (
                MAX_OCTAVES if choice is not None and displacement is None and base is None else 0
            )
        scales = (
            _coarser_scales(cloud, plane, sample, local, octaves, o.bins)
            if plan is None
            else curvature_scales(
                cloud,
                local.reach,
                local.spacing,
                extent=plan.extent,
                direction=plane.normal,
                frozen=plan.scales,
            )
        )
    # Section 3.2, "Initialization": octree leaves and their 26-adjacency (pixels: 8-adjacency). The
    # graph is built after the coarser scales so that their working memory and its never add up.
    with _timed(timings, "adjacency"):
        graph, adjacency_info = _adjacency(cloud, o.leaf, local.spacing)
        if (
            change is not None
        ):  # a fixed camera's pixels are joined only within one surface of both images
            graph = reference.joint(graph, change)
    clusters = None
    if o.method == "paper":  # lines 14-30 and Sect. 3.2 as written (curvskel.core.paper)
        with _timed(timings, "paper"):
            deformations, region_labels, boundary_mask, rejected, clusters = _paper(
                cloud,
                c,
                graph,
                rule.seed,
                levels,
                plane,
                field_,
                nb,
                local,
                o.n_paths,
                o.min_points,
                height if displacement is None else displacement,
                displacement,
            )
    else:
        # Sections 3.1-3.2, lines 14-25: regions grown from the critical points, and their footprints.
        with _timed(timings, "regions"):
            search = find_regions(
                pts,
                c,
                graph,
                seed_threshold=rule.seed,
                boundary_threshold=rule.boundary,
                radius=local.reach,
                valid=valid,
                up=plane.normal,
                others=others,
                footprint_fraction=o.footprint_fraction,
                min_points=o.min_points,
                min_depth=o.min_depth,
                displacement=displacement if base is None else base,
                scales=scales,
                noise=local.noise,
                footprint=measure_footprint,
                displacement_noise=displacement_noise,
                survey=(
                    plan.region_numbers()
                    if plan is not None
                    else RegionNumbers(median=rule.median, sigma=rule.sigma)
                ),
                heights=(
                    height
                    if base is None and _pooled_heights(choice, displacement, plan, local)
                    else None
                ),
            )
        # Lines 26-30 and Section 4.1: the curvature skeleton of each region, and its description.
        with _timed(timings, "skeleton_and_describe"):
            deformations, region_labels, boundary_mask = _deformations(
                cloud,
                c,
                graph,
                search,
                field_,
                nb,
                local,
                o.n_paths,
                displacement if base is None else base,
            )
        rejected = search.rejected
    timings["total"] = method_clock() - t0

    parameters = _parameters(
        cloud, local, choice, adjacency_info, scales, reference, n_dup, noise_curvature, o, octaves
    )
    parameters["orientation"] = orient.to_dict()
    # the surface the heights are over: its plane, or its own quadric where it is curved (_base)
    parameters["base"] = "plane" if base is None else "quadric"
    if (
        change is not None
    ):  # the per-pixel comparison: what was compared, what was left out, its noise
        parameters["change"] = {**reference.to_dict(), **change.to_dict()}
    if plan is not None:
        parameters["plan"] = plan.to_dict()
    thresholds = dataclasses.replace(
        rule, levels=tuple(level_edges(c, rule.boundary, o.n_levels).tolist())
    )
    return Analysis(
        cloud=cloud,
        parameters=parameters,
        curvature=field_,
        histogram=rule.histogram,
        thresholds=thresholds,
        levels=levels,
        region=region_labels,
        boundary=boundary_mask,
        height=height,
        plane=plane,
        deformations=deformations,
        rejected=rejected,
        timings=timings,
        displacement=displacement,
        level_clusters=clusters,
    )


def _thresholds(c, o: _Options, plan) -> Thresholds:
    """The hysteresis pair of the curvature ``c``: the levels given (or the plan's), else the
    automatic ones; in the paper mode one level, Otsu's or the seed given, seeds and bounds the
    regions."""
    if plan is None:
        rule = hysteresis_thresholds(
            c, bins=o.bins, seed_threshold=o.seed_threshold, boundary_threshold=o.boundary_threshold
        )
    else:
        rule = hysteresis_thresholds(
            c,
            bins=o.bins,
            seed_threshold=plan.seed_threshold,
            boundary_threshold=plan.boundary_threshold,
        )
    if o.method == "paper":
        eps = float(
            o.seed_threshold if o.seed_threshold is not None else max(rule.otsu, ROUNDOFF_CURVATURE)
        )
        rule = dataclasses.replace(rule, seed=eps, boundary=eps)
    return rule


def _pooled_heights(choice, displacement, plan, local: _Scale) -> bool:
    """Whether patches of height off the base surface are candidates too. They are with the
    automatic scale, as the coarser scales are (a scale given is the paper's single curvature
    scale, Fig. 5), without a reference or a plan, and where the noise they are weighed against
    was measured above zero (quantized depth can fit every neighbourhood exactly)."""
    return choice is not None and displacement is None and plan is None and local.noise > 0


def _adjacency(cloud: PointCloud, leaf, spacing):
    """The adjacency graph: pixels (organized clouds), octree leaves of the given size, or the
    leaf that keeps the surface in one piece on this sampling; and how it was built."""
    pts, valid = cloud.points, cloud.valid
    adjacency_info: dict = {"method": "pixel-8" if cloud.organized else "octree-26", "leaf": None}
    if cloud.shape is not None:
        graph = adjacency_grid(pts, cloud.shape, valid=valid)
    elif leaf is not None:
        adjacency_info["leaf"] = check_positive(leaf, "leaf")
        graph = adjacency_voxel(pts, adjacency_info["leaf"], valid=valid, lengths=False)
    else:  # lengths are not stored: every stage computes them from the points, in less memory
        connected = adjacency_connected(pts, LEAF_SPACINGS * spacing, valid=valid, lengths=False)
        graph = connected.graph
        adjacency_info.update(
            leaf=connected.leaf,
            largest_fraction=connected.largest_fraction,
            leaves_tried=[list(t) for t in connected.tried],
        )
    return graph, adjacency_info


def _displacement(reference, cloud: PointCloud, plane: Plane, nb_parameters, change=None, rng=0):
    """The reference surface (a cloud analysed with this cloud's neighbourhoods) and the
    displacement of every point from it, and its noise per point (None: measured on it).
    A fixed camera's reference is compared pixel by pixel (:mod:`curvskel.core.change`)."""
    if change is not None:
        return (reference, *reference.displacement(cloud, change, nb_parameters, rng))
    if not isinstance(reference, ReferenceSurface):
        # The reference is analysed with this cloud's neighbourhoods (one of k, radius, window).
        scale_kw = {key: v for key, v in nb_parameters.items() if key in ("k", "radius", "window")}
        reference = reference_surface(
            reference,
            direction=plane.normal,
            viewpoint=cloud.viewpoint,
            units=cloud.units,
            **scale_kw,
        )
    return reference, reference.displacement(cloud.points, cloud.valid), None


def _coarser_scales(cloud: PointCloud, plane: Plane, sample, local: _Scale, octaves, bins):
    if not octaves:
        return []
    uv = plane.project(sample)
    extent = float(min(np.ptp(uv[:, 0]), np.ptp(uv[:, 1])))
    return curvature_scales(
        cloud,
        local.reach,
        local.spacing,
        extent=extent,
        window=local.parameters.get("window"),
        direction=plane.normal,
        octaves=octaves,
        bins=bins,
    )


def _deformations(
    cloud: PointCloud, c, graph, search, field_, nb, local: _Scale, n_paths, displacement
):
    """A :class:`Deformation` per region (its skeleton and description), the region label of
    every point and the boundary points' mask."""
    pts = cloud.points
    areas = local.areas
    if areas is None:  # on image windows only the deformations' points need an area
        areas = point_areas(
            pts,
            nb,
            rows=np.concatenate([r.indices for r in search.regions] + [[]]).astype(np.int64),
            normals=field_.normals,
        )
    deformations = []
    region_labels = np.full(cloud.n_points, -1, dtype=np.int32)
    boundary_mask = np.zeros(cloud.n_points, dtype=bool)
    for i, reg in enumerate(search.regions):
        skel = curvature_skeleton(
            pts,
            graph,
            reg.indices,
            reg.critical,
            reg.boundary_indices,
            n_paths=n_paths,
            plane=reg.plane,
        )
        desc = describe_region(
            pts, c, reg, skel, areas, radius=local.reach, displacement=displacement
        )
        deformations.append(Deformation(id=i, region=reg, skeleton=skel, description=desc))
        region_labels[reg.indices] = i
        boundary_mask[reg.boundary_indices] = True
    return deformations, region_labels, boundary_mask


def _paper(
    cloud: PointCloud,
    c,
    graph,
    epsilon,
    levels,
    plane,
    field_,
    nb,
    local: _Scale,
    n_paths,
    min_points,
    heights,
    displacement,
):
    """The paper mode's deformations (:mod:`curvskel.core.paper`), as :func:`_deformations` gives
    the default's, with the rejected counts and the level-curve clusters."""
    pts = cloud.points
    clusters = level_clusters(levels, graph, points=pts, plane=plane)
    found, rejected = paper_deformations(
        pts,
        c,
        graph,
        epsilon,
        clusters,
        plane,
        heights=heights,
        radius=local.reach,
        min_points=min_points,
        n_paths=n_paths,
        noise=plane.residual,
    )
    areas = local.areas
    if areas is None:
        rows = np.concatenate([r.indices for r, _, _, _ in found] + [[]]).astype(np.int64)
        areas = point_areas(pts, nb, rows=rows, normals=field_.normals)
    deformations = []
    region_labels = np.full(cloud.n_points, -1, dtype=np.int32)
    boundary_mask = np.zeros(cloud.n_points, dtype=bool)
    for i, (reg, boundary, skel, paper) in enumerate(found):
        desc = describe_region(
            pts, c, reg, skel, areas, radius=local.reach, displacement=displacement
        )
        deformations.append(
            Deformation(id=i, region=reg, skeleton=skel, description=desc, paper=paper)
        )
        region_labels[reg.indices] = i
        boundary_mask[boundary] = True
    return deformations, region_labels, boundary_mask, rejected, clusters


def _heights(cloud: PointCloud, plane: Plane):
    """Height of every valid point over the base plane (NaN elsewhere)."""
    pts, valid = cloud.points, cloud.valid
    height = np.full(cloud.n_points, np.nan)
    for start in range(0, cloud.n_points, _HEIGHT_BLOCK):
        block = slice(start, start + _HEIGHT_BLOCK)
        height[block] = np.where(valid[block], plane.height(pts[block]), np.nan)
    return height


def _parameters(
    cloud: PointCloud,
    local: _Scale,
    choice,
    adjacency_info,
    scales,
    reference,
    n_dup,
    noise_curvature,
    o: _Options,
    octaves: int,
) -> dict:
    """Everything needed to repeat the run (``Analysis.parameters``); ``octaves`` is the number
    of coarser scales searched (the option's, or the automatic choice)."""
    nb_params = {
        "method": local.method,
        "value": next(iter(local.parameters.values())),
        "search": local.parameters.get("search"),
        "automatic": choice is not None,
        "reach": local.reach,
        "median_size": local.median_size,
    }
    if choice is not None:
        nb_params["choice"] = choice.to_dict()
    return {
        "curvskel_version": __version__,
        "neighborhood": nb_params,
        "spacing": local.spacing,
        "adjacency": adjacency_info,
        "bins": o.bins,
        "n_levels": o.n_levels,
        "n_paths": o.n_paths,
        "min_points": o.min_points,
        "min_depth": o.min_depth,
        "footprint_fraction": o.footprint_fraction,
        "seed_threshold": o.seed_threshold,
        "boundary_threshold": o.boundary_threshold,
        "rng": o.rng,
        "n_duplicates": n_dup,
        "noise": local.noise,
        "noise_curvature": noise_curvature,
        "reference": None if reference is None else (reference.source or "given"),
        "octaves": octaves,
        "scales": [{"radius": local.reach, "step": 1}] + [sc.to_dict() for sc in scales],
        "threads": threads_record(),  # how the kernels ran, not what they computed
        "method": o.method,
    }
