"""A zoo of seeded camera scenes with exact truth: does ``analyze`` find the dent whatever else is in view?

GitHub issue "The camera sees a scene". Each :class:`SceneSpec` is one frame
of a pinhole depth camera looking at a table top at 30-60 degrees, with what
a real frame holds besides the dent: the floor beyond the table's edge,
flying pixels at depth edges, boxes and cans, the pressing finger, uniform
outliers and stray clusters, a weak dent beside a strong one, a broad
shallow dent; or an unorganized scan of a plate held by clamp blocks; or the
clutter alone. :func:`build` ray-casts it (:mod:`._scene_zoo_cast`) with the
camera noise of :class:`~curvskel.simulate.Camera` and returns the cloud with
its per-point truth; :func:`~curvskel.simulate._scene_zoo_score.score`
compares an analysis with it; ``benchmarks/accuracy/scene_zoo.py`` runs the whole zoo.
Like the robustness zoo (:mod:`curvskel.simulate._zoo`), whose dent shapes,
footprint rule and pass criteria it shares, it is a measuring instrument,
not a test to tune on.

Conventions
-----------
The world frame is the table's: the table top is ``z = 0`` with +z up,
towards the camera, and the origin is the *target*, the table point the
camera aims at (the image centre). The camera is
:class:`~curvskel.simulate.Camera`'s: its centre ``distance`` from the
target, its axis ``tilt`` from the table normal, displaced towards
``azimuth``; a frame's points are in camera coordinates (x right, y down, z
along the axis), invalid pixels NaN, the viewpoint the origin. Depth noise
is :math:`k z^2` Gaussian, then the inverse depth is quantized
(``Camera.sigma`` is a point's standard deviation). Pixels whose ray meets
nothing, or a surface more obliquely than ``Camera.max_incidence``, or
outside its depth range, are invalid.

Truth per point: ``surface``, the id of the true smooth surface it lies on
(``surfaces`` names them: the table top and each side of its slab, the
floor, each face of a box, each can's side and top, the indenter); -1 for
flying pixels, outliers and stray clusters. Per deformation: its host
surface, its own displacement at every point of that surface (along the
normal facing the camera: dents negative), its footprint
(:func:`~curvskel.simulate._zoo.footprint_labels` with each point's own
noise along that normal, as the displacement is: a depth error
:math:`\\delta z` moves a point by :math:`\\delta z\\,\\mathbf r`, so by
:math:`\\delta z\\,|\\mathbf r \\cdot \\mathbf n|` along the normal) and its depth: ``depths`` the analytic extreme, ``visible_depths``
the extreme over the host's visible points (they differ only where
something, the indenter for instance, hides the deepest point; the score
uses the visible one).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ._camera import Camera, noisy_depth
from ._indenters import Fingertip
from ._scene_zoo_cast import Ball, Capsule, Disc, Face, Side, cast, own_sum
from ._scene_zoo_score import score, score_labelled
from ._scene_zoo_shapes import (
    CLUSTER_DEPTH_FRACTION,
    CLUSTER_RADIUS_PX,
    CLUSTER_SPREAD,
    FLYING_MIN_JUMP,
    FLYING_MIX,
    OUTLIER_NEAR_FRACTION,
    SCENE_AXES,
    Box,
    Can,
    SceneSpec,
)
from ._scene_zoo_specs import scene_zoo_specs
from ._zoo import footprint_labels
from ._zoo_shapes import Cap, Compact, Gaussian, Punch

__all__ = [
    "SCENE_AXES",
    "CLUTTER",
    "Box",
    "Can",
    "SceneSpec",
    "BuiltScene",
    "build",
    "camera_of",
    "isolate",
    "scene_zoo_specs",
    "score",
    "score_labelled",
]

#: The indenter may not sink into the table deeper than this (m) anywhere.
_PENETRATION_TOL = 1e-7
_Z = np.array([0.0, 0.0, 1.0])
#: Codes of :attr:`BuiltScene.clutter`.
CLUTTER = {"none": 0, "flying": 1, "outlier": 2, "cluster": 3}


@dataclass(frozen=True, eq=False)
class BuiltScene:
    """A built scene and its per-point truth (metres).

    Attributes
    ----------
    spec : SceneSpec
    cloud : PointCloud
        Organized (``output="frame"``) or an ``(N, 3)`` scan.
    surface : (N,) ndarray of int32
        True surface of each point, -1 for flying pixels, outliers, stray
        clusters and invalid pixels.
    surfaces : tuple of str
        Name of each surface id.
    labels : (N,) ndarray of int32
        Deformation whose footprint holds the point, -1 none.
    own : (K, N) ndarray of float64
        Each deformation's own displacement (0 off its host surface).
    hosts : tuple of int
        Surface id holding each deformation.
    depths, visible_depths : tuple of float
        Signed depth of each deformation, analytic and as visible.
    noise : (N,) ndarray of float64
        Standard deviation of each point's noise along its surface's normal,
        :math:`\\sigma_z |\\mathbf r \\cdot \\mathbf n|` with :math:`\\sigma_z`
        ``Camera.sigma`` and :math:`\\mathbf r` the pixel's ray scaled to unit
        depth; :math:`\\sigma_z` for points on no surface; NaN where invalid.
    clutter : (N,) ndarray of int8
        What a point on no surface is: :data:`CLUTTER` (0 a surface point or
        an invalid pixel, 1 a flying pixel, 2 a uniform outlier, 3 a stray
        cluster's point; a later draw overrides an earlier one).
    depth : (N,) ndarray of float64
        True camera depth before noise (NaN where invalid); the drawn depth of
        an outlier, flying pixel or cluster point.
    parameters : dict
        JSON-ready: the spec, the camera, N, the surfaces.
    """

    spec: SceneSpec
    cloud: PointCloud
    surface: NDArray[np.int32]
    surfaces: tuple[str, ...]
    labels: NDArray[np.int32]
    own: NDArray[np.float64]
    hosts: tuple[int, ...]
    depths: tuple[float, ...]
    visible_depths: tuple[float, ...]
    noise: NDArray[np.float64]
    depth: NDArray[np.float64]
    clutter: NDArray[np.int8]
    parameters: dict = field(default_factory=dict)

    @property
    def kinds(self) -> tuple[str, ...]:
        """``"dent"`` or ``"bulge"`` for each deformation (the sign of its depth)."""
        return tuple("dent" if d < 0 else "bulge" for d in self.depths)


def isolate(scene: BuiltScene, surfaces=None) -> BuiltScene:
    """The scene with only the points of ``surfaces`` (default: the deformations' hosts,
    or the table top when there is none): what a perfect split into surfaces would hand over.

    A frame keeps its pixel grid with the other pixels invalid (NaN); a scan
    keeps only those points, in their order. The truth is restricted alike.
    """
    keep_ids = sorted(set(scene.hosts) or {0}) if surfaces is None else list(surfaces)
    keep = np.isin(scene.surface, keep_ids)
    cloud = scene.cloud
    source = f"{cloud.source} (surfaces {', '.join(scene.surfaces[i] for i in keep_ids)} only)"
    if cloud.shape is not None:
        pts = np.where(keep[:, None], cloud.points, np.nan)
        new = PointCloud.from_grid(
            pts.reshape(*cloud.shape, 3), source=source, viewpoint=cloud.viewpoint
        )
        idx = np.arange(cloud.n_points)
    else:
        idx = np.flatnonzero(keep)
        new = PointCloud.from_points(cloud.points[idx], source=source)
    labels = np.where(keep, scene.labels, -1)[idx]
    surface = np.where(keep, scene.surface, -1)[idx]
    return dataclasses.replace(
        scene,
        cloud=new,
        surface=surface,
        labels=labels,
        own=np.where(keep, scene.own, 0.0)[:, idx],
        noise=np.where(keep, scene.noise, np.nan)[idx],
        depth=np.where(keep, scene.depth, np.nan)[idx],
        clutter=np.where(keep, scene.clutter, 0)[idx].astype(np.int8),
    )


def camera_of(spec: SceneSpec) -> Camera:
    """The :class:`Camera` of ``spec``."""
    return Camera(
        width=spec.resolution[0],
        height=spec.resolution[1],
        fx=spec.focal,
        distance=spec.distance,
        tilt=math.radians(spec.tilt),
        azimuth=math.radians(spec.azimuth),
        depth_noise=spec.depth_noise,
        quantization=spec.quantization,
    )


def _vertical_face(surface, centre, outward, half_width, half_height, shapes=(), centres=()):
    m = np.asarray(outward, dtype=np.float64)
    return Face(
        surface,
        np.asarray(centre, dtype=np.float64),
        np.cross(_Z, m),
        _Z.copy(),
        (half_width, half_height),
        shapes,
        centres,
    )


class _Layout:
    """The primitives of a scene, their surfaces' names and the deformations they carry."""

    def __init__(self, spec: SceneSpec, camera_position):
        self.prims: list = []
        self.names: list[str] = []
        self.defs: list[
            tuple[int, int, Gaussian | Compact | Cap | Punch, tuple]
        ] = []  # surface, primitive, shape, centre
        self.indenter: dict | None = None
        self._table(spec)
        if spec.floor:
            self._add(
                f"floor {spec.floor_drop:g} m below",
                lambda sid: Face(
                    sid,
                    np.array([0.0, 0.0, -spec.floor_drop]),
                    np.array([1.0, 0.0, 0.0]),
                    np.array([0.0, 1.0, 0.0]),
                    (50.0, 50.0),
                ),
            )
        for i, box in enumerate(spec.boxes):
            self._box(i, box)
        for i, can in enumerate(spec.cans):
            self._can(i, can, camera_position)

    def _add(self, name, make, shapes=(), centres=()):
        sid = len(self.names)
        self.names.append(name)
        self.prims.append(make(sid))
        for s, c in zip(shapes, centres, strict=True):
            self.defs.append((sid, len(self.prims) - 1, s, c))

    def _table(self, spec):
        (lx, ly), (cx, cy), t = spec.table_size, spec.table_center, spec.table_thickness
        shapes = spec.deformations
        centres = tuple((s.center[0] - cx, s.center[1] - cy) for s in shapes)
        self._add(
            "table top",
            lambda sid: Face(
                sid,
                np.array([cx, cy, 0.0]),
                np.array([1.0, 0.0, 0.0]),
                np.array([0.0, 1.0, 0.0]),
                (lx / 2, ly / 2),
                shapes,
                centres,
            ),
            shapes,
            centres,
        )
        for label, m, half in (
            ("+x", (1, 0, 0), ly / 2),
            ("-x", (-1, 0, 0), ly / 2),
            ("+y", (0, 1, 0), lx / 2),
            ("-y", (0, -1, 0), lx / 2),
        ):
            c = (cx + m[0] * lx / 2, cy + m[1] * ly / 2, -t / 2)
            self._add(
                f"table side {label}",
                lambda sid, c=c, m=m, half=half: _vertical_face(sid, c, m, half, t / 2),
            )

    def _box(self, i, box):
        a, b, h = box.size
        yaw = math.radians(box.yaw)
        eu = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        ev = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        base = np.array([box.center[0], box.center[1], 0.0])
        shapes = box.deformations
        centres = tuple(tuple(s.center) for s in shapes)
        self._add(
            f"box {i} top",
            lambda sid: Face(sid, base + h * _Z, eu, ev, (a / 2, b / 2), shapes, centres),
            shapes,
            centres,
        )
        for label, m, reach, half in (
            ("+u", eu, a / 2, b / 2),
            ("-u", -eu, a / 2, b / 2),
            ("+v", ev, b / 2, a / 2),
            ("-v", -ev, b / 2, a / 2),
        ):
            c = base + reach * m + (h / 2) * _Z
            self._add(
                f"box {i} side {label}",
                lambda sid, c=c, m=m, half=half: _vertical_face(sid, c, m, half, h / 2),
            )

    def _can(self, i, can, camera_position):
        toward = np.asarray(camera_position[:2]) - np.asarray(can.center)
        theta0 = math.atan2(toward[1], toward[0])
        shapes = can.deformations
        centres = tuple(tuple(s.center) for s in shapes)
        self._add(
            f"can {i} side",
            lambda sid: Side(
                sid, tuple(can.center), 0.0, can.height, can.radius, theta0, shapes, centres
            ),
            shapes,
            centres,
        )
        self._add(
            f"can {i} top", lambda sid: Disc(sid, np.array([*can.center, can.height]), can.radius)
        )

    def add_indenter(self, spec: SceneSpec):
        ind = spec.indenter
        if ind is None:
            raise ValueError(f"{spec.name}: the scene has no indenter to add")
        table = spec.deformations
        centres = [tuple(s.center) for s in table]

        def height(xy):
            return own_sum(table, centres, xy[..., 0], xy[..., 1])

        c = np.asarray(ind.center, dtype=np.float64)
        lowest = float(height(c)) + ind.lift
        # the body's lower surface must stay above the (deformed) table everywhere
        g = np.linspace(-ind.reach, ind.reach, 161)
        xy = np.stack(np.meshgrid(g + c[0], g + c[1]), axis=-1)
        lower = lowest + ind.profile(xy)
        if np.any(lower < height(xy) - _PENETRATION_TOL):
            raise ValueError(
                f"{spec.name}: the indenter sinks into the table; lift it or "
                f"make it narrower than the dent"
            )
        tip = np.array([c[0], c[1], lowest + ind.radius])
        if isinstance(ind, Fingertip):
            end = tip + ind.length * ind.axis
            self._add("indenter", lambda sid: Capsule(sid, tip, end, ind.radius))
        else:
            end = tip
            self._add("indenter", lambda sid: Ball(sid, tip, ind.radius))
        self.indenter = {
            "tip_center": tip.tolist(),
            "end_center": end.tolist(),
            "radius": ind.radius,
        }


def _edges(z, surface, shape):
    """Per pixel, the depth across its largest depth edge to another surface (NaN: none)."""
    h, w = shape
    zz, ss = z.reshape(h, w), surface.reshape(h, w)
    other = np.full((h, w), np.nan)
    jump = np.zeros((h, w))
    for dy, dx in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        z2 = np.full((h, w), np.nan)
        s2 = np.full((h, w), -1)
        src = (slice(max(dy, 0), h + min(dy, 0)), slice(max(dx, 0), w + min(dx, 0)))
        dst = (slice(max(-dy, 0), h + min(-dy, 0)), slice(max(-dx, 0), w + min(-dx, 0)))
        z2[dst], s2[dst] = zz[src], ss[src]
        with np.errstate(invalid="ignore"):
            j = np.abs(z2 - zz)
            take = (ss >= 0) & (s2 >= 0) & (s2 != ss) & (j > FLYING_MIN_JUMP) & (j > jump)
        other[take], jump[take] = z2[take], j[take]
    return other.ravel()


def build(spec: SceneSpec, rng=None) -> BuiltScene:
    """Render the scene of ``spec`` with its per-point truth.

    Parameters
    ----------
    spec : SceneSpec
    rng : int or Generator, optional
        Overrides ``spec.seed``; by default the scene depends on the spec only.

    Returns
    -------
    BuiltScene

    Notes
    -----
    Random draws, in this order from one stream: the flying pixels (which
    edge pixels fly, their mix), the outliers (which pixels, their depths),
    the stray clusters (centre, radius, depth, spread), the depth noise, and
    for a scan the point order.
    """
    gen = np.random.default_rng(spec.seed if rng is None else rng)
    camera = camera_of(spec)
    rot, position = camera.pose()
    rays = camera.rays()
    dirs = rays @ rot  # world directions, the ray parameter is the camera depth
    layout = _Layout(spec, position)
    if spec.indenter is not None:
        layout.add_indenter(spec)
    hits = cast(position, dirs, layout.prims)
    with np.errstate(invalid="ignore"):
        cos_inc = -np.einsum("ij,ij->i", dirs, hits.normal) / np.linalg.norm(dirs, axis=1)
        valid = (
            np.isfinite(hits.depth)
            & (hits.depth >= camera.min_range)
            & (hits.depth <= camera.max_range)
            & (cos_inc >= math.cos(camera.max_incidence))
        )
    n = len(dirs)
    surface = np.where(valid, hits.surface, -1).astype(np.int32)
    z = np.where(valid, hits.depth, np.nan)

    k = len(layout.defs)
    own = np.zeros((k, n))
    for g, (_, pi, shape, (cu, cv)) in enumerate(layout.defs):
        on = valid & (hits.primitive == pi)
        own[g, on] = shape.own(hits.coords[on, 0] - cu, hits.coords[on, 1] - cv)

    shape_hw = (camera.height, camera.width)
    clutter = np.zeros(n, dtype=np.int8)
    if spec.flying > 0:
        other = _edges(z, surface, shape_hw)
        fly = np.isfinite(other) & (gen.random(n) < spec.flying)
        mix = gen.uniform(*FLYING_MIX, n)
        z = np.where(fly, z + mix * (other - z), z)
        surface[fly] = -1
        clutter[fly] = CLUTTER["flying"]
    if spec.outliers > 0:
        idx = np.flatnonzero(valid)
        m = int(round(spec.outliers * idx.size))
        pick = gen.choice(idx, size=m, replace=False)
        zmin, zmax = np.nanmin(z), np.nanmax(z)
        z[pick] = gen.uniform(OUTLIER_NEAR_FRACTION * zmin, zmax, m)
        surface[pick] = -1
        clutter[pick] = CLUTTER["outlier"]
    if spec.clusters:
        v, u = np.divmod(np.arange(n), camera.width)
        idx = np.flatnonzero(valid)
        for _ in range(spec.clusters):
            c = int(gen.choice(idx))
            r = gen.uniform(*CLUSTER_RADIUS_PX)
            frac = gen.uniform(*CLUSTER_DEPTH_FRACTION)
            disc = np.flatnonzero((u - u[c]) ** 2 + (v - v[c]) ** 2 <= r * r)
            z[disc] = frac * z[c] + gen.normal(0.0, CLUSTER_SPREAD, disc.size)
            valid[disc] = True
            surface[disc] = -1
            clutter[disc] = CLUTTER["cluster"]
    own[:, surface < 0] = 0.0
    # the depth error moves a point along its ray: along the normal it is sigma_z |ray . n|
    along = np.abs(np.einsum("ij,ij->i", dirs, hits.normal))
    sigma = camera.sigma(z) * np.where(surface >= 0, along, 1.0)
    sigma[~valid] = np.nan
    measured = np.where(valid, noisy_depth(camera, z, gen.standard_normal(n)), np.nan)
    depths = tuple(float(d[2].depth) for d in layout.defs)
    labels = footprint_labels(own, depths, sigma)
    hosts = tuple(d[0] for d in layout.defs)
    visible = []
    for g, d in enumerate(depths):
        seen = own[g][surface == hosts[g]]
        if seen.size == 0 or not np.any(labels == g):
            raise ValueError(
                f"{spec.name}: deformation {g} on the {layout.names[hosts[g]]} is not in view"
            )
        visible.append(float(seen.min() if d < 0 else seen.max()))

    cam_points = rays * measured[:, None]
    source = f"curvskel scene zoo: {spec.name}"
    if spec.output == "frame":
        cloud = PointCloud.from_grid(
            cam_points.reshape(camera.height, camera.width, 3),
            source=source,
            viewpoint=(0.0, 0.0, 0.0),
        )
        keep = np.arange(n)
    else:
        keep = np.flatnonzero(valid)[gen.permutation(int(valid.sum()))]
        pts = (
            cam_points[keep]
            if spec.output == "scan-camera"
            else position + measured[keep, None] * dirs[keep]
        )
        cloud = PointCloud.from_points(pts, source=source)
    params = {
        "spec": spec.to_dict(),
        "camera": camera.describe(),
        "camera_position": position.tolist(),
        "n_points": int(cloud.n_points),
        "n_valid": int(cloud.n_valid),
        "surfaces": list(layout.names),
        "indenter": layout.indenter,
        "lengths": "metres; world frame = the table's, origin at the target",
    }
    return BuiltScene(
        spec=spec,
        cloud=cloud,
        surface=surface[keep],
        surfaces=tuple(layout.names),
        labels=labels[keep],
        own=own[:, keep],
        hosts=hosts,
        depths=depths,
        clutter=clutter[keep],
        visible_depths=tuple(visible),
        noise=sigma[keep],
        depth=z[keep],
        parameters=params,
    )
