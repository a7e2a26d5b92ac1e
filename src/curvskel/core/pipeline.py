"""``analyze``: one cloud in, deformations and their curvature skeletons out (stages 2-9).

Here are the options and where a cloud goes: onto a survey plan's cell grids, through the
change gate of a fixed camera, against a reference, into the scene's surfaces. Stages 2-9 on
one surface are :mod:`curvskel.core._surface_analysis`.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from .._kernels.cellgrid import current_origin, grid_origin
from .._kernels.compiling import method_clock, records_compile_time
from .._threads import blas_single_threaded
from ..cloud import PointCloud
from ..io import as_cloud
from ._checks import (
    _check_duplicates,
    _check_options,
    _check_paper_options,
    _Options,
    options_key,
)
from ._gate import gated_analysis
from ._stages import (  # noqa: F401 - the constant was defined here first
    NOISE_WARNING_CURVATURE,
    _crease_probe,
)
from ._surface_analysis import _analyze_cloud, reference_surface
from ._surround import Others
from .change import PixelReference, match_reference
from .defaults import HISTOGRAM_BINS, N_LEVELS
from .multiscale import MAX_OCTAVES  # noqa: F401 - documented as analyze's default
from .orientation import orientation, warn_if_unsaid
from .paper import check_method
from .plan import LEAF_SPACINGS, SurveyPlan
from .regions import FOOTPRINT_FRACTION, MIN_REGION_POINTS
from .result import Analysis, Deformation
from .scale import ScaleChoice
from .scene import analyze_scene, scene_surfaces
from .skeleton import N_PATHS
from .surfaces import surface_choice
from .threshold import (  # noqa: F401 - the two constants were defined here first
    BOUNDARY_SEED_FRACTION,
    ROUNDOFF_CURVATURE,
    CurvatureHistogram,
)

__all__ = [
    "Analysis",
    "Deformation",
    "analyze",
    "reference_surface",
    "MIN_CLOUD_POINTS",
    "LEAF_SPACINGS",
]

#: Fewer valid points than this cannot describe a surface with a deformation on it.
MIN_CLOUD_POINTS = 20


@blas_single_threaded
@records_compile_time
def analyze(
    data,
    *,
    k: int | None = None,
    radius: float | None = None,
    window: int | str | None = None,
    seed_threshold: float | None = None,
    boundary_threshold: float | None = None,
    bins: int = HISTOGRAM_BINS,
    n_levels: int = N_LEVELS,
    n_paths: int = N_PATHS,
    min_points: int = MIN_REGION_POINTS,
    min_depth: float | None = None,
    footprint_fraction: float = FOOTPRINT_FRACTION,
    leaf: float | None = None,
    reference=None,
    scale: ScaleChoice | None = None,
    octaves: int | None = None,
    rng: int = 0,
    intrinsics=None,
    depth_scale: float | None = None,
    method: str = "default",
    plan: SurveyPlan | None = None,
    surface="all",
    up=None,
    viewpoint=None,
    units: str | None = None,
    gate: bool = True,
) -> Analysis:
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
        a given ``k``, ``radius`` or ``window`` (the paper's single scale),
        with a ``reference``, whose displacement patches are candidates of
        any width already, and on a curved surface measured over its own
        quadric (:mod:`curvskel.core._base`), whose height patches are.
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
    options = _Options(
        k=k,
        radius=radius,
        window=window,
        seed_threshold=seed_threshold,
        boundary_threshold=boundary_threshold,
        bins=bins,
        n_levels=n_levels,
        n_paths=n_paths,
        min_points=min_points,
        min_depth=min_depth,
        footprint_fraction=footprint_fraction,
        leaf=leaf,
        scale=scale,
        octaves=octaves,
        rng=rng,
        method=method,
        surface=surface,
        up=up,
        viewpoint=viewpoint,
    )
    call = functools.partial(
        _analyze,
        data,
        options,
        reference=reference,
        plan=plan,
        intrinsics=intrinsics,
        depth_scale=depth_scale,
        units=units,
        gate=gate,
    )
    if plan is not None and not _anchored(plan):
        # Every cell grid starts at the plan's anchor, so that the grids of a part of a survey
        # (a tile) are the whole survey's.
        with grid_origin(plan.anchor):
            return call()
    return call()


def _analyze(
    data, options: _Options, *, reference, plan, intrinsics, depth_scale, units, gate: bool
) -> Analysis:
    """:func:`analyze` with its options in one record: the whole call, and each part the change
    gate analyses (a crop, the reference against itself)."""
    t0 = method_clock()
    if units is not None and isinstance(data, PointCloud) and units != data.units:
        raise ValueError(
            f"`units` {units!r}: this PointCloud's coordinates are in {data.units!r}; `units` "
            "names an array's unit (make the cloud with the unit it has instead)"
        )
    cloud = as_cloud(data, intrinsics=intrinsics, depth_scale=depth_scale, units=units or "m")
    _check_size(cloud)
    options = dataclasses.replace(options, method=check_method(options.method))
    method = options.method
    whole = "gate=False"  # why the frame is analysed whole, for parameters["change"]["gate"]
    if gate and isinstance(reference, PixelReference) and method != "paper" and plan is None:
        # An Analysis, or a str saying why the gate does not apply and the frame goes whole.
        whole = gated_analysis(_analyze_part, cloud, reference, options)
        if not isinstance(whole, str):
            return whole
    if method == "paper":
        options = dataclasses.replace(
            options, octaves=_check_paper_options(options.boundary_threshold, options.octaves)
        )
        if plan is not None:
            raise ValueError(
                "the paper mode takes no survey `plan` (a tiled analysis runs the default method)"
            )
    if plan is not None:
        options = _planned(plan, cloud, options, reference)
    options = _check_options(options)
    choice = surface_choice(options.surface, cloud)
    # The orientation's warning waits for the result, so that a failing analysis gives only its error.
    orient = orientation(cloud, up=options.up, viewpoint=options.viewpoint, warn=False)
    cloud = orient.apply(cloud)
    probe = _probe(options)
    change = seen = None
    if reference is not None:  # a frame of a fixed camera is compared pixel against pixel
        reference, change = match_reference(reference, cloud)
        if change is not None and method != "paper":
            # The pixels are compared within one surface of each image; the reference's
            # surfaces are found once, the frame's each time.
            change = dataclasses.replace(change, surfaces=_segmented(reference, options)(cloud))
        if change is not None:
            # Only the pixels seen in both images and not behind an occluder are analysed; the
            # frame's other points stand for the scene's other surfaces.
            seen, cloud = (
                Others(cloud.points[cloud.valid], cloud.viewpoint),
                dataclasses.replace(cloud, valid=change.kept),
            )
            _check_size(cloud)
    vpts = cloud.points if cloud.n_valid == cloud.n_points else cloud.points[cloud.valid]
    n_dup = _check_duplicates(vpts)
    if method == "paper" or plan is not None or reference is not None or choice.kind == "whole":
        result = _analyze_cloud(
            cloud,
            options,
            t0=t0,
            reference=reference,
            plan=plan,
            orient=orient,
            n_dup=n_dup,
            change=change,
            others=seen if method != "paper" else None,
        )
        if (
            "change" in result.parameters
        ):  # a fixed camera's frame, analysed whole: the gate says why
            result.parameters["change"]["gate"] = {"applied": False, "why": whole}
        warn_if_unsaid(orient)
        return result

    def run(part, stages=None, others=None):
        return _analyze_cloud(
            part,
            options,
            t0=method_clock(),
            reference=None,
            plan=None,
            orient=orient,
            n_dup=n_dup,
            stages=stages,
            others=others,
        )

    result = analyze_scene(
        cloud, choice, run, probe, min_points=options.min_points, rng=options.rng, t0=t0
    )
    warn_if_unsaid(orient)
    return result


def _probe(options: _Options):
    """The crease probe of the scene's surfaces at the call's scale."""
    return functools.partial(
        _crease_probe,
        k=options.k,
        radius=options.radius,
        window=options.window,
        scale=options.scale,
        rng=options.rng,
    )


def _segmented(reference: PixelReference, options: _Options):
    """Find ``reference``'s surfaces once per scale and options (:meth:`PixelReference.segment`);
    the function that finds a frame's."""
    surfaces = functools.partial(
        scene_surfaces, probe=_probe(options), min_points=options.min_points, rng=options.rng
    )
    reference.segment(
        surfaces,
        key=options_key(
            tuple(getattr(options, f) for f in ("k", "radius", "window", "scale", "rng"))
            + (options.min_points,)
        ),
    )
    return surfaces


def _analyze_part(cloud: PointCloud, reference: PixelReference, options: _Options) -> Analysis:
    """A part of a fixed camera's frame (a crop, or the reference itself) against ``reference``
    with the call's ``options``, not gated again: what the change gate analyses."""
    return _analyze(
        cloud,
        options,
        reference=reference,
        plan=None,
        intrinsics=None,
        depth_scale=None,
        units=None,
        gate=False,
    )


# -- the checks of analyze, in its order ---------------------------------------------------


def _anchored(plan) -> bool:
    """Whether the cell grids of this call already start at the plan's anchor."""
    if not isinstance(plan, SurveyPlan):
        return True  # _planned says what is wrong with it
    origin = current_origin()
    return origin is not None and bool(
        np.array_equal(origin, np.asarray(plan.anchor, dtype=np.float64))
    )


def _check_size(cloud: PointCloud) -> None:
    if cloud.n_valid < MIN_CLOUD_POINTS:
        raise ValueError(
            f"the cloud has {cloud.n_valid} valid points; at least {MIN_CLOUD_POINTS} are needed "
            "to fit a surface and find a deformation on it"
        )


def _planned(plan, cloud: PointCloud, o: _Options, reference) -> _Options:
    """``o`` with the ``scale`` and ``leaf`` a :class:`~curvskel.core.plan.SurveyPlan` fixes (an
    error when an option it decides is given too, or the cloud is organized)."""
    if not isinstance(plan, SurveyPlan):
        raise TypeError(
            f"`plan` must be a SurveyPlan (from curvskel.core.plan.survey_plan); got {type(plan).__name__}"
        )
    given = {
        "k": o.k,
        "radius": o.radius,
        "window": o.window,
        "scale": o.scale,
        "leaf": o.leaf,
        "octaves": o.octaves,
        "seed_threshold": o.seed_threshold,
        "boundary_threshold": o.boundary_threshold,
        "reference": reference,
    }
    clash = [name for name, v in given.items() if v is not None]
    if clash:
        raise ValueError(
            f"`plan` fixes the scale, leaf, thresholds and coarser scales; do not give "
            f"{', '.join('`' + n + '`' for n in clash)} with it"
        )
    if cloud.organized:
        raise ValueError(
            "`plan` is for unstructured clouds (a survey's points); analyse an organized frame without it"
        )
    return dataclasses.replace(o, scale=plan.scale, leaf=plan.leaf)
