"""Which side of the surface is "up": the sign of every depth (dent < 0 < bulge).

A point cloud does not say which side of its surface the sensor was on, and
the sign of a deformation depends on it: a camera frame's +z points away
from the camera, so "up = +z" turns every dent of a camera frame given as a
plain ``(N, 3)`` array into a bulge. :func:`orientation` decides the side
from how the data was taken, by a fixed precedence (the first rule that
applies wins):

1. ``up`` or ``viewpoint`` given by the user;
2. a known sensor: a depth image with its intrinsics, a bag frame (the cloud's
   ``acquisition`` says so) -- the normals face its viewpoint;
3. an up direction the source states (``PointCloud.up``: LAS/LAZ/E57 survey
   files and curvskel's simulated sheets say +z);
4. a height map -- x and y on an exact lattice, independent of z, organized or
   not: +z, whatever the z offset;
5. an organized frame: it faces its sensor (the PCD ``VIEWPOINT``, else the origin);
6. an unorganized cloud with a viewpoint of its own (a PCD ``VIEWPOINT`` other than
   the default, which says nothing about an unorganized cloud);
7. the origin in front of the surface (a camera frame as a plain array or an
   Open3D cloud): the normals face the origin;
8. otherwise (the origin beside the surface or in its plane: synthetic sheets at
   z ~ 0, survey coordinates): +z, with a warning that says how to choose.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ..errors import CurvskelWarning
from .reference import fit_plane

__all__ = ["Orientation", "orientation", "warn_if_unsaid", "ORIENTATION_RULES"]

#: The rules, in precedence order (recorded as ``parameters.orientation.rule``).
ORIENTATION_RULES = (
    "up",
    "viewpoint",
    "sensor",
    "source-up",
    "height-map",
    "organized-frame",
    "cloud-viewpoint",
    "origin-in-front",
    "default-up",
)
#: A depth sensor returns no depth beyond this incidence (angle between its ray and the
#: surface normal); the origin counts as a camera in front of the surface only when it sees
#: the surface's centre at most this obliquely.
MAX_VIEW_INCIDENCE_DEG = 80.0
#: Half-angle of the widest depth camera's field of view (its diagonal; 58 x 45 degrees for a
#: Kinect, up to about 90 x 65 for wide RealSense models): a camera sees its points within it.
MAX_VIEW_HALF_ANGLE_DEG = 60.0
#: ... and no farther from the surface than this many times its size: a camera frame holds
#: its surface at a few of its sizes (a 60 degree field of view spans 1.2 distances); survey
#: coordinates put the origin kilometres away from a surface of metres.
MAX_VIEW_DISTANCE_EXTENTS = 10.0
#: The origin is in front of the surface only when it is farther from the base plane than
#: this many robust deviations of the points about the plane.
FRONT_SPREAD = 3.0
#: Relative tolerance of a coordinate lattice (round-off of ``i * step`` in float64 and
#: of values stored in float32 files).
LATTICE_RTOL = 1e-5
_LATTICE_SAMPLE = 20_000
_DEFAULT_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Orientation:
    """The side the surface's normals face.

    Attributes
    ----------
    rule : str
        The rule that decided (one of ``ORIENTATION_RULES``).
    viewpoint : (3,) ndarray of float or None
        The normals face this point (a sensor), or
    up : (3,) ndarray of float or None
        they have a non-negative component along this direction.
    """

    rule: str
    viewpoint: NDArray[np.float64] | None = None
    up: NDArray[np.float64] | None = None

    def to_dict(self) -> dict:
        return {
            "rule": self.rule,
            "viewpoint": None if self.viewpoint is None else [float(v) for v in self.viewpoint],
            "up": None if self.up is None else [float(v) for v in self.up],
        }

    def apply(self, cloud: PointCloud) -> PointCloud:
        """``cloud`` with this side as its own (its ``viewpoint`` and ``up`` set accordingly)."""
        if _same(cloud.viewpoint, self.viewpoint) and _same(cloud.up, self.up):
            return cloud
        return dataclasses.replace(cloud, viewpoint=self.viewpoint, up=self.up)


def _same(a, b) -> bool:
    return (a is None and b is None) or (a is not None and b is not None and np.array_equal(a, b))


def _vector(value, name: str) -> NDArray[np.float64]:
    v = np.asarray(value, dtype=np.float64)
    if v.shape != (3,) or not np.isfinite(v).all():
        raise ValueError(f"`{name}` must be 3 finite numbers (x, y, z); got {value!r}")
    return v


def orientation(
    cloud: PointCloud, sample=None, *, up=None, viewpoint=None, warn: bool = True
) -> Orientation:
    """The side of ``cloud``'s surface that is "up", by the precedence of the module's rules.

    Parameters
    ----------
    cloud : PointCloud
    sample : (M, 3) array_like of float, optional
        Valid points to judge the surface by (default: up to 20 000 of the
        valid points).
    up : (3,) array_like of float, optional
        The user's up direction (rule 1); not with ``viewpoint``.
    viewpoint : (3,) array_like of float, optional
        The user's sensor position (rule 1).
    warn : bool, optional
        Warn when the last rule decided (nothing said which side is up).

    Returns
    -------
    Orientation

    Examples
    --------
    >>> import numpy as np
    >>> from curvskel.cloud import PointCloud
    >>> g = np.stack(np.meshgrid(np.arange(20.0), np.arange(10.0)), -1)
    >>> grid = np.concatenate([g * 0.01, np.full((10, 20, 1), 5.0)], axis=2)
    >>> orientation(PointCloud.from_grid(grid)).rule   # a height map, 5 m above the origin
    'height-map'
    """
    if up is not None and viewpoint is not None:
        raise ValueError(
            "give `up` or `viewpoint`, not both: `up` is a direction the normals share, "
            "`viewpoint` the sensor position they face"
        )
    if up is not None:
        u = _vector(up, "up")
        if not np.linalg.norm(u) > 0:
            raise ValueError(
                "`up` must not be the zero vector; give the direction that points out of the surface"
            )
        return Orientation("up", up=u / np.linalg.norm(u))
    if viewpoint is not None:
        return Orientation("viewpoint", viewpoint=_vector(viewpoint, "viewpoint"))
    acq = cloud.acquisition or {}
    if cloud.viewpoint is not None and ("intrinsics" in acq or "recording" in acq):
        return Orientation("sensor", viewpoint=cloud.viewpoint)
    if cloud.up is not None:
        return Orientation("source-up", up=cloud.up)
    if acq.get("format") in ("las", "laz", "e57"):
        return Orientation("source-up", up=_DEFAULT_UP)
    given = None if sample is None else np.asarray(sample, dtype=np.float64)
    pts = None if cloud.organized else (_sample(cloud) if given is None else given)  # sampled once
    if _height_map(cloud, pts):
        return Orientation("height-map", up=_DEFAULT_UP)
    if cloud.viewpoint is not None:
        return Orientation(
            "organized-frame" if cloud.organized else "cloud-viewpoint", viewpoint=cloud.viewpoint
        )
    if pts is None:
        pts = _sample(cloud) if given is None else given
    if _origin_in_front(pts):
        return Orientation("origin-in-front", viewpoint=np.zeros(3))
    result = Orientation("default-up", up=_DEFAULT_UP)
    if warn:
        warn_if_unsaid(result)
    return result


def warn_if_unsaid(orient: Orientation) -> None:
    """The warning of the last rule: nothing said which side is up."""
    if orient.rule == "default-up":
        warnings.warn(
            "nothing says which side of this surface is up (no sensor, no viewpoint, no height-map "
            "lattice, the origin beside the surface): +z is taken as up, so a deformation "
            "towards -z is a dent; give `up` / `--up X,Y,Z` or `viewpoint` / `--viewpoint X,Y,Z` "
            "to choose",
            CurvskelWarning,
            stacklevel=4,
        )


def _sample(cloud: PointCloud) -> NDArray[np.float64]:
    idx = np.flatnonzero(cloud.valid)
    if idx.size > _LATTICE_SAMPLE:
        idx = idx[np.linspace(0, idx.size - 1, _LATTICE_SAMPLE).astype(np.int64)]
    return cloud.points[idx]


def _height_map(cloud: PointCloud, pts) -> bool:
    """x and y on an exact lattice, independent of z: an organized grid whose x depends on
    the column only and y on the row only (or the transpose), or an unorganized cloud whose
    sampled points ``pts`` have x and y values that are whole multiples of one step each."""
    if cloud.shape is None:
        return _lattice(pts[:, 0]) and _lattice(pts[:, 1])
    ok = cloud.valid.reshape(cloud.shape)
    if ok.sum() < 3:
        return False
    x, y = cloud.grid[..., 0], cloud.grid[..., 1]
    coarse = min(cloud.shape) >= 3 * _LATTICE_PROBE_STEP  # enough rows and columns to tell
    for step in (
        (_LATTICE_PROBE_STEP, 1) if coarse else (1,)
    ):  # every 16th pixel first: a camera frame fails at once
        xs, ys, oks = x[::step, ::step], y[::step, ::step], ok[::step, ::step]
        if not oks.any() or not (
            (_varies_only_along(xs, oks, 1) and _varies_only_along(ys, oks, 0))
            or (_varies_only_along(xs, oks, 0) and _varies_only_along(ys, oks, 1))
        ):
            return False
    return True


def _varies_only_along(values, ok, axis: int) -> bool:
    """Every valid value equals the median of its line across ``axis`` (so it depends on its
    index along ``axis`` alone), and those medians differ."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # lines without a valid pixel
        line = np.nanmedian(np.where(ok, values, np.nan), axis=1 - axis, keepdims=True)
    tol = LATTICE_RTOL * float(np.abs(values[ok]).max())
    return bool(np.nanmax(line) - np.nanmin(line) > tol and np.abs(values - line)[ok].max() <= tol)


_LATTICE_PROBE_STEP = 16


def _lattice(values) -> bool:
    """``values`` are whole multiples of one step past the smallest (a lattice coordinate)."""
    u = np.unique(values)
    if u.size < 3 or u.size > 0.5 * values.size:
        return False
    step = float(np.diff(u).min())
    k = (u - u[0]) / step
    return bool(np.abs(k - np.round(k)).max() <= LATTICE_RTOL * max(1.0, float(k.max())))


def _origin_in_front(pts) -> bool:
    """A camera at the origin could have taken these points: it sees them all within a cone
    of half-angle ``MAX_VIEW_HALF_ANGLE_DEG``, meets the base plane's centre at most
    ``MAX_VIEW_INCIDENCE_DEG`` obliquely and is off that plane by more than ``FRONT_SPREAD``
    robust deviations of the points about it."""
    dist = np.linalg.norm(pts, axis=1)
    if len(pts) < 3 or not (dist > 0).all():
        return False
    rays = pts / dist[:, None]
    axis = rays.mean(axis=0)
    if not np.linalg.norm(axis) > 0:
        return False
    axis /= np.linalg.norm(axis)
    if (rays @ axis).min() < np.cos(np.radians(MAX_VIEW_HALF_ANGLE_DEG)):
        return False
    try:
        plane = fit_plane(pts)
    except ValueError:
        return False
    d = float(plane.origin @ plane.normal)  # the origin's distance to the plane
    to_centre = float(np.linalg.norm(plane.origin))
    extent = float(np.linalg.norm(np.ptp(pts, axis=0)))
    return (
        abs(d) > FRONT_SPREAD * plane.residual
        and to_centre <= MAX_VIEW_DISTANCE_EXTENTS * extent
        and abs(d) >= np.cos(np.radians(MAX_VIEW_INCIDENCE_DEG)) * to_centre
    )
