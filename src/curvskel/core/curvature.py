"""Per-point PCA curvature (surface variation) and normals, Eq. (1)-(5) of the paper."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._kernels._first_run import use_peer
from .._kernels.curvature_numpy import finish_numpy
from .._kernels.eigen import COLLINEAR_RTOL, _finish, pca_rows
from .._validation import as_points
from .neighbors import Neighborhoods

__all__ = ["CurvatureField", "compute_curvature", "COLLINEAR_RTOL"]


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


def compute_curvature(
    points, neighborhoods: Neighborhoods, *, viewpoint=None, direction=None
) -> CurvatureField:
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
        raise TypeError(
            f"`neighborhoods` must be a Neighborhoods; got {type(neighborhoods).__name__}"
        )
    n = len(pts)
    if neighborhoods.n_points != n:
        raise ValueError(
            f"`neighborhoods` has {neighborhoods.n_points} rows but `points` has {n} points"
        )
    implied = neighborhoods.implied_pca(pts)  # image windows, radius cells: nothing gathered
    if implied is not None:
        evals, normals, sizes = implied
    else:
        evals = np.empty((n, 3))
        normals = np.empty((n, 3))
        pca_rows(
            pts,
            neighborhoods.indptr,
            neighborhoods.indices,
            evals,
            normals,
            visit=neighborhoods.visit,
        )
        sizes = neighborhoods.sizes
    curvature = np.empty(n)
    if viewpoint is not None:
        target, towards = np.asarray(viewpoint, dtype=np.float64).reshape(3), True
    else:
        d = (
            np.array([0.0, 0.0, 1.0])
            if direction is None
            else np.asarray(direction, float).reshape(3)
        )
        target, towards = d, False
    # a first run whose numba cache lacks the kernel may run its numpy peer (_first_run)
    finish = finish_numpy if use_peer(_finish, n) else _finish
    n_degenerate = finish(pts, sizes, evals, normals, target, towards, curvature)
    return CurvatureField(curvature, normals, evals, n_degenerate)
