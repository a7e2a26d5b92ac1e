"""``analyze_tiled``: a survey cut into tiles, each a task, the results written as tiles finish.

The stages: the cut (:mod:`._cut`, a second epoch's in :mod:`._epochs`), the plan
(:func:`plan_tiles`), the tiles as tasks (:mod:`._schedule`, each tile :func:`~._task.analyze_tile`),
then the survey's result assembled here and its files written (:mod:`._outputs`, :mod:`._points`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._kernels.compiling import method_clock
from .._version import __version__
from ..cloud import PointCloud
from ..core.defaults import HISTOGRAM_BINS, N_LEVELS
from ..core.plan import SurveyPlan, survey_plan
from ..io._atomic import child
from ..io.output import held, json_ready, output_errors, staged
from ._cut import TileGrid, cut_survey, read_cut, read_window, survey_identity
from ._epochs import REFERENCE_CELLS, cut_reference
from ._outputs import pop_features, write_outlines, write_survey_report
from ._points import POINTS_DIR, assemble_points, tile_points_path
from ._schedule import run_tiles, tiles_key, write_json
from ._task import tile_halo

__all__ = ["TiledAnalysis", "analyze_tiled", "plan_tiles", "PLAN_POINTS", "PLAN_TILES", "TILES_DIR"]

#: The work folder inside ``out``: the cut survey (``cells/``), the plan and one file per finished tile.
TILES_DIR = "tiles"
#: Tiles the plan is decided on when none is given (spread evenly over the survey) ...
PLAN_TILES = 4
#: ... the central square of each, so that they hold about this many points together.
PLAN_POINTS = 1_000_000
#: A tile's window (its square and the halo) may hold at most this many times the square's area.
MAX_WINDOW_RATIO = 25.0
#: The analyze options a tiled run passes on (the plan fixes the rest).
TILE_OPTIONS = (
    "bins",
    "n_levels",
    "n_paths",
    "min_points",
    "min_depth",
    "footprint_fraction",
    "rng",
    "up",
)


@dataclass(frozen=True, eq=False)
class TiledAnalysis:
    """What :func:`analyze_tiled` found.

    Attributes
    ----------
    deformations : list of dict
        Every deformation once, as in ``analysis.json`` (indices into the
        survey's points, in file order), with ``tile`` (the one that owns its
        critical point) and ``footprint`` (its points).
    plan : SurveyPlan
        The whole-survey decisions every tile was analysed with.
    grid : TileGrid
        The tiles.
    halo : float
        The halo around each tile (:func:`~curvskel.tiles.tile_halo`).
    tiles : list of dict
        Per tile: its window, points, times its window grew, deformations, seconds.
    parameters : dict
        Everything that produced the result (``analysis.json``'s ``parameters``).
    n_computed, n_reused : int
        Tiles analysed by this call, and taken from an interrupted run's results.
    features : list of dict
        The GeoJSON Feature of every deformation's outline (``deformations.geojson``),
        in the survey's coordinates.
    """

    deformations: list
    plan: SurveyPlan
    grid: TileGrid
    halo: float
    tiles: list
    parameters: dict
    n_computed: int = 0
    n_reused: int = 0
    timings: dict = field(default_factory=dict)
    features: list = field(default_factory=list)

    @property
    def n_deformations(self) -> int:
        return len(self.deformations)

    def to_dict(self) -> dict:
        """The ``analysis.json`` document of the survey."""
        return {
            "curvskel_version": __version__,
            "input": self.parameters["input"],
            "parameters": self.parameters,
            "n_deformations": self.n_deformations,
            "tiles": [
                {k: v for k, v in t.items() if k not in ("deformations", "parameters")}
                | {"n_deformations": len(t["deformations"])}
                for t in self.tiles
            ],
            "timings_s": self.timings,
            "deformations": self.deformations,
        }


def plan_tiles(
    cells,
    grid: TileGrid,
    counts: dict,
    *,
    n_tiles: int = PLAN_TILES,
    rng: int = 0,
    up=None,
    **kwargs,
) -> SurveyPlan:
    """The survey plan decided on ``n_tiles`` whole tiles spread over the survey.

    The sampling rule: among the tiles holding at least half the median
    tile's points (no sliver at the survey's edge), ``n_tiles`` at evenly
    spaced positions of their (i, j) order; of each, the central square
    holding its share of ``PLAN_POINTS`` (the whole tile when smaller); their
    points together, at full density, in survey order. The grid anchor is the
    survey's lowest corner and the ladder's extent its smaller XY side. With
    ``up``, the base plane's normal is on that side (as ``analyze(up=...)``).
    """
    names = sorted(counts, key=lambda k: tuple(map(int, k.split("_"))))
    sizes = np.array([counts[k] for k in names], dtype=np.float64)
    full = [k for k, s in zip(names, sizes, strict=True) if s >= 0.5 * np.median(sizes)]
    picks = [full[int(round(t))] for t in np.linspace(0, len(full) - 1, min(n_tiles, len(full)))]
    picks = list(dict.fromkeys(picks))
    share = min(1.0, PLAN_POINTS / max(1.0, float(sum(counts[k] for k in picks))))
    half = 0.5 * grid.size * np.sqrt(share)
    parts = []
    for name in picks:
        x0, y0, x1, y1 = grid.core(*map(int, name.split("_")))
        cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
        parts.append(read_window(cells, grid, (cx - half, cy - half, cx + half, cy + half)))
    pts = np.concatenate([p for p, _ in parts])
    gid = np.concatenate([g for _, g in parts])
    pts = pts[np.argsort(gid, kind="stable")]
    extent = float(min(grid.hi[0] - grid.lo[0], grid.hi[1] - grid.lo[1]))
    sample = {
        "rule": f"the central {2 * half:.6g} x {2 * half:.6g} square of {len(picks)} tiles spread evenly "
        "over the survey (of those with at least half the median tile's points)",
        "tiles": [list(map(int, n.split("_"))) for n in picks],
        "n_points": int(len(pts)),
    }
    data = pts if up is None else PointCloud.from_points(pts, up=up)
    return survey_plan(data, anchor=grid.lo, extent=extent, rng=rng, sample=sample, **kwargs)


def analyze_tiled(
    data,
    tile: float,
    *,
    out=None,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    plan: SurveyPlan | None = None,
    resume: bool = False,
    progress: Callable[[int, int], None] | None = None,
    keep_cells: bool = False,
    per_point: bool = True,
    las: bool = True,
    npz: bool | None = None,
    report: bool = False,
    reference=None,
    distance: str = "nearest",
    registration_error: float = 0.0,
    **options,
) -> TiledAnalysis:
    """Analyse a survey tile by tile (each tile a task), with one plan for all of them.

    Parameters
    ----------
    data : str or os.PathLike, PointCloud or (N, 3) array_like
        A LAS/LAZ file (streamed by chunks: no process holds more than a
        chunk, or its tiles' windows), any other cloud file (read whole,
        then cut) or a cloud in memory.
    tile : float
        Side of the square XY tiles, in the cloud's units.
    out : str or os.PathLike, optional
        Result folder: ``analysis.json`` of the whole survey (whole or absent,
        as :func:`~curvskel.io.write_results`) and ``tiles/``: the cut survey,
        the plan, one ``TILE.json`` per finished tile (written as it finishes:
        the per-tile manifest ``resume`` reads). Default: a temporary folder.
    client : dask.distributed.Client, optional
        Run the tiles on this client's cluster.
    workers : int, optional
        Else on a ``LocalCluster`` of this many processes (0 or None: in this process).
    scheduler : str, optional
        Else on the scheduler at this address.
    plan : SurveyPlan, optional
        The whole-survey decisions (:func:`curvskel.core.plan.survey_plan`);
        default :func:`plan_tiles` (a few whole tiles).
    resume : bool, optional
        Keep the cut survey, the plan and every finished tile of an
        interrupted run into ``out`` made with the same input, tile and options.
    progress : callable, optional
        Called ``progress(done, total)`` as tiles finish.
    keep_cells : bool, optional
        Keep ``tiles/cells`` (the cut survey) after a complete run.
    per_point : bool, optional
        Write the per-point results into ``out`` (default), in the survey's point
        order, assembled chunk by chunk from the files the tiles write as they
        finish (:mod:`curvskel.tiles._points`): for LAS/LAZ input ``points.las`` /
        ``points.laz``, a copy of the input (every dimension, VLR and the point
        format kept) plus ``deformation``, ``curvature``, ``boundary`` and
        ``height``, as an untiled run writes it; ``points.npz`` (the arrays of an
        untiled one, stored) for other input or with ``npz``.
    las : bool, optional
        With ``per_point``, the LAS/LAZ file for LAS/LAZ input (default).
    npz : bool, optional
        With ``per_point``, ``points.npz`` too. Default: only when no LAS/LAZ file
        is written (it is 98 bytes a point: 9.8 GB at 10⁸ points).
    report : bool, optional
        With ``per_point``, also ``report.html`` (``curvskel[report]``): the untiled
        report of the survey decimated for display (one point in
        ``ceil(n / MAX_VIEW_POINTS)`` and every point of a deformation).
    reference : str or os.PathLike, PointCloud or (N, 3) array_like, optional
        A second epoch of the survey (before, the scan being after), in the same
        frame: bucketed into the scan's tiles (a LAS/LAZ file in one chunked
        pass) and compared tile by tile (:mod:`curvskel.tiles._epochs`): each tile
        reads the reference over its window grown by the reference's
        neighbourhood radius; the per-point ``displacement`` (and with M3C2
        ``m3c2_distance``, ``lod95``, ``significant``) go into the per-point files.
    distance : {"nearest", "m3c2"}, optional
        With ``reference``: as ``curvskel analyze --reference --distance``.
    registration_error : float, optional
        With ``distance="m3c2"``: added to every LoD95.
    **options
        ``bins``, ``n_levels``, ``n_paths``, ``min_points``, ``min_depth``,
        ``footprint_fraction``, ``rng`` and ``up`` of :func:`~curvskel.analyze`.
        ``up`` (the side of the surface that is up: dents go the other way) is
        decided once for the survey: the plan's base plane faces it and every
        tile is analysed with it; a given ``plan`` must face it. Default: the
        ``up`` of a PointCloud given, +z for a LAS/LAZ file (as ``analyze``
        orients a cloud read from one), else each tile's own rules.

    Returns
    -------
    TiledAnalysis

    Notes
    -----
    ``out`` always receives ``deformations.geojson`` and ``outlines.csv`` (every
    deformation's outline, traced by the tile owning it, in the survey's
    coordinates) and, when the LAS/LAZ header declares a CRS, ``deformations.prj``;
    the GeoJSON carries an EPSG code as its legacy ``crs`` member.

    Halo rule: every tile is analysed on its square grown on each side by
    ``tile_halo(plan)`` = the curvature's support (the coarsest radius of the
    plan's ladder plus its voxel's diagonal) + the footprint's reach
    (``REACH_RADII`` first-scale radii, the reference ring and the widened
    candidate, plus the height smoothing's graph rings). A deformation is
    reported by the tile owning its critical point; one whose measurement
    (at the radius of the scale that measured it) reaches past the window's
    edge, or a cut one that could claim its points, grows the window on
    those sides (:func:`~curvskel.tiles.analyze_tile`). Indices in the result
    are into the survey's valid points in file (array) order.
    """
    bad = sorted(set(options) - set(TILE_OPTIONS))
    if bad:
        raise TypeError(
            f"analyze_tiled takes the analyze options {', '.join(TILE_OPTIONS)}; got {', '.join(bad)}"
        )
    if options.get("up") is None:  # the side the input states (as analyze's rules read it)
        options.pop("up", None)
        if getattr(data, "up", None) is not None:
            options["up"] = data.up
    stated = options.get("up") is not None
    if not stated and _las_path(data) is not None:
        # A LAS/LAZ survey: +z, the rule analyze applies to a cloud read from one
        options["up"] = (
            0.0,
            0.0,
            1.0,
        )
    if options.get("up") is not None:
        options["up"] = _unit(options["up"])
        if stated and plan is not None and float(np.dot(plan.plane.normal, options["up"])) <= 0:
            raise ValueError(
                "the given plan's base plane faces away from `up`; make the plan with that side "
                "up (survey_plan(PointCloud.from_points(points, up=up)))"
            )
    tile = float(tile)
    if not np.isfinite(tile) or tile <= 0:
        raise ValueError(f"`tile` must be a positive tile side in the cloud's units; got {tile:g}")
    t0 = method_clock()
    tmp = None
    if out is None:
        tmp = out = tempfile.mkdtemp(prefix="curvskel-tiles-")
        per_point = False  # nothing is written: no per-point files either
    out = Path(out)
    work = out / TILES_DIR
    cells = work / "cells"
    lock = None
    try:
        lock = held(out)  # one writer in out, from the cut to the commit
        with output_errors(out):
            child(out, TILES_DIR)  # a symlink named tiles is replaced, never written through
            work.mkdir(parents=True, exist_ok=True)
            identity = survey_identity(data, tile)
            timings: dict[str, float] = {}
            t = method_clock()
            done = read_cut(cells, identity) if resume else None
            if done is None:
                if not resume and work.exists():
                    for p in work.glob("tile_*.json"):
                        p.unlink()
                    shutil.rmtree(work / POINTS_DIR, ignore_errors=True)
                grid = cut_survey(data, cells, tile, identity)
                counts = read_cut(cells, identity)[1]  # type: ignore[index]  # cut_survey() has just written it
            else:
                grid, counts = done
            timings["cut"] = method_clock() - t
            t = method_clock()
            saved = work / "plan.json"
            if plan is None and resume and saved.exists():
                doc = json.loads(saved.read_text(encoding="utf-8"))
                same = doc.get("input") == identity and doc.get("up") == json_ready(
                    options.get("up")
                )
                plan = SurveyPlan.from_dict(doc["plan"]) if same else None
            if plan is None:
                plan = plan_tiles(
                    cells, grid, counts, rng=options.get("rng", 0), up=options.get("up")
                )
            write_json(saved, {"plan": plan.to_dict(), "input": identity, "up": options.get("up")})
            timings["plan"] = method_clock() - t
            t = method_clock()
            halo = tile_halo(plan)
            _check_halo(grid, halo)
            against = None
            if reference is not None:  # the second epoch, bucketed into the scan's tiles
                against = cut_reference(
                    reference,
                    work,
                    grid,
                    tile,
                    identity,
                    plan,
                    halo,
                    distance,
                    registration_error,
                    resume,
                )
                timings["reference_cut"] = method_clock() - t
                t = method_clock()
            key = tiles_key(
                plan,
                grid,
                options if against is None else {**options, "reference": against["record"]},
                identity,
            )
            result = run_tiles(
                cells,
                grid,
                counts,
                plan,
                options,
                key,
                work,
                client=client,
                workers=workers,
                scheduler=scheduler,
                resume=resume,
                progress=progress,
                per_point=per_point,
                reference=None
                if against is None
                else {k: against[k] for k in ("cells", "settings", "source")},
            )
            records, n_computed, n_reused = result
            timings["tiles"] = method_clock() - t
            timings["total"] = method_clock() - t0
            tiled = _assemble(
                records, plan, grid, halo, options, identity, key, n_computed, n_reused, timings
            )
            if against is not None:
                tiled.parameters["reference"] = against["record"]
            if tmp is None:
                stage = staged(out)
                with stage:
                    t = method_clock()
                    written = write_outlines(
                        stage.path, tiled.features, "m", __version__, _las_path(data)
                    )
                    timings["outlines"] = method_clock() - t
                    if per_point:
                        t = method_clock()
                        with_las = las and _las_path(data) is not None
                        assembled = _per_point(
                            data,
                            work,
                            stage.path,
                            tiled,
                            plan,
                            options,
                            with_las,
                            not with_las if npz is None else bool(npz),
                            report,
                        )
                        written += assembled["written"]
                        timings["points"] = method_clock() - t
                        timings.update({f"points_{k}": v for k, v in assembled["seconds"].items()})
                        if report:
                            t = method_clock()
                            written.append(
                                write_survey_report(
                                    stage.path / "report.html",
                                    tiled,
                                    assembled,
                                    plan,
                                    int(options.get("n_levels", N_LEVELS)),
                                )
                            )
                            timings["report"] = method_clock() - t
                    tiled.parameters["outputs"] = [p.name for p in written]
                    write_json(stage.path / "analysis.json", tiled.to_dict())
            if not keep_cells:
                shutil.rmtree(cells, ignore_errors=True)
                shutil.rmtree(work / REFERENCE_CELLS, ignore_errors=True)
            return tiled
    finally:
        if lock is not None:
            lock.release()
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _unit(up) -> tuple:
    """``up`` as a unit vector (a tuple: recorded in the parameters and the tiles' key)."""
    u = np.asarray(up, dtype=np.float64)
    if u.shape != (3,) or not np.isfinite(u).all() or not np.linalg.norm(u) > 0:
        raise ValueError(f"`up` must be 3 finite numbers (x, y, z), not all zero; got {up!r}")
    return tuple(float(v) for v in u / np.linalg.norm(u))


def _las_path(data):
    """``data`` when it is a LAS/LAZ file's path, else None."""
    if isinstance(data, (str, os.PathLike)) and Path(data).suffix.lower() in (".las", ".laz"):
        return data
    return None


def _per_point(
    data,
    work: Path,
    stage: Path,
    tiled: TiledAnalysis,
    plan,
    options,
    with_las: bool,
    npz: bool,
    report: bool,
) -> dict:
    """The tiles' per-point files assembled into ``stage``: the LAS/LAZ result and ``points.npz``."""
    from ..viz._report_view3d import MAX_VIEW_POINTS

    points = work / POINTS_DIR
    files = [tile_points_path(points, *rec["tile"]) for rec in tiled.tiles if rec.get("n_core")]
    return assemble_points(
        files,
        work,
        stage,
        tiled.tiles,
        tiled.deformations,
        n_points=tiled.grid.n_points,
        boundary_threshold=plan.boundary_threshold,
        n_levels=int(options.get("n_levels", N_LEVELS)),
        las_source=_las_path(data) if with_las else None,
        npz=npz,
        bins=int(options.get("bins", HISTOGRAM_BINS)) if report else None,
        view_points=MAX_VIEW_POINTS if report else None,
    )


def _check_halo(grid: TileGrid, halo: float) -> None:
    """An error when every tile would read far more of its neighbours' points than its own."""
    if grid.nx * grid.ny > 1 and (grid.size + 2 * halo) ** 2 > MAX_WINDOW_RATIO * grid.size**2:
        raise ValueError(
            f"`tile` = {grid.size:g} is small against the halo of {halo:.3g} the plan needs "
            f"(its curvature scales and footprints): each tile would read over {MAX_WINDOW_RATIO:g} "
            f"times its own points; give a tile of at least {2 * halo / (np.sqrt(MAX_WINDOW_RATIO) - 1):.3g}"
        )


def _assemble(
    records, plan, grid, halo, options, identity, key, n_computed, n_reused, timings
) -> TiledAnalysis:
    found = []
    for rec in records:
        for d in sorted(rec["deformations"], key=lambda d: d["critical_point"]["index"]):
            found.append(d)
    for k, d in enumerate(found):
        d["id"] = k
    features = pop_features(found)
    parameters = {
        "curvskel_version": __version__,
        "input": identity,
        "tile": grid.size,
        "halo": halo,
        "grid": grid.to_dict(),
        "plan": plan.to_dict(),
        "options": dict(options),
        "key": key,
        "n_tiles": len(records),
    }
    return TiledAnalysis(
        found, plan, grid, halo, list(records), parameters, n_computed, n_reused, timings, features
    )
