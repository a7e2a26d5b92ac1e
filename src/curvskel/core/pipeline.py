"""``analyze``: one cloud in, deformations and their curvature skeletons out (stages 2-9)."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .._kernels.cellgrid import current_origin, grid_origin
from .._kernels.compiling import method_clock, records_compile_time
from .._threads import blas_single_threaded, threads_record
from .._validation import check_positive
from .._version import __version__
from ..cloud import PointCloud
from ..io import as_cloud
from ._checks import _check_duplicates, _check_options, _check_paper_options
from ._gate import gated_analysis
from ._stages import (  # noqa: F401,E501
    NOISE_WARNING_CURVATURE,
    _crease_probe,
    _first_stages,
    _noise_curvature,
    _Scale,
    _timed,
)
from ._surround import Others
from .adjacency import adjacency_connected, adjacency_grid, adjacency_voxel
from .change import NoisyFootprint, PixelReference, match_reference
from .curvature import compute_curvature
from .defaults import HISTOGRAM_BINS, N_LEVELS
from .describe import describe_region, point_areas
from .level_clusters import level_clusters
from .levels import curvature_levels, level_edges
from .multiscale import MAX_OCTAVES, curvature_scales
from .orientation import orientation, warn_if_unsaid
from .paper import check_method, paper_deformations
from .plan import LEAF_SPACINGS, SurveyPlan
from .reference import Plane, ReferenceSurface
from .regions import FOOTPRINT_FRACTION, MIN_REGION_POINTS, find_regions
from .result import Analysis, Deformation
from .scale import (
    ScaleChoice,
    _neighborhoods,
)
from .scene import analyze_scene, scene_surfaces
from .skeleton import N_PATHS, curvature_skeleton
from .surfaces import surface_choice
from .threshold import (  # noqa: F401 - the two constants were defined here first
    BOUNDARY_SEED_FRACTION,
    ROUNDOFF_CURVATURE,
    CurvatureHistogram,
    hysteresis_thresholds,
)

__all__ = ["Analysis", "Deformation", "analyze", "reference_surface", "MIN_CLOUD_POINTS", "LEAF_SPACINGS"]

#: Fewer valid points than this cannot describe a surface with a deformation on it.
MIN_CLOUD_POINTS = 20
_HEIGHT_BLOCK = 65_536


def reference_surface(data, *, k=None, radius=None, window=None, viewpoint=None, direction=None,
                      units="m", rng=0) -> ReferenceSurface:
    """The :class:`~curvskel.core.reference.ReferenceSurface` of an undeformed cloud.

    Neighbourhoods as in :func:`analyze` (automatic radius when none is
    given); normals face the cloud's viewpoint, else ``viewpoint``, else
    ``direction`` (default +z).

    Parameters
    ----------
    data : PointCloud or array_like
        The undeformed cloud (anything :func:`analyze` takes).
    k, radius, window : optional
        Its neighbourhoods, as in :func:`analyze`.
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
    field_ = (compute_curvature(cloud.points, nb, viewpoint=vp) if vp is not None
              else compute_curvature(cloud.points, nb, direction=direction))
    return ReferenceSurface.build(cloud.points, nb, field_.normals, source=cloud.source)


@blas_single_threaded
@records_compile_time
def analyze(data, *, k: int | None = None, radius: float | None = None, window: int | str | None = None,
            seed_threshold: float | None = None, boundary_threshold: float | None = None,
            bins: int = HISTOGRAM_BINS, n_levels: int = N_LEVELS, n_paths: int = N_PATHS,
            min_points: int = MIN_REGION_POINTS, min_depth: float | None = None,
            footprint_fraction: float = FOOTPRINT_FRACTION, leaf: float | None = None,
            reference=None, scale: ScaleChoice | None = None, octaves: int | None = None,
            rng: int = 0, intrinsics=None, depth_scale: float | None = None, method: str = "default",
            plan: SurveyPlan | None = None, surface="all", up=None, viewpoint=None,
            units: str | None = None, gate: bool = True) -> Analysis:
    """Find the deformations of a mostly flat surface and their curvature skeletons.

    Parameters
    ----------
    data : PointCloud or (N, 3) or (H, W, 3) array_like, or an Open3D cloud or depth image
        The cloud. An ``(H, W, 3)`` array is an organized grid (NaN = invalid
        pixel). Open3D point clouds (legacy and tensor) are taken as they are;
        a depth image (an ``(H, W)`` array, an Open3D ``Image`` or
        ``RGBDImage``) with ``intrinsics`` (see :func:`~curvskel.as_cloud`).
    k : int, optional
        k-nearest-neighbour neighbourhoods (the point itself counts, as in PCL).
    radius : float, optional
        Fixed-radius neighbourhoods, in the cloud's units.
    window : int or "auto", optional
        Odd square pixel window, organized clouds only; ``"auto"``: the
        window spanning the automatic radius
        (:func:`curvskel.core.scale.window_for_radius`). Windows are the fast path
        for depth-camera frames: their covariances cost O(1) per pixel
        whatever the size, where a radius search costs the ball's points.
        With none of ``k``, ``radius``, ``window``: a radius chosen from the
        spacing and noise (:func:`curvskel.core.scale.choose_radius`).
    seed_threshold : float, optional
        Curvature a critical point must reach. Default: the larger of Otsu's
        threshold and ``SEED_MADS`` robust deviations above the median (and
        at least ``ROUNDOFF_CURVATURE``).
    boundary_threshold : float, optional
        Curvature down to which regions grow (the boundary level). Default:
        the noise floor (:func:`curvskel.core.threshold.threshold_noise_floor`), but
        at least ``BOUNDARY_SEED_FRACTION`` of the seed threshold.
    bins : int, optional
        Histogram bins.
    n_levels : int, optional
        Curvature levels, the flat one included.
    n_paths : int, optional
        Representative skeleton paths per deformation.
    min_points : int, optional
        Smallest deformation, in points.
    min_depth : float, optional
        Smallest deformation depth, in cloud units; default three times the
        noise of the surface around it.
    footprint_fraction : float, optional
        The footprint is where the surface moved by at least this fraction of
        the deformation's depth.
    leaf : float, optional
        Octree leaf size for the adjacency of unstructured clouds; default
        ``LEAF_SPACINGS`` mean point spacings, grown where the sampling
        leaves the surface in pieces (:func:`~curvskel.core.adjacency.adjacency_connected`).
    reference : PointCloud, array_like or ReferenceSurface, optional
        An undeformed scan of the same surface (in the same frame). Footprints
        and depths are then measured as displacement from it rather than from
        the surface around each deformation, and ``Analysis.displacement``
        holds the per-point displacement. A cloud is analysed with the same
        neighbourhood settings to get its normals; pass a
        :class:`~curvskel.core.reference.ReferenceSurface` to reuse one. An
        organized reference of the frame's camera is compared pixel by pixel
        (:mod:`curvskel.core.change`), within one surface of each image: the
        reference's surfaces are found once, the frame's each time, and a
        candidate on a piece that is not the surface around it (the tool, a
        box it moved past) is not surrounded.
    scale : ScaleChoice, optional
        An automatic scale chosen beforehand (:func:`curvskel.core.scale.choose_radius`
        or :func:`~curvskel.core.scale.choose_window`), instead of ``k``, ``radius``
        or ``window``: its window (if set) or radius is used, and its spacing
        and noise are taken as this cloud's rather than measured again.
        :func:`~curvskel.sequence.analyze_sequence` chooses one per sequence.
    octaves : int, optional
        Coarser curvature scales searched above the first, each twice the
        radius of the one before (:mod:`curvskel.core.multiscale`). Default
        ``MAX_OCTAVES`` with the automatic scale (``scale`` included), 0 with
        a given ``k``, ``radius`` or ``window`` (the paper's single scale) or
        with a ``reference``, whose displacement patches are candidates of
        any width already.
    rng : int, optional
        Seed of the subsampling used by the automatic choices.
    intrinsics : optional
        The camera of a depth-image ``data`` (an Open3D
        ``PinholeCameraIntrinsic``, an :class:`~curvskel.io.Intrinsics`, a
        mapping with fx, fy, cx, cy, or an intrinsics file).
    depth_scale : float, optional
        Raw depth units per metre of a depth-image ``data``, as Open3D's
        ``depth_scale`` (see :func:`~curvskel.from_depth`).
    method : {"default", "paper"}, optional
        ``"default"``: ours (hysteresis growth from significant seeds, height
        footprints, lobe splits, coarser scales). ``"paper"``: the paper's
        algorithm as written (:mod:`curvskel.core.paper`): Otsu's threshold
        seeds and bounds the curvature regions, which are the deformations;
        boundary points where the curvature falls to it; Dijkstra paths to
        them; gradient paths across the level-curve clusters with their
        curvature slope and branches (``Deformation.paper``,
        ``Analysis.level_clusters``). ``seed_threshold`` then replaces Otsu's
        threshold; ``boundary_threshold``, ``octaves`` > 0, ``min_depth`` and
        ``footprint_fraction`` have no meaning there (the first two are
        refused); a ``reference`` only measures the depth.
    plan : SurveyPlan, optional
        Whole-survey decisions made beforehand (:func:`curvskel.core.plan.survey_plan`):
        its scale, base plane, thresholds, leaf, coarser scales and grid
        anchor instead of this cloud's, so that a part of a survey (a tile)
        gives every deformation it holds as the whole survey does
        (:mod:`curvskel.tiles`). Not with ``k``, ``radius``, ``window``,
        ``scale``, ``leaf``, ``seed_threshold``, ``boundary_threshold``,
        ``octaves`` or ``reference``; unstructured clouds only.
    surface : str or (N,) array_like of bool, optional
        Which surfaces of the scene to analyse (:mod:`curvskel.core.surfaces`):
        ``"all"`` (default: every surface large enough to hold a deformation,
        each with its own scale, noise and thresholds), ``"largest"``,
        ``"at:X,Y,Z"`` (the surface nearest to that point), ``"pixel:U,V"``
        (the surface of column U, row V of an organized frame),
        ``"box:X0,Y0,Z0,X1,Y1,Z1"`` or a boolean mask (exactly those points,
        as one surface), or ``"whole"`` (the cloud as one surface, not split).
        The paper mode, a ``reference`` and a ``plan`` analyse the whole cloud.
    up : (3,) array_like of float, optional
        The side of the surface that is up (dents go the other way); overrides
        every other orientation rule (:mod:`curvskel.core.orientation`).
    viewpoint : (3,) array_like of float, optional
        The sensor position the surface was seen from (normals face it).
    units : str, optional
        Length unit of an array's (or an Open3D cloud's) coordinates, default ``"m"``: every
        length of the result is in it. A :class:`PointCloud` carries its own.
    gate : bool, optional
        With a :class:`~curvskel.core.change.PixelReference` and a fixed window (``window=N`` or
        a ``scale``), analyse the frame only where it changed beyond the noise
        (:mod:`curvskel.core._gate`; ``parameters["change"]["gate"]``); False: the whole frame.

    Returns
    -------
    Analysis

    Raises
    ------
    ValueError
        On bad arguments, non-finite coordinates in an unstructured array, or
        fewer than ``MIN_CLOUD_POINTS`` valid points.

    Examples
    --------
    >>> from curvskel.simulate import dented_sheet
    >>> scene = dented_sheet(size=(0.12, 0.12), rng=1)
    >>> result = analyze(scene.cloud)
    >>> result.n_deformations, result.deformations[0].description.kind
    (1, 'dent')
    """
    if plan is not None and not _anchored(plan):  # once more, on the plan's cell grids
        with grid_origin(plan.anchor):
            return analyze(**locals())
    t0 = method_clock()
    if units is not None and isinstance(data, PointCloud) and units != data.units:
        raise ValueError(f"`units` {units!r}: this PointCloud's coordinates are in {data.units!r}; `units` "
                         "names an array's unit (make the cloud with the unit it has instead)")
    cloud = as_cloud(data, intrinsics=intrinsics, depth_scale=depth_scale, units=units or "m")
    _check_size(cloud)
    method = check_method(method)
    whole = "gate=False"  # why the frame is analysed whole (parameters["change"]["gate"])
    if gate and isinstance(reference, PixelReference) and method != "paper" and plan is None:
        whole = gated_analysis(analyze, cloud, reference, locals())  # a str: the frame analysed whole
        if not isinstance(whole, str):
            return whole
    if method == "paper":
        octaves = _check_paper_options(boundary_threshold, octaves)
        if plan is not None:
            raise ValueError("the paper mode takes no survey `plan` (a tiled analysis runs the default method)")
    if plan is not None:
        scale, leaf = _planned(plan, cloud, {
            "k": k, "radius": radius, "window": window, "scale": scale, "leaf": leaf, "octaves": octaves,
            "seed_threshold": seed_threshold, "boundary_threshold": boundary_threshold, "reference": reference})
    bins, n_levels, n_paths, min_points, footprint_fraction, octaves, min_depth = _check_options(
        bins, n_levels, n_paths, min_points, footprint_fraction, octaves, min_depth,
        seed_threshold, boundary_threshold)
    choice = surface_choice(surface, cloud)
    orient = orientation(cloud, up=up, viewpoint=viewpoint, warn=False)  # warned once there is a result
    cloud = orient.apply(cloud)
    probe = functools.partial(_crease_probe, k=k, radius=radius, window=window, scale=scale, rng=rng)
    change = None
    if reference is not None:  # a frame of a fixed camera: pixel against pixel (curvskel.core.change)
        reference, change = match_reference(reference, cloud)
        if change is not None and method != "paper":  # pixels compared within one surface of each
            surfaces = functools.partial(scene_surfaces, probe=probe, min_points=min_points, rng=rng)
            reference.segment(surfaces)  # once
            change = dataclasses.replace(change, surfaces=surfaces(cloud))
        if change is not None:  # seen in both and not behind an occluder; the rest: other surfaces
            seen, cloud = Others(cloud.points[cloud.valid], cloud.viewpoint), dataclasses.replace(cloud, valid=change.kept)
            _check_size(cloud)
    vpts = cloud.points if cloud.n_valid == cloud.n_points else cloud.points[cloud.valid]
    n_dup = _check_duplicates(vpts)
    options = dict(k=k, radius=radius, window=window, seed_threshold=seed_threshold,
                   boundary_threshold=boundary_threshold, bins=bins, n_levels=n_levels, n_paths=n_paths,
                   min_points=min_points, min_depth=min_depth, footprint_fraction=footprint_fraction,
                   leaf=leaf, reference=reference, scale=scale, octaves=octaves, rng=rng, method=method,
                   plan=plan, orient=orient, n_dup=n_dup, change=change,
                   **({} if change is None or method == "paper" else {"others": seen}))
    if method == "paper" or plan is not None or reference is not None or choice.kind == "whole":
        result = _analyze_cloud(cloud, t0=t0, **options)
        if "change" in result.parameters:  # a fixed camera's frame, analysed whole
            result.parameters["change"]["gate"] = {"applied": False, "why": whole}
        warn_if_unsaid(orient)
        return result

    def run(part, stages=None, others=None):
        return _analyze_cloud(part, t0=method_clock(), stages=stages, others=others, **options)

    result = analyze_scene(cloud, choice, run, probe, min_points=min_points, rng=rng, t0=t0)
    warn_if_unsaid(orient)
    return result


def _analyze_cloud(cloud: PointCloud, *, t0, k, radius, window, seed_threshold, boundary_threshold, bins,
                   n_levels, n_paths, min_points, min_depth, footprint_fraction, leaf, reference, scale, octaves,
                   rng, method, plan, orient, n_dup, change=None, stages=None, others=None) -> Analysis:
    """Stages 2-9 on the whole of ``cloud`` (one surface), options checked by :func:`analyze`;
    from ``stages`` 2-3 when they were run already (the scene's crease test); ``others``: the
    points of the scene's other surfaces."""
    timings: dict[str, float] = {}
    pts, valid = cloud.points, cloud.valid

    # §2 and Eq. 1-5: neighbourhoods, the surface's plane, PCA curvature and normals
    if stages is None:
        stages = _first_stages(cloud, k, radius, window, rng, scale, plan, t0)
    nb, choice, field_, local, plane, sample = stages.nb, stages.choice, stages.field, stages.local, \
        stages.plane, stages.sample
    timings.update(stages.timings)
    stages = None  # the neighbourhoods are freed before the graph is built (nb below, if at all)
    # Eq. 6-7: histogram, Otsu and noise thresholds, level curves
    with _timed(timings, "threshold"):
        c = field_.curvature
        rule = (hysteresis_thresholds(c, bins=bins, seed_threshold=seed_threshold,
                                      boundary_threshold=boundary_threshold) if plan is None else
                hysteresis_thresholds(c, bins=bins, seed_threshold=plan.seed_threshold,
                                      boundary_threshold=plan.boundary_threshold))
        if method == "paper":  # one level, Otsu's (or the one given), seeds and bounds the regions
            eps = float(seed_threshold if seed_threshold is not None else max(rule["otsu"], ROUNDOFF_CURVATURE))
            rule = dict(rule, seed=eps, boundary=eps)
        levels = curvature_levels(c, rule["boundary"], n_levels=n_levels)
    displacement = displacement_noise = None
    if reference is not None:  # an undeformed scan: footprints measured as displacement from it
        with _timed(timings, "reference"):
            reference, displacement, displacement_noise = _displacement(reference, cloud, plane, local.parameters,
                                                                        change, rng)
    # Fig. 5: coarser curvature scales, for deformations wider than the first scale sees
    with _timed(timings, "scales"):
        noise_curvature = _noise_curvature(local.noise, local.reach, choice, cloud.units)
        if octaves is None:
            # against a reference scan the displacement's own candidates (patches of significant
            # displacement, of any width) find what the coarser curvature scales would
            octaves = MAX_OCTAVES if choice is not None and displacement is None else 0
        scales = (_coarser_scales(cloud, plane, sample, local, octaves, bins) if plan is None else
                  curvature_scales(cloud, local.reach, local.spacing, extent=plan.extent, direction=plane.normal,
                                   frozen=plan.scales))
    # §3.2, "Initialization": octree leaves and their 26-adjacency (pixels: 8-adjacency); built
    # after the coarser scales, so that their working memory and the graph's never add up
    with _timed(timings, "adjacency"):
        graph, adjacency_info = _adjacency(cloud, leaf, local.spacing)
        graph = graph if change is None else reference.joint(graph, change)  # one surface in both images
    clusters = None
    height = _heights(cloud, plane)
    if method == "paper":  # lines 14-30 and Sect. 3.2 as written (curvskel.core.paper)
        with _timed(timings, "paper"):
            deformations, region_labels, boundary_mask, rejected, clusters = _paper(
                cloud, c, graph, rule["seed"], levels, plane, field_, nb, local, n_paths, min_points,
                height if displacement is None else displacement, displacement)
    else:
        # §3.1-3.2, lines 14-25: regions grown from the critical points, their footprints
        with _timed(timings, "regions"):
            search = find_regions(pts, c, graph, seed_threshold=rule["seed"], boundary_threshold=rule["boundary"],
                                  radius=local.reach, valid=valid, up=plane.normal, others=others,
                                  footprint_fraction=footprint_fraction, min_points=min_points,
                                  min_depth=min_depth, displacement=displacement, scales=scales, noise=local.noise,
                                  **({} if displacement_noise is None else
                                     {"footprint": NoisyFootprint(*displacement_noise)}),
                                  survey=(plan.region_numbers() if plan is not None else
                                          {"median": rule["median"], "sigma": rule["sigma"]}),
                                  # pooled height evidence with the automatic scale, as the coarser
                                  # scales (a scale given is that scale's curvature: the paper's Fig. 5),
                                  # and a measured noise to weigh it against (quantized depth can leave
                                  # every 12-point fit exact: noise 0)
                                  heights=height if choice is not None and displacement is None and
                                  plan is None and local.noise > 0 else None)
        # lines 26-30 and §4.1: the curvature skeleton of each region, and its description
        with _timed(timings, "skeleton_and_describe"):
            deformations, region_labels, boundary_mask = _deformations(cloud, c, graph, search, field_, nb,
                                                                       local, n_paths, displacement)
        rejected = search.rejected
    timings["total"] = method_clock() - t0

    parameters = _parameters(cloud, local, choice, adjacency_info, scales, reference, n_dup, noise_curvature,
                             bins=bins, n_levels=n_levels, n_paths=n_paths, min_points=min_points,
                             min_depth=min_depth, footprint_fraction=footprint_fraction,
                             seed_threshold=seed_threshold, boundary_threshold=boundary_threshold,
                             rng=rng, octaves=octaves, method=method)
    parameters["orientation"] = orient.to_dict()
    if change is not None:  # the per-pixel comparison: what was compared, left out, and its noise
        parameters["change"] = {**reference.to_dict(), **change.to_dict()}
    if plan is not None:
        parameters["plan"] = plan.to_dict()
    thresholds = {"otsu": rule["otsu"], "noise_floor": rule["noise_floor"], "seed_floor": rule["seed_floor"],
                  "seed": float(rule["seed"]), "boundary": float(rule["boundary"]),
                  "levels": level_edges(c, rule["boundary"], n_levels).tolist(), "bins": bins}
    return Analysis(cloud, parameters, field_, rule["histogram"], thresholds, levels, region_labels,
                    boundary_mask, height, plane, deformations, rejected, timings,
                    displacement, clusters)


# -- the steps of analyze, in its order ----------------------------------------------------


def _anchored(plan) -> bool:
    """Whether the cell grids of this call already start at the plan's anchor."""
    if not isinstance(plan, SurveyPlan):
        return True  # _planned says what is wrong with it
    origin = current_origin()
    return origin is not None and bool(np.array_equal(origin, np.asarray(plan.anchor, dtype=np.float64)))


def _check_size(cloud: PointCloud) -> None:
    if cloud.n_valid < MIN_CLOUD_POINTS:
        raise ValueError(
            f"the cloud has {cloud.n_valid} valid points; at least {MIN_CLOUD_POINTS} are needed "
            "to fit a surface and find a deformation on it"
        )


def _planned(plan, cloud: PointCloud, given: dict):
    """The ``scale`` and ``leaf`` a :class:`~curvskel.core.plan.SurveyPlan` fixes (an error
    when an option it decides is given too, or the cloud is organized)."""
    if not isinstance(plan, SurveyPlan):
        raise TypeError(f"`plan` must be a SurveyPlan (from curvskel.core.plan.survey_plan); got {type(plan).__name__}")
    clash = [name for name, v in given.items() if v is not None]
    if clash:
        raise ValueError(f"`plan` fixes the scale, leaf, thresholds and coarser scales; do not give "
                         f"{', '.join('`' + n + '`' for n in clash)} with it")
    if cloud.organized:
        raise ValueError("`plan` is for unstructured clouds (a survey's points); analyse an organized frame without it")
    return plan.scale, plan.leaf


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
    else:  # no lengths stored: every stage takes them from the points (a quarter of the float32 memory)
        connected = adjacency_connected(pts, LEAF_SPACINGS * spacing, valid=valid, lengths=False)
        graph = connected.graph
        adjacency_info.update(leaf=connected.leaf, largest_fraction=connected.largest_fraction,
                              leaves_tried=[list(t) for t in connected.tried])
    return graph, adjacency_info


def _displacement(reference, cloud: PointCloud, plane: Plane, nb_parameters, change=None, rng=0):
    """The reference surface (a cloud analysed with this cloud's neighbourhoods) and the
    displacement of every point from it, and its noise per point (None: measured on it).
    A fixed camera's reference is compared pixel by pixel (:mod:`curvskel.core.change`)."""
    if change is not None:
        return (reference, *reference.displacement(cloud, change, nb_parameters, rng))
    if not isinstance(reference, ReferenceSurface):
        # the same neighbourhoods as this cloud's: {"k": .}, {"radius": .} or {"window": .}
        scale_kw = {key: v for key, v in nb_parameters.items() if key in ("k", "radius", "window")}
        reference = reference_surface(reference, direction=plane.normal, viewpoint=cloud.viewpoint,
                                      units=cloud.units, **scale_kw)
    return reference, reference.displacement(cloud.points, cloud.valid), None


def _coarser_scales(cloud: PointCloud, plane: Plane, sample, local: _Scale, octaves, bins):
    if not octaves:
        return []
    uv = plane.project(sample)
    extent = float(min(np.ptp(uv[:, 0]), np.ptp(uv[:, 1])))
    return curvature_scales(cloud, local.reach, local.spacing, extent=extent,
                            window=local.parameters.get("window"), direction=plane.normal,
                            octaves=octaves, bins=bins)


def _deformations(cloud: PointCloud, c, graph, search, field_, nb, local: _Scale, n_paths, displacement):
    """A :class:`Deformation` per region (its skeleton and description), the region label of
    every point and the boundary points' mask."""
    pts = cloud.points
    areas = local.areas
    if areas is None:  # image windows: only the deformations' points are measured
        areas = point_areas(pts, nb, rows=np.concatenate([r.indices for r in search.regions] + [[]]).astype(np.int64),
                            normals=field_.normals)
    deformations = []
    region_labels = np.full(cloud.n_points, -1, dtype=np.int32)
    boundary_mask = np.zeros(cloud.n_points, dtype=bool)
    for i, reg in enumerate(search.regions):
        skel = curvature_skeleton(pts, graph, reg.indices, reg.critical, reg.boundary_indices, n_paths=n_paths,
                                  plane=reg.plane)
        desc = describe_region(pts, c, reg, skel, areas, radius=local.reach, displacement=displacement)
        deformations.append(Deformation(i, reg, skel, desc))
        region_labels[reg.indices] = i
        boundary_mask[reg.boundary_indices] = True
    return deformations, region_labels, boundary_mask


def _paper(cloud: PointCloud, c, graph, epsilon, levels, plane, field_, nb, local: _Scale, n_paths, min_points,
           heights, displacement):
    """The paper mode's deformations (:mod:`curvskel.core.paper`), as :func:`_deformations` gives
    the default's, with the rejected counts and the level-curve clusters."""
    pts = cloud.points
    clusters = level_clusters(levels, graph, points=pts, plane=plane)
    found, rejected = paper_deformations(pts, c, graph, epsilon, clusters, plane, heights=heights,
                                         radius=local.reach, min_points=min_points, n_paths=n_paths,
                                         noise=plane.residual)
    areas = local.areas
    if areas is None:
        rows = np.concatenate([r.indices for r, _, _ in found] + [[]]).astype(np.int64)
        areas = point_areas(pts, nb, rows=rows, normals=field_.normals)
    deformations = []
    region_labels = np.full(cloud.n_points, -1, dtype=np.int32)
    boundary_mask = np.zeros(cloud.n_points, dtype=bool)
    for i, (reg, boundary, paper) in enumerate(found):
        skel = curvature_skeleton(pts, graph, reg.indices, reg.critical, boundary, n_paths=n_paths, plane=plane)
        desc = describe_region(pts, c, reg, skel, areas, radius=local.reach, displacement=displacement)
        deformations.append(Deformation(i, reg, skel, desc, paper))
        region_labels[reg.indices] = i
        boundary_mask[boundary] = True
    return deformations, region_labels, boundary_mask, rejected, clusters


def _heights(cloud: PointCloud, plane: Plane):
    """Height of every valid point over the base plane (NaN elsewhere)."""
    pts, valid = cloud.points, cloud.valid
    height = np.full(cloud.n_points, np.nan)
    for start in range(0, cloud.n_points, _HEIGHT_BLOCK):  # no (N, 3) temporaries at the call's end
        block = slice(start, start + _HEIGHT_BLOCK)
        height[block] = np.where(valid[block], plane.height(pts[block]), np.nan)
    return height


def _parameters(cloud: PointCloud, local: _Scale, choice, adjacency_info, scales, reference, n_dup,
                noise_curvature, **options) -> dict:
    """Everything needed to repeat the run (``Analysis.parameters``)."""
    nb_params = {"method": local.method, "value": next(iter(local.parameters.values())),
                 "search": local.parameters.get("search"),
                 "automatic": choice is not None, "reach": local.reach,
                 "median_size": local.median_size}
    if choice is not None:
        nb_params["choice"] = choice.to_dict()
    o = options
    return {
        "curvskel_version": __version__,
        "neighborhood": nb_params,
        "spacing": local.spacing,
        "adjacency": adjacency_info,
        "bins": o["bins"], "n_levels": o["n_levels"], "n_paths": o["n_paths"], "min_points": o["min_points"],
        "min_depth": o["min_depth"], "footprint_fraction": o["footprint_fraction"],
        "seed_threshold": o["seed_threshold"], "boundary_threshold": o["boundary_threshold"], "rng": o["rng"],
        "n_duplicates": n_dup,
        "noise": local.noise, "noise_curvature": noise_curvature,
        "reference": None if reference is None else (reference.source or "given"),
        "octaves": o["octaves"],
        "scales": [{"radius": local.reach, "step": 1}] + [sc.to_dict() for sc in scales],
        "threads": threads_record(),  # how the kernels ran (not what they computed)
        "method": o["method"],
    }
