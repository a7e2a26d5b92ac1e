"""The reference surface: the plane the undeformed sheet lies in."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._kernels.normaldist import _along_normals
from .._kernels.stats import MAD_TO_SIGMA, bounds, median, pca_plane
from .._validation import as_points, check_positive, check_positive_int, finite_rows

__all__ = ["Plane", "ReferenceSurface", "fit_plane", "fit_quadric", "PLANE_TRIM_SIGMAS"]

#: Robust plane fit: points farther than this many robust standard
#: deviations from the current plane are left out of the next refit.
PLANE_TRIM_SIGMAS = 2.5
_PLANE_ITERATIONS = 5


@dataclass(frozen=True, eq=False)
class Plane:
    """A plane ``normal · (x - origin) = 0`` with an in-plane basis.

    Attributes
    ----------
    origin : (3,) ndarray of float64
        A point of the plane (the centroid of the inliers).
    normal : (3,) ndarray of float64
        Unit normal; "up" (positive heights) is the side it points to.
    axes : (2, 3) ndarray of float64
        Orthonormal in-plane directions ``u``, ``v`` with
        ``u x v = normal``.
    residual : float
        Robust standard deviation (1.4826 MAD) of the inliers' heights.
    n_inliers : int
        Points used by the final fit.
    quadric : (6,) ndarray of float64 or None
        A curved reference (:func:`fit_quadric`): coefficients
        ``c0 + c1 u + c2 v + c3 u^2 + c4 u v + c5 v^2`` of the surface's height
        over the plane at in-plane coordinates ``(u, v)``; heights are then
        measured from that surface. A wavy reference has the further terms
        of a cubic or quartic in the same order (10 or 15 coefficients: the
        monomials by total degree, ``u^3, u^2 v, u v^2, v^3, u^4, ...``). None:
        the plane itself.
    """

    origin: NDArray[np.float64]
    normal: NDArray[np.float64]
    axes: NDArray[np.float64]
    residual: float
    n_inliers: int
    quadric: NDArray[np.float64] | None = None

    def height(self, points) -> NDArray[np.float64]:
        """Signed distance of ``points`` from the plane (positive on the normal's side), or
        with a ``quadric`` their height above that surface along the plane's normal."""
        pts = np.asarray(points, dtype=np.float64)
        h = (pts - self.origin) @ self.normal
        if self.quadric is not None:
            h = (
                h
                - _quadric_design(self.project(pts), _poly_terms(len(self.quadric))) @ self.quadric
            )
        return h

    def project(self, points) -> NDArray[np.float64]:
        """In-plane coordinates ``(u, v)`` of ``points``, shape ``(N, 2)``."""
        return (np.asarray(points, dtype=np.float64) - self.origin) @ self.axes.T

    def to_dict(self) -> dict:
        return {
            "origin": self.origin.tolist(),
            "normal": self.normal.tolist(),
            "residual": self.residual,
            "n_inliers": self.n_inliers,
            "quadric": None if self.quadric is None else self.quadric.tolist(),
        }


def _poly_terms(n_coef):
    """Total degree of the polynomial with ``n_coef`` coefficients (6: 2, 10: 3, 15: 4)."""
    d = 0
    while (d + 1) * (d + 2) // 2 < n_coef:
        d += 1
    return d


def _quadric_design(uv, degree: int = 2):
    """Monomials of ``(u, v)`` by total degree: 1, u, v, u^2, uv, v^2, u^3, u^2 v, ..."""
    u, v = uv[:, 0], uv[:, 1]
    return np.column_stack([u ** (d - j) * v**j for d in range(degree + 1) for j in range(d + 1)])


def fit_quadric(
    points, plane: Plane, *, trim_sigmas: float = PLANE_TRIM_SIGMAS, degree: int = 2
) -> Plane:
    r"""The quadric height field over ``plane`` that best fits ``points``, refit without outliers.

    Parameters
    ----------
    points : (N, 3) array_like of float
        At least 12 points spread over the plane (a ring around a deformation),
        and at least as many as the polynomial has coefficients.
    plane : Plane
        The frame: heights along its normal, over its in-plane axes.
    trim_sigmas : float, optional
        Outlier cut for the refits, in robust standard deviations.
    degree : int, optional
        Total degree of the height polynomial: 2 (a quadric), or 3 or 4 for
        a wavy surface that no quadric follows.

    Returns
    -------
    Plane
        ``plane`` with :attr:`Plane.quadric` set and the residual and inliers of the quadric fit.

    Raises
    ------
    ValueError
        If fewer than 12 points are given or they do not determine a quadric.

    Notes
    -----
    A panel, a door or a pipe is curved: over a ring of radius :math:`\rho`
    a cylinder of radius :math:`R` departs from its best plane by about
    :math:`\rho^2 / (4R)`, which a plane reference adds to every depth. Locally
    any smooth surface is a quadric over its tangent plane (second-order
    Taylor expansion), so the ring's quadric follows the base where a plane
    cannot. Least squares in coordinates scaled by the ring's extent (the
    normal equations stay well conditioned at survey offsets), trimmed as
    :func:`fit_plane`.
    """
    pts = as_points(points)
    trim_sigmas = check_positive(trim_sigmas, "trim_sigmas")
    degree = check_positive_int(degree, "degree", minimum=2)
    if degree > 4:
        raise ValueError(f"`degree` must be 2, 3 or 4; got {degree}")
    n_coef = (degree + 1) * (degree + 2) // 2
    what = "a quadric" if degree == 2 else f"a degree-{degree} polynomial"
    if len(pts) < max(12, n_coef):
        raise ValueError(f"{what} needs at least {max(12, n_coef)} points; got {len(pts)}")
    uv = plane.project(pts)
    h = (pts - plane.origin) @ plane.normal
    span = float(np.abs(uv).max())
    if not span > 0:
        raise ValueError("the points do not spread over the plane; no quadric can be fitted")
    design = _quadric_design(uv / span, degree)
    keep = np.ones(len(pts), dtype=bool)
    for _ in range(_PLANE_ITERATIONS):
        coef = _least_squares(design[keep], h[keep])
        if coef is None:
            raise ValueError(f"the points do not determine {what} (too few or on a line)")
        new_keep = _inliers(h - design @ coef, keep, trim_sigmas, 1e-12 * span)
        if new_keep.sum() < max(12, n_coef) or np.array_equal(new_keep, keep):
            break
        keep = new_keep
    r = h - design @ coef
    residual = MAD_TO_SIGMA * median(np.abs(r[keep] - median(r[keep])))
    scale = np.array([span**d for d in range(degree + 1) for _ in range(d + 1)])
    return Plane(
        plane.origin, plane.normal, plane.axes, float(residual), int(keep.sum()), coef / scale
    )


#: A design whose Gram matrix's eigenvalues lie within this ratio (a condition number of at
#: most 1e3) is solved by its normal equations, coefficients within ~1e-10 relative of an SVD
#: solution; a worse one by numpy's SVD least squares.
_GRAM_CONDITION = 1e6


def _least_squares(design, h):
    """Least-squares coefficients of ``h`` over the columns of ``design`` (None when they do
    not determine it: rank-deficient, as ``numpy.linalg.lstsq`` decides). The normal equations
    where the design is well conditioned (a ring's monomials in coordinates scaled to [-1, 1]:
    5 times faster than the SVD, the footprint search's largest cost on a depth frame)."""
    gram = design.T @ design
    w = np.linalg.eigvalsh(gram)
    if w[0] > w[-1] / _GRAM_CONDITION:
        return np.linalg.solve(gram, design.T @ h)
    coef, _, rank, _ = np.linalg.lstsq(design, h, rcond=None)
    return coef if rank == design.shape[1] else None


def _inliers(residual, keep, trim_sigmas, floor):
    """The points within ``trim_sigmas`` robust deviations (of the current inliers ``keep``)
    of the inliers' median residual, the band at least ``floor`` wide: the next fit's points."""
    centre = median(residual[keep])
    sigma = MAD_TO_SIGMA * median(np.abs(residual[keep] - centre))
    return np.abs(residual - centre) <= max(trim_sigmas * sigma, floor)


def fit_plane(points, *, up=None, trim_sigmas: float = PLANE_TRIM_SIGMAS) -> Plane:
    """Least-squares plane through ``points``, refit without outliers.

    Parameters
    ----------
    points : (N, 3) array_like of float
        At least 3 non-collinear points.
    up : (3,) array_like of float, optional
        The normal is oriented to have a non-negative component along
        ``up`` (e.g. from the surface towards the sensor). Default +z.
    trim_sigmas : float, optional
        Outlier cut for the refits, in robust standard deviations.

    Returns
    -------
    Plane

    Raises
    ------
    ValueError
        If fewer than 3 points are given or they are collinear.

    Notes
    -----
    The first fit is total least squares (the PCA plane). Deformations are
    outliers of the flat sheet, so the fit is repeated on the points within
    ``trim_sigmas`` robust standard deviations of the previous plane, a few
    times; a dent covering less than half the sheet then no longer tilts or
    lowers the plane.
    """
    pts = as_points(points)
    trim_sigmas = check_positive(trim_sigmas, "trim_sigmas")
    if len(pts) < 3:
        raise ValueError(f"a plane needs at least 3 points; got {len(pts)}")
    lo, hi = bounds(pts)
    scale = float((hi - lo).max())
    keep = np.ones(len(pts), dtype=bool)
    origin, normal, axes = pca_plane(pts)
    for _ in range(_PLANE_ITERATIONS):
        new_keep = _inliers((pts - origin) @ normal, keep, trim_sigmas, 1e-12 * scale)
        if new_keep.sum() < 3 or np.array_equal(new_keep, keep):
            break
        keep = new_keep
        origin, normal, axes = pca_plane(pts[keep])
    d = pts[keep] - origin
    spread = np.linalg.eigvalsh(d.T @ d)[::-1]
    # collinear: the second spread is round-off of the first (~1e-16 of it)
    if spread[1] <= 1e-12 * max(spread[0], 1e-300):
        raise ValueError("the points are collinear (or coincide); no plane can be fitted")
    up_vec = (
        np.array([0.0, 0.0, 1.0]) if up is None else np.asarray(up, dtype=np.float64).reshape(3)
    )
    if normal @ up_vec < 0:
        normal = -normal
    u = axes[0] - (axes[0] @ normal) * normal
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    h = (pts[keep] - origin) @ normal
    residual = MAD_TO_SIGMA * median(np.abs(h - median(h)))
    return Plane(origin, normal, np.vstack([u, v]), residual, int(keep.sum()))


@dataclass(frozen=True, eq=False)
class ReferenceSurface:
    """An undeformed scan of the same surface, to measure displacement from.

    Build it with :meth:`build` (or :func:`curvskel.core.pipeline.reference_surface`;
    :func:`curvskel.analyze` does it when given ``reference=``).

    Attributes
    ----------
    points : (M, 3) ndarray of float64
        Reference surface points (neighbourhood centroids) with a defined normal.
    normals : (M, 3) ndarray of float64
        Their unit normals, oriented like the analysed cloud's ("up" = towards
        the sensor or the upper side of the sheet).
    source : str or None
    """

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    source: str | None = None

    def __post_init__(self):
        from .._kernels.columngrid import ColumnGrid

        pts = as_points(self.points, name="points")
        normals = as_points(self.normals, name="normals")
        if normals.shape != pts.shape:
            raise ValueError(
                f"`normals` must have the shape of `points` {pts.shape}; got {normals.shape}"
            )
        if len(pts) == 0:
            raise ValueError("a reference surface needs at least one point")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "normals", normals)
        # built once, read by every frame's displacement
        object.__setattr__(self, "_search", ColumnGrid(self.points))

    @classmethod
    def build(cls, points, neighborhoods, normals, *, source=None) -> ReferenceSurface:
        """The reference surface of an undeformed cloud from its neighbourhoods and PCA normals.

        Each point is replaced by its neighbourhood's centroid, which lies on
        the fitted tangent plane and averages the sensor noise away, so the
        displacement measured from it is only as noisy as the deformed cloud.
        """
        ok = finite_rows(normals)
        if ok.sum() < 3:
            raise ValueError(
                "the reference cloud has fewer than 3 points with a defined normal; "
                "is it the undeformed scan of the same surface?"
            )
        centroids = neighborhoods.means(points)
        return cls(centroids[ok], np.asarray(normals, dtype=np.float64)[ok], source)

    def displacement(self, points, valid=None) -> NDArray[np.float64]:
        """Signed displacement of each point from the reference surface.

        The point-to-plane distance to the nearest reference point, along that
        point's normal: positive towards the sensor / up, negative into the
        surface. NaN for invalid points. The nearest points are exact (those
        of a kd-tree, up to exact ties), found on a grid of columns over the
        reference's plane (:class:`curvskel._kernels.columngrid.ColumnGrid`).
        """
        pts = np.asarray(points, dtype=np.float64)
        ok = finite_rows(pts) if valid is None else np.asarray(valid, dtype=bool)
        out = np.full(len(pts), np.nan)
        idx = np.flatnonzero(ok)
        nearest = self._search.nearest(pts, idx)  # type: ignore[attr-defined]  # set by __post_init__
        _along_normals(np.ascontiguousarray(pts), idx, self.points, self.normals, nearest, out)
        return out
