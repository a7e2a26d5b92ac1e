"""The scene zoo's vocabulary: what stands on the table and the :class:`SceneSpec` of a frame
(its conventions are documented in :mod:`curvskel.simulate._scene_zoo`)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from ._indenters import Fingertip, Sphere
from ._zoo_shapes import _shape_dict

__all__ = ["SCENE_AXES", "OUTPUTS", "Box", "Can", "SceneSpec"]

SCENE_AXES = (
    "camera-angle",
    "floor",
    "objects",
    "on-object",
    "indenter",
    "outliers",
    "weak-strong",
    "broad-shallow",
    "unorganized",
    "noise-only",
)
#: ``"frame"``: the organized camera frame; ``"scan"``: its valid points as an
#: ``(N, 3)`` cloud in the table's frame (+z up, towards the sensor), shuffled,
#: without a viewpoint; ``"scan-camera"``: the same in camera coordinates.
OUTPUTS = ("frame", "scan", "scan-camera")

#: Neighbouring pixels on different surfaces whose true depths differ by more
#: than this straddle a depth edge (m): the pixels a real sensor mixes.
FLYING_MIN_JUMP = 0.02
#: A flying pixel's depth is ``z_own + a (z_other - z_own)``, ``a`` uniform in this range.
FLYING_MIX = (0.05, 0.95)
#: Stray clusters: disc radius in pixels, depth as a fraction of the depth
#: behind them, and the spread of their points' depths (m).
CLUSTER_RADIUS_PX = (2.0, 5.0)
CLUSTER_DEPTH_FRACTION = (0.35, 0.8)
CLUSTER_SPREAD = 0.004
#: Uniform outliers take depths uniform between this fraction of the frame's
#: nearest valid depth and its farthest.
OUTLIER_NEAR_FRACTION = 0.5
#: Ray marching of a deformed surface: samples across the bracket of heights
#: the surface can take (the first crossing is the visible one), bisections
#: refining it, and the bracket's clearance beyond the extreme heights (m).
MARCH_SAMPLES = 16
MARCH_BISECTIONS = 44
MARCH_CLEARANCE = 1e-6
#: Focal length in pixels at 320 px width (a Kinect v1 / RealSense at QVGA, as
#: :class:`~curvskel.simulate.Camera`); other widths scale it.
FOCAL_AT_320 = 285.0


def _tuple_dict(obj) -> dict:
    out = {}
    for k, v in asdict(obj).items():
        out[k] = list(v) if isinstance(v, tuple) else v
    out["deformations"] = [_shape_dict(s) for s in obj.deformations]
    return out


@dataclass(frozen=True)
class Box:
    """An oriented cuboid standing on the table.

    Attributes
    ----------
    size : (float, float, float)
        Extent along its own u and v axes and its height (m).
    center : (float, float)
        Centre of its base on the table, in the target frame (m).
    yaw : float
        Rotation of its u axis from the table's x axis (degrees).
    deformations : tuple of zoo shapes
        Dents or bulges on its top face; each shape's ``center`` is in the
        face's (u, v) coordinates from the face centre, and required.
    """

    size: tuple[float, float, float]
    center: tuple[float, float]
    yaw: float = 0.0
    deformations: tuple = ()

    def to_dict(self) -> dict:
        return _tuple_dict(self)


@dataclass(frozen=True)
class Can:
    """A vertical cylinder standing on the table.

    Attributes
    ----------
    radius, height : float
    center : (float, float)
        Its axis on the table, in the target frame (m).
    deformations : tuple of zoo shapes
        Dents or bulges on its side; each shape's ``center`` is (arc length
        from the meridian facing the camera, height above the table), and
        required. ``u`` of the shape runs around the can, ``v`` up.
    """

    radius: float
    height: float
    center: tuple[float, float]
    deformations: tuple = ()

    def to_dict(self) -> dict:
        return _tuple_dict(self)


@dataclass(frozen=True)
class SceneSpec:
    """One scene of the scene zoo: every parameter that generates it (lengths in metres).

    Attributes
    ----------
    name : str
    axis : str
        One of :data:`SCENE_AXES`.
    deformations : tuple of zoo shapes
        On the table top; each ``center`` is in the target frame (the point
        the camera aims at is the origin) and required.
    tilt : float
        Angle between the optical axis and the table normal (degrees).
    azimuth : float
        Direction from the target towards the camera, degrees from the
        table's x axis (-90: the camera on the -y side, so the far table is
        +y, at the top of the image).
    distance : float
        Camera centre to the target (m).
    depth_noise, quantization : float
        ``k`` of the depth noise ``k z^2`` and the inverse-depth step (1/m), as
        :class:`~curvskel.simulate.Camera`.
    resolution : (int, int)
        Width and height in pixels; the focal length is
        ``FOCAL_AT_320 * width / 320``.
    table_size, table_center : (float, float)
        The table top's rectangle, its centre in the target frame.
    table_thickness : float
        The table is a slab: its side faces are surfaces too.
    floor : bool
        A floor ``floor_drop`` below the table top.
    flying : float
        Probability that a pixel straddling a depth edge flies (0: clean edges).
    outliers : float
        Fraction of the valid pixels given uniform random depths.
    clusters : int
        Stray clusters (small blobs of points) floating in front.
    boxes, cans : tuple of Box, Can
    indenter : Sphere, Fingertip or None
        In view: its ``center`` is the table point under its lowest point, and
        its ``lift`` the gap between that point and the (deformed) table; the
        other fields as in the pressing simulator (a ``Fingertip``'s
        ``angle`` is the elevation of its axis, pi/2 vertical).
    output : str
        One of :data:`OUTPUTS`.
    seed : int
        Seed of the noise, the flying pixels, outliers and clusters.
    fast : bool
        Member of the fast subset.
    """

    name: str
    axis: str
    deformations: tuple = ()
    tilt: float = 45.0
    azimuth: float = -90.0
    distance: float = 0.7
    depth_noise: float = 2e-3
    quantization: float = 2.5e-3
    resolution: tuple[int, int] = (320, 240)
    table_size: tuple[float, float] = (3.0, 3.0)
    table_center: tuple[float, float] = (0.0, 0.0)
    table_thickness: float = 0.03
    floor: bool = False
    floor_drop: float = 0.7
    flying: float = 0.0
    outliers: float = 0.0
    clusters: int = 0
    boxes: tuple = ()
    cans: tuple = ()
    indenter: Sphere | Fingertip | None = None
    output: str = "frame"
    seed: int = 0
    fast: bool = False

    def __post_init__(self):
        if self.axis not in SCENE_AXES:
            raise ValueError(f"`axis` must be one of {SCENE_AXES}; got {self.axis!r}")
        if self.output not in OUTPUTS:
            raise ValueError(f"`output` must be one of {OUTPUTS}; got {self.output!r}")
        if not 0.0 <= self.tilt < 85.0:
            raise ValueError(f"`tilt` must be in [0, 85) degrees; got {self.tilt!r}")
        if not (0.0 <= self.outliers <= 0.2 and 0.0 <= self.flying <= 1.0):
            raise ValueError(
                f"`outliers` must be in [0, 0.2] and `flying` in [0, 1]; "
                f"got {self.outliers!r}, {self.flying!r}"
            )
        hosts = (
            [self.deformations]
            + [b.deformations for b in self.boxes]
            + [c.deformations for c in self.cans]
        )
        for shapes in hosts:
            if any(s.center is None for s in shapes):
                raise ValueError(f"{self.name}: every deformation of a scene needs its `center`")

    @property
    def n_deformations(self) -> int:
        return (
            len(self.deformations)
            + sum(len(b.deformations) for b in self.boxes)
            + sum(len(c.deformations) for c in self.cans)
        )

    @property
    def focal(self) -> float:
        return FOCAL_AT_320 * self.resolution[0] / 320.0

    def describe(self) -> str:
        """A short line: camera, clutter and deformations (in mm)."""
        parts = [
            f"camera {self.tilt:g} deg at {self.distance:g} m, k {self.depth_noise:g}, "
            f"q {self.quantization:g}, {self.resolution[0]}x{self.resolution[1]}"
        ]
        if self.floor:
            parts.append(
                f"floor {self.floor_drop:g} m below"
                + (f", flying {self.flying:g}" if self.flying else "")
            )
        for b in self.boxes:
            parts.append("box " + "x".join(f"{v * 1e3:.0f}" for v in b.size) + " mm")
        for c in self.cans:
            parts.append(f"can R {c.radius * 1e3:.0f} H {c.height * 1e3:.0f} mm")
        if self.indenter is not None:
            ind = self.indenter
            what = type(ind).__name__.lower()
            if isinstance(ind, Fingertip):
                what += f" {math.degrees(ind.angle):.0f} deg"
            parts.append(
                f"{what} R {ind.radius * 1e3:g} mm"
                + (f" lifted {ind.lift * 1e3:g} mm" if ind.lift else "")
            )
        if self.outliers:
            parts.append(f"outliers {100 * self.outliers:g} %")
        if self.clusters:
            parts.append(f"{self.clusters} stray clusters")
        for where, shapes in (
            [("the table", self.deformations)]
            + [(f"box {i}", b.deformations) for i, b in enumerate(self.boxes)]
            + [(f"can {i}", c.deformations) for i, c in enumerate(self.cans)]
        ):
            for s in shapes:
                d = _shape_dict(s)
                dims = ", ".join(
                    f"{k} {v * 1e3:.3g}"
                    for k, v in d.items()
                    if k in ("sigma", "sigma_minor", "radius") and v is not None
                )
                parts.append(f"{d['shape']} {s.depth * 1e3:+g} mm ({dims} mm) on {where}")
        if self.output != "frame":
            parts.append(f"as {self.output}")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """JSON-ready: every field, shapes and objects as dicts."""
        out = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            out[k] = list(v) if isinstance(v, tuple) else v
        out["deformations"] = [_shape_dict(s) for s in self.deformations]
        out["boxes"] = [b.to_dict() for b in self.boxes]
        out["cans"] = [c.to_dict() for c in self.cans]
        out["indenter"] = None if self.indenter is None else self.indenter.describe()
        return out
