"""Sampling the simulated sheet: a depth camera's organized view, or a CAD-like cloud.

The camera is a pinhole at the origin of its own frame, looking along +z
with x to the right and y down the image (the convention of depth sensors
and of PCL's organized clouds); the sheet lies in front of it. Each pixel's
ray is intersected with the deformed sheet, a height field over its
rectangle, and the depth gets Kinect/RealSense-like noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._kernels.poissondisk import _bridson
from .._kernels.raycast import _cast
from .._validation import check_positive, check_positive_int
from ._indenters import check_angle, check_nonnegative

__all__ = ["Camera"]

#: Ray samples between the highest and the lowest surface level used to find
#: the *first* crossing (so a ridge in front of a dent hides it).
RAY_SAMPLES = 12
#: Regula-falsi iterations refining each crossing, and the height residual (m) that stops them.
RAY_REFINE = 40
RAY_TOL = 1e-12
#: Poisson-disk radius as a fraction of the requested mean spacing; Bridson
#: sampling then gives about one point per spacing^2.
POISSON_RADIUS_FACTOR = 0.79
#: Candidates tried around each active sample (Bridson's k).
POISSON_CANDIDATES = 30


@dataclass(frozen=True)
class Camera:
    """A depth camera looking at the sheet.

    Attributes
    ----------
    width, height : int
        Image size in pixels.
    fx, fy : float
        Focal lengths in pixels (``fy`` defaults to ``fx``). The default
        285 px at 320 x 240 is a Kinect v1 / RealSense at QVGA (about 58
        degrees horizontal field of view).
    cx, cy : float
        Principal point (default: the image centre, ``(width - 1) / 2``).
    distance : float
        Distance from the camera centre to the sheet centre (m).
    tilt : float
        Angle between the optical axis and the sheet normal (radians; 0 =
        head-on). The camera stays aimed at the sheet centre.
    azimuth : float
        Direction in the sheet plane towards which the camera is displaced
        when tilted (radians from the sheet's x axis).
    depth_noise : float
        :math:`k` of the depth noise :math:`\\sigma_z = k z^2` (1/m); the
        default 1.5e-3 gives 1.5 mm at 1 m (structured-light sensors).
    quantization : float
        Step of the inverse depth (1/m), like a disparity: the depth step at
        depth z is about ``quantization * z**2`` (e.g. 2.5e-3: 2.5 mm at 1 m).
        0 disables it.
    max_incidence : float
        Pixels whose ray meets the surface more obliquely than this (angle
        from the surface normal, radians) are invalid (NaN).
    min_range, max_range : float
        Valid depth range (m).
    """

    width: int = 320
    height: int = 240
    fx: float = 285.0
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    distance: float = 0.5
    tilt: float = 0.0
    azimuth: float = 0.0
    depth_noise: float = 1.5e-3
    quantization: float = 0.0
    max_incidence: float = np.deg2rad(80.0)
    min_range: float = 0.1
    max_range: float = 5.0

    def __post_init__(self):
        object.__setattr__(self, "width", check_positive_int(self.width, "width"))
        object.__setattr__(self, "height", check_positive_int(self.height, "height"))
        object.__setattr__(self, "fx", check_positive(self.fx, "fx"))
        object.__setattr__(
            self, "fy", self.fx if self.fy is None else check_positive(self.fy, "fy")
        )
        for name, size in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, name)
            if value is None:
                value = (size - 1) / 2
            elif isinstance(value, bool) or not np.isfinite(value):
                raise ValueError(f"`{name}` must be a finite number of pixels; got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "distance", check_positive(self.distance, "distance"))
        object.__setattr__(self, "tilt", check_angle(self.tilt, "tilt", 0.0, np.deg2rad(85.0)))
        object.__setattr__(self, "azimuth", check_angle(self.azimuth, "azimuth"))
        object.__setattr__(self, "depth_noise", check_nonnegative(self.depth_noise, "depth_noise"))
        object.__setattr__(
            self, "quantization", check_nonnegative(self.quantization, "quantization")
        )
        object.__setattr__(
            self, "max_incidence", check_angle(self.max_incidence, "max_incidence", 0.0, np.pi / 2)
        )
        object.__setattr__(self, "min_range", check_nonnegative(self.min_range, "min_range"))
        object.__setattr__(self, "max_range", check_positive(self.max_range, "max_range"))
        if self.min_range >= self.max_range:
            raise ValueError(
                f"`min_range` ({self.min_range}) must be < `max_range` ({self.max_range})"
            )

    def pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(rotation, position)``: camera axes as rows in the sheet frame, and its centre.

        A sheet-frame point ``p`` is at ``rotation @ (p - position)`` in the camera frame.
        """
        st, ct = np.sin(self.tilt), np.cos(self.tilt)
        sa, ca = np.sin(self.azimuth), np.cos(self.azimuth)
        position = self.distance * np.array([st * ca, st * sa, ct])
        z_axis = -position / self.distance
        x_axis = np.array([-sa, ca, 0.0])  # horizontal, perpendicular to the tilt plane
        y_axis = np.cross(z_axis, x_axis)
        return np.vstack([x_axis, y_axis, z_axis]), position

    def rays(self) -> NDArray[np.float64]:
        """``(height * width, 3)`` ray directions in the camera frame, scaled to z = 1."""
        v, u = np.mgrid[0 : self.height, 0 : self.width].astype(np.float64)
        return np.column_stack(
            [((u - self.cx) / self.fx).ravel(), ((v - self.cy) / self.fy).ravel(), np.ones(u.size)]
        )

    def sigma(self, depth) -> NDArray[np.float64]:
        """Standard deviation of the measured depth at ``depth`` (noise and quantisation)."""
        z2 = np.asarray(depth, dtype=np.float64) ** 2
        return np.sqrt((self.depth_noise * z2) ** 2 + (self.quantization * z2) ** 2 / 12.0)

    def describe(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


def cast_rays(
    camera: Camera, displacement, grid, offset, size, curvature, *, rays=None
) -> tuple[NDArray, NDArray, NDArray]:
    """Intersect every pixel ray with the deformed sheet over its rectangle.

    Parameters
    ----------
    camera : Camera
    displacement : (ny, nx) ndarray
        Displacement into the sheet on the simulation grid (indenter frame).
    grid : Grid
        The simulation grid (``origin``, ``spacing``).
    offset : (2,) array_like
        In-plane offset of the indenters: the sheet point ``(x, y)`` is
        displaced by ``displacement`` at ``(x, y) - offset``.
    size : (float, float)
        The sheet rectangle, centred on the origin.
    curvature : (float, float)
        Base shape of the sheet, ``z = (kx x^2 + ky y^2) / 2``.
    rays : (P, 3) ndarray, optional
        ``camera.rays()``, if already computed.

    Returns
    -------
    xy : (P, 2) ndarray
        Sheet-frame position of each pixel's hit (NaN where invalid).
    depth : (P,) ndarray
        Camera-frame z of the hit (NaN where invalid).
    valid : (P,) ndarray of bool
        Hit on the sheet, inside the depth range and not too oblique.

    Notes
    -----
    The sheet is the height field :math:`h(x, y) = (\\kappa_x x^2 + \\kappa_y
    y^2)/2 - u(x, y)` with :math:`u` bilinear between the grid's cell
    centres. The ray is :math:`\\mathbf c + s\\,\\mathbf d` with
    :math:`\\mathbf d` scaled so that :math:`s` is the camera depth; the
    first sign change of :math:`\\phi(s) = c_z + s d_z - h(c_{xy} +
    s\\,d_{xy})` (the visible surface) is bracketed by :data:`RAY_SAMPLES`
    samples between the planes of the highest and lowest surface level and
    refined by the Illinois variant of regula falsi.
    """
    rot, position = camera.pose()
    rays = camera.rays() if rays is None else rays
    dirs = np.ascontiguousarray(rays @ rot)  # sheet-frame directions, z_cam = s
    w = np.ascontiguousarray(displacement, dtype=np.float64)
    half = np.asarray(size, dtype=np.float64) / 2
    kx, ky = float(curvature[0]), float(curvature[1])
    base_hi = 0.5 * (max(kx, 0.0) * half[0] ** 2 + max(ky, 0.0) * half[1] ** 2)
    base_lo = 0.5 * (min(kx, 0.0) * half[0] ** 2 + min(ky, 0.0) * half[1] ** 2)
    lo, hi = base_lo - float(w.max()) - 1e-9, base_hi - min(float(w.min()), 0.0) + 1e-9
    s_hit, hx, hy = _cast(
        position,
        dirs,
        w,
        grid.origin[0],
        grid.origin[1],
        grid.spacing,
        float(offset[0]),
        float(offset[1]),
        kx,
        ky,
        half[0],
        half[1],
        lo,
        hi,
        RAY_SAMPLES,
        RAY_REFINE,
        RAY_TOL,
    )
    p = position + s_hit[:, None] * dirs
    xy = p[:, :2]
    with np.errstate(invalid="ignore"):
        valid = np.isfinite(s_hit) & (np.abs(xy[:, 0]) <= half[0]) & (np.abs(xy[:, 1]) <= half[1])
        valid &= (s_hit >= camera.min_range) & (s_hit <= camera.max_range)
    # incidence: angle between the ray and the surface normal (-h_x, -h_y, 1)
    idx = np.flatnonzero(valid)
    d = dirs[idx]
    cos_inc = (d[:, 0] * hx[idx] + d[:, 1] * hy[idx] - d[:, 2]) / np.sqrt(
        (hx[idx] ** 2 + hy[idx] ** 2 + 1.0) * np.sum(d**2, axis=1)
    )
    valid[idx] = cos_inc >= np.cos(camera.max_incidence)
    xy = np.where(valid[:, None], xy, np.nan)
    depth = np.where(valid, s_hit, np.nan)
    return xy, depth, valid


def noisy_depth(camera: Camera, depth, standard_normal) -> NDArray[np.float64]:
    """``depth`` plus :math:`k z^2` Gaussian noise, then quantised in inverse depth.

    Like a stereo or structured-light sensor's disparity, :math:`1/z` is
    rounded to multiples of ``quantization`` (1/m), i.e. depth steps of about
    ``quantization * z**2``.
    """
    z = depth + camera.depth_noise * depth**2 * standard_normal
    if camera.quantization > 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            z = 1.0 / (np.round(1.0 / (z * camera.quantization)) * camera.quantization)
    return z


def sample_uniform(size, spacing, gen) -> NDArray[np.float64]:
    """``round(area / spacing**2)`` points uniformly at random on the rectangle."""
    lx, ly = size
    n = max(1, int(round(lx * ly / spacing**2)))
    return (gen.random((n, 2)) - 0.5) * np.array([lx, ly])


def sample_poisson(size, spacing, gen) -> NDArray[np.float64]:
    """Poisson-disk (blue-noise) points on the rectangle, about one per ``spacing**2``.

    Bridson's algorithm with minimum distance ``POISSON_RADIUS_FACTOR *
    spacing``, compiled with numba: ``scipy.stats.qmc.PoissonDisk`` does the
    same but takes seconds for 10 000 points. Its random numbers are drawn
    from ``gen`` beforehand (the pool grows, from the same stream, if the
    algorithm needs more), so the result depends on the seed only.

    References
    ----------
    .. [1] R. Bridson, "Fast Poisson disk sampling in arbitrary dimensions",
           ACM SIGGRAPH 2007 Sketches. doi:10.1145/1278780.1278807
    """
    lx, ly = float(size[0]), float(size[1])
    radius = POISSON_RADIUS_FACTOR * spacing
    expected = int(lx * ly / spacing**2) + 16
    pool = gen.random(2 * expected * (2 * POISSON_CANDIDATES + 1) + 2)
    while True:
        pts, count, exhausted = _bridson(lx, ly, radius, POISSON_CANDIDATES, pool)
        if not exhausted:
            return pts[:count] - np.array([lx / 2, ly / 2])
        pool = np.concatenate([pool, gen.random(pool.size)])
