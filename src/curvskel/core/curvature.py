"""Per-point PCA curvature (surface variation) and normals, Eq. (1)-(5) of the paper."""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from .._kernels.eigen import pca_rows
from .._validation import as_points
from .neighbors import Neighborhoods

__all__ = ["CurvatureField", "compute_curvature", "COLLINEAR_RTOL"]

#: A neighbourhood whose middle eigenvalue is at most this fraction of the
#: largest is collinear (or has fewer than 3 distinct points): no plane and no
#: curvature can be fitted to it, and it gets NaN.
COLLINEAR_RTOL = 1e-10

@dataclass(frozen=True, eq=False)
class CurvatureField:
    """Curvature and normals of every point.

    Attributes
    ----------
    curvature : (N,) ndarray of float64
        Surface variation :math:`\\lambda_0 / (\\lambda_0 + \\lambda_1 + \\lambda_2)`
        in [0, 1/3]; NaN for invalid points and degenerate neighbourhoods.
    normals : (N, 3) ndarray of float64
        Unit eigenvector of :math:`\\lambda_0`, oriented (see
        :func:`compute_curvature`); NaN where ``curvature`` is NaN.
    eigenvalues : (N, 3) ndarray of float64
        :math:`\\lambda_0 \\le \\lambda_1 \\le \\lambda_2` of the neighbourhood
        covariance (normalised by the neighbourhood size, as in PCL).
    n_degenerate : int
        Valid points whose neighbourhood had fewer than 3 points or was
        collinear (curvature NaN).
    """

    curvature: NDArray[np.float64]
    normals: NDArray[np.float64]
    eigenvalues: NDArray[np.float64]
    n_degenerate: int

    @property
    def defined(self) -> NDArray[np.bool_]:
        """Points with a finite curvature."""
        return np.isfinite(self.curvature)


@numba.njit(cache=True)
def _finish(points, sizes, evals, normals, target, towards, curvature):  # pragma: no cover - compiled
    """Curvature from the eigenvalues, NaN for degenerate rows, normals oriented.

    ``towards``: flip each normal to face the point ``target`` (a viewpoint),
    else to have a non-negative component along the direction ``target``.
    Returns the number of degenerate (non-empty) rows.
    """
    # one light pass: serial (a parallel kernel would cost more to compile, on
    # the first run after installing, than it saves on a million points)
    n = sizes.shape[0]
    bad = 0
    for i in range(n):
        m = sizes[i]
        if m >= 3 and evals[i, 1] > COLLINEAR_RTOL * evals[i, 2]:
            curvature[i] = evals[i, 0] / (evals[i, 0] + evals[i, 1] + evals[i, 2])
            if towards:
                dot = (normals[i, 0] * (target[0] - points[i, 0]) + normals[i, 1] * (target[1] - points[i, 1])
                       + normals[i, 2] * (target[2] - points[i, 2]))
            else:
                dot = normals[i, 0] * target[0] + normals[i, 1] * target[1] + normals[i, 2] * target[2]
            if dot < 0:
                for k in range(3):
                    normals[i, k] = -normals[i, k]
        else:
            curvature[i] = np.nan
            for k in range(3):
                normals[i, k] = np.nan
            if m > 0:
                bad += 1
    return bad


def compute_curvature(points, neighborhoods: Neighborhoods, *, viewpoint=None,
                      direction=None) -> CurvatureField:
    """PCA curvature and normal of every point from its neighbourhood.

    Parameters
    ----------
    points : (N, 3) array_like of float
        Coordinates; rows with an empty neighbourhood may hold NaN.
    neighborhoods : Neighborhoods
        Neighbour lists from :mod:`curvskel.core.neighbors`.
    viewpoint : (3,) array_like of float, optional
        Flip each normal to face this point (the sensor), as PCL's
        ``flipNormalTowardsViewpoint``.
    direction : (3,) array_like of float, optional
        Used when ``viewpoint`` is None: flip each normal to have a
        non-negative component along this direction (e.g. the reference
        plane's normal). With neither, normals face +z.

    Returns
    -------
    CurvatureField

    Notes
    -----
    For the neighbourhood :math:`N_j` of :math:`k` points with centroid
    :math:`\\bar p`, the covariance is

    .. math:: C = \\frac{1}{k} \\sum_{p \\in N_j} (p - \\bar p)(p - \\bar p)^T

    (Eq. (1) of [1]_ up to the factor :math:`1/k`, which cancels in the
    curvature). Its eigenvalues :math:`\\lambda_0 \\le \\lambda_1 \\le \\lambda_2`
    give the surface variation of Pauly et al. [2]_, Eq. (5) of [1]_:

    .. math:: c = \\frac{\\lambda_0}{\\lambda_0 + \\lambda_1 + \\lambda_2}

    exactly the ``curvature`` of PCL's ``NormalEstimation``. It is 0 on a
    plane and at most 1/3 (isotropic scatter). The Turk-Pentland trick of
    Eq. (2)-(4) of [1]_ pays only for large matrices; for 3x3 a direct
    symmetric eigen-solver is exact and cheap: here a compiled closed-form
    solver with a Jacobi fallback where two eigenvalues close up, accurate to
    float64 round-off for eigenvalues and eigenvectors alike (it agrees with
    LAPACK's ``numpy.linalg.eigh`` to about 1e-15). Coordinates are centred on
    the neighbourhood centroid and accumulated in float64. Image windows
    (:func:`~curvskel.core.neighbors.neighbors_window`) are not gathered point by
    point: their moments come from running, centred window statistics in O(1)
    per pixel whatever the window size, equal to the gathered result to
    round-off. Neighbourhoods with fewer than 3 points, or
    whose :math:`\\lambda_1 \\le` ``COLLINEAR_RTOL`` :math:`\\lambda_2`
    (collinear or coincident points), get NaN and are counted in
    ``n_degenerate``.

    References
    ----------
    .. [1] Mateo, C. M., Gil, P., Torres, F.: Computation of curvature
       skeleton to measure deformations in surfaces. ROBOT 2017 (Iberian
       Robotics Conference); DOI not verified.
    .. [2] Pauly, M., Gross, M., Kobbelt, L. P.: Efficient simplification of
       point-sampled surfaces. IEEE Visualization 2002, 163-170.
       :doi:`10.1109/VISUAL.2002.1183771`

    Examples
    --------
    >>> import numpy as np
    >>> from curvskel.core.neighbors import neighbors_knn
    >>> xy = np.random.default_rng(0).random((200, 2))
    >>> plane = np.column_stack([xy, np.zeros(200)])
    >>> field = compute_curvature(plane, neighbors_knn(plane, 10))
    >>> float(np.abs(field.curvature).max()) < 1e-12
    True
    """
    pts = as_points(points, allow_nonfinite=True)
    if not isinstance(neighborhoods, Neighborhoods):
        raise TypeError(f"`neighborhoods` must be a Neighborhoods; got {type(neighborhoods).__name__}")
    n = len(pts)
    if neighborhoods.n_points != n:
        raise ValueError(f"`neighborhoods` has {neighborhoods.n_points} rows but `points` has {n} points")
    implied = neighborhoods.implied_pca(pts)  # image windows, radius cells: nothing gathered
    if implied is not None:
        evals, normals, sizes = implied
    else:
        evals = np.empty((n, 3))
        normals = np.empty((n, 3))
        pca_rows(pts, neighborhoods.indptr, neighborhoods.indices, evals, normals, visit=neighborhoods.visit)
        sizes = neighborhoods.sizes
    curvature = np.empty(n)
    if viewpoint is not None:
        target, towards = np.asarray(viewpoint, dtype=np.float64).reshape(3), True
    else:
        d = np.array([0.0, 0.0, 1.0]) if direction is None else np.asarray(direction, float).reshape(3)
        target, towards = d, False
    n_degenerate = _finish(pts, sizes, evals, normals, target, towards, curvature)
    return CurvatureField(curvature, normals, evals, n_degenerate)
