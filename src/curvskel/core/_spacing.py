"""The mean point spacing of a cloud, from the distance to its m-th nearest neighbours.

:func:`point_spacing` (public in :mod:`curvskel.core.neighbors`) and the
probes' neighbour rows it reads or finds, which the noise estimate of
:mod:`curvskel.core.scale` reads again; the rows grow until the typical
neighbourhood is two-dimensional (:func:`planar_rows`).
"""

from __future__ import annotations

import numpy as np

from .._kernels.eigen import pca_rows
from .._kernels.stats import median
from .._validation import check_shape, valid_subset
from ._nearest import nearest_rows

__all__ = ["point_spacing", "planar_rows", "row_eigenvalues"]

#: Points sampled (seeded) to estimate the spacing of a large cloud.
SPACING_SAMPLE = 20_000
#: Pixel window in which organized clouds look for a point's neighbours.
SPACING_WINDOW = 5
#: Neighbours (the point itself included) whose farthest one measures the
#: local density behind the spacing (the 5 x 5 window holds 25 pixels).
SPACING_K = 25
#: A neighbourhood is two-dimensional, not a scan line, when its middle
#: principal variance is at least this fraction of its largest.
PLANAR_RATIO = 0.6
#: Largest neighbourhood :func:`planar_rows` grows to.
MAX_PLANAR_K = 385


def _window_nearest(points, valid, shape, centres, k, half):
    """k nearest valid pixels of each centre inside its pixel window (organized clouds)."""
    from .._kernels.window import window_knn

    h, w = check_shape(shape)
    if h * w != len(points):
        raise ValueError(f"`shape` {(h, w)} does not match the {len(points)} points")
    ok = np.zeros(len(points), dtype=bool)
    ok[valid] = True
    nn = np.empty((len(centres), k), dtype=np.int64)
    dist = np.empty((len(centres), k))
    window_knn(points, ok, h, w, np.asarray(centres, dtype=np.int64), k, half, nn, dist)
    return nn, dist


def _knn_rows(neighborhoods, n, rows, k):
    """The ``k`` nearest neighbours (sorted by distance) of ``rows`` from a k-NN table, or None."""
    if neighborhoods is None or neighborhoods.method != "knn" or neighborhoods.parameters["k"] < k:
        return None
    if neighborhoods.n_points != n:
        raise ValueError(
            f"`neighborhoods` has {neighborhoods.n_points} rows but `points` has {n} points"
        )
    if neighborhoods.balls is not None and neighborhoods._indptr is None:  # implied: found again
        return neighborhoods.balls.rows(rows, k)
    return neighborhoods.indices[neighborhoods.indptr[rows][:, None] + np.arange(k)]


def point_spacing(points, *, valid=None, rng=0, shape=None, neighborhoods=None) -> float:
    """Mean point spacing, :math:`1 / \\sqrt{\\rho}` for the local density :math:`\\rho`.

    Estimated on at most ``SPACING_SAMPLE`` points drawn with ``rng`` so the
    cost stays small on big clouds. On an organized cloud (``shape`` given)
    the neighbours are looked for among the pixels of a 5 x 5 window
    (``SPACING_WINDOW``) rather than in the whole frame; with
    ``neighborhoods`` from :func:`neighbors_knn` (``k >= SPACING_K``) its
    sorted rows are read instead of searching again.

    Parameters
    ----------
    points : (N, 3) array_like of float
    valid : (N,) array_like of bool, optional
        Points to use (default: the finite ones).
    rng : int or numpy.random.Generator, optional
        Seed of the subsample.
    shape : (int, int), optional
        ``(H, W)`` of an organized cloud: neighbours are looked for in pixel windows.
    neighborhoods : Neighborhoods, optional
        k-nearest rows already computed, read instead of searching again.

    Returns
    -------
    float
        The spacing in the cloud's units.

    Raises
    ------
    ValueError
        If fewer than 2 distinct valid points exist.

    Notes
    -----
    The nearest-neighbour distance depends on how the surface was sampled,
    not only on how densely: at the same density it is the grid step on a
    grid, about 0.86 of the mean spacing on a Poisson-disk sample and 0.5 on
    uniformly random points. The distance :math:`d_m` to the ``m``-th
    neighbour does not: for points of density :math:`\\rho` on a surface,
    :math:`\\rho \\pi d_m^2` is the count of a disc, Gamma(m)-distributed
    for random points, whose median is about :math:`m - 1/3`, so

    .. math:: s = \\sqrt{\\pi \\operatorname{median}(d_m^2) / (m - 1/3)}

    with ``m = SPACING_K - 1`` (measured within 5 % of
    :math:`\\sqrt{A / N}` on grids, jittered grids, Poisson-disk and random
    samples). A scan-line sampling (dense along lines far apart) has
    collinear neighbourhoods: ``m`` is doubled until the typical
    neighbourhood is two-dimensional (:func:`planar_rows`). Duplicate points
    count as points.
    """
    return _spacing(points, valid, rng, shape, neighborhoods)[0]


def _spacing(points, valid, rng, shape, neighborhoods):
    """:func:`point_spacing`, and the probes ``at`` (positions into the valid points) with
    the sorted rows it found or read for them, ``(at, table)``, which the noise estimate of the
    same probes reads (None where pixel windows were searched)."""
    pts, idx = valid_subset(points, valid)
    if len(idx) < 2:
        raise ValueError(
            f"at least 2 valid points are needed to measure the spacing; got {len(idx)}"
        )
    gen = np.random.default_rng(rng)
    at = (
        np.arange(len(idx))
        if len(idx) <= SPACING_SAMPLE
        else gen.choice(len(idx), SPACING_SAMPLE, replace=False)
    )
    probe = idx[at]
    k = min(SPACING_K, len(idx))
    found = None
    if shape is not None and _knn_rows(neighborhoods, len(pts), probe, k) is None:
        _, dist = _window_nearest(pts, idx, shape, probe, k, SPACING_WINDOW // 2)
        # rows cut by the frame's edge or invalid pixels hold fewer neighbours
        m = np.count_nonzero(np.isfinite(dist), axis=1) - 1
        far = np.where(m >= 1, dist[np.arange(len(dist)), np.maximum(m, 0)], np.nan)
    else:
        table, _, k = planar_rows(pts, idx, at, k, neighborhoods=neighborhoods)
        far = np.linalg.norm(pts[table[:, -1]] - pts[probe], axis=1)
        m = np.full(len(far), k - 1)
        found = (at, table)
    use = np.isfinite(far) & (far > 0) & (m >= 3)
    if not use.any():
        dist = np.linalg.norm(pts[idx] - pts[idx[0]], axis=1)
        if not (dist > 0).any():
            raise ValueError("all valid points coincide; the spacing is undefined")
        # too few points for a density: the one distance there is
        return float(dist[dist > 0].min()), found
    return float(np.sqrt(np.pi * median(far[use] ** 2 / (m[use] - 1.0 / 3.0)))), found


def row_eigenvalues(points, table):
    """Ascending covariance eigenvalues of each row of a ``(P, k)`` neighbour table
    (NaN for rows of fewer than 3 points), from the curvature's PCA kernel."""
    table = np.asarray(table, dtype=np.int64)
    evals = np.empty((len(table), 3))
    pca_rows(
        np.ascontiguousarray(points, dtype=np.float64),
        np.arange(0, table.size + 1, max(table.shape[1], 1), dtype=np.int64),
        table.reshape(-1),
        evals,
        np.empty((len(table), 3)),
    )
    return evals


def planar_rows(points, idx, at, k, *, neighborhoods=None, rows=None):
    """The ``k`` nearest valid points of the probes ``idx[at]`` (the probe first),
    with ``k`` doubled until the typical probe's neighbourhood is two-dimensional;
    read from the k-NN table ``neighborhoods`` or the probes' own sorted ``rows``
    (``(P, K)``, for ``k <= K``) where they hold enough neighbours.

    A neighbourhood is two-dimensional when its middle principal variance is
    at least ``PLANAR_RATIO`` of its largest (a disc of random points gives
    0.65-0.9, a disc of a grid 1); the median probe decides, so the border of
    a sheet (half discs) does not. Points along scan lines far apart have
    collinear small neighbourhoods, whose spacing or noise would measure one
    line only. ``k`` stops at ``MAX_PLANAR_K`` or the number of points.

    Returns
    -------
    table : (P, k) ndarray of int64
        Neighbours, nearest first.
    evals : (P, 3) ndarray of float64
        Eigenvalues of each row's covariance, ascending (NaN for < 3 points).
    k : int
        The neighbourhood size reached.
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    at = np.asarray(at, dtype=np.int64)
    while True:
        table = rows[:, :k] if rows is not None and rows.shape[1] >= k else None
        if table is None:
            table = _knn_rows(neighborhoods, len(pts), idx[at], k)
        if table is None:
            table = nearest_rows(pts, idx, k, np.empty((len(at), k), dtype=np.int64), at)
        table = np.asarray(table, dtype=np.int64)
        evals = row_eigenvalues(pts, table)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = evals[:, 1] / evals[:, 2]
        ratio = ratio[np.isfinite(ratio)]
        top = min(MAX_PLANAR_K, len(idx))
        if k >= top or (ratio.size and median(ratio) >= PLANAR_RATIO):
            return table, evals, k
        k = min(2 * k - 1, top)
