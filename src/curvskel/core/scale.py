"""Automatic choice of the neighbourhood scale from point spacing and sensor noise."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._kernels.stats import median
from .._validation import check_positive, check_positive_int, finite_rows
from ..cloud import PointCloud
from ._spacing import (
    SPACING_SAMPLE,
    _knn_rows,
    _spacing,
    _window_nearest,
    planar_rows,
    row_eigenvalues,
)
from .neighbors import Neighborhoods, _knn_with_moments, neighbors_radius, neighbors_window

__all__ = [
    "ScaleChoice",
    "estimate_noise",
    "choose_radius",
    "choose_window",
    "window_for_radius",
    "NOISE_CURVATURE_TARGET",
    "MIN_RADIUS_SPACINGS",
    "MAX_RADIUS_SPACINGS",
    "NOISE_K",
]

#: The radius is chosen so that pure sensor noise alone would give a curvature
#: of about this value (c ~ 2 sigma^2 / r^2 on a flat disc of radius r).
NOISE_CURVATURE_TARGET = 1.25e-3
#: Radius bounds, in mean point spacings: at least this many (about 130
#: points a neighbourhood, a curvature estimate within ~12 % of its noise
#: level). A dent's curvature grows as r^2 and the noise's falls as 1/r^2, so
#: wide neighbourhoods detect best; the coarser scales of curvskel.core.multiscale
#: take over above the first, and the footprint is measured on the heights
#: (see curvskel.core.regions.find_regions) ...
MIN_RADIUS_SPACINGS = 6.5
#: ... and at most this many (about 450 points), which bounds the work of the
#: first scale on very noisy clouds.
MAX_RADIUS_SPACINGS = 12.0
#: Neighbourhood size of the small-scale fit that measures the noise.
NOISE_K = 12
_SAMPLE = SPACING_SAMPLE  # the spacing's probes serve the noise estimate too
#: Pixel window searched for the NOISE_K nearest points on organized clouds.
NOISE_WINDOW = 7


@dataclass(frozen=True)
class ScaleChoice:
    """The automatically chosen curvature scale and how it was reached.

    Attributes
    ----------
    radius : float
        Neighbourhood radius, in cloud units.
    spacing : float
        Mean point spacing from the local density (:func:`~curvskel.core.neighbors.point_spacing`).
    noise : float
        Estimated standard deviation of the points about the surface.
    limited_by : str
        ``"noise"`` (the noise rule set the radius), ``"min_spacing"`` or
        ``"max_spacing"`` (a bound did).
    window : int or None
        For ``window="auto"`` on an organized cloud: the odd pixel window
        that spans the radius (:func:`window_for_radius`).
    """

    radius: float
    spacing: float
    noise: float
    limited_by: str
    window: int | None = None

    def to_dict(self) -> dict:
        return {
            "radius": self.radius,
            "spacing": self.spacing,
            "noise": self.noise,
            "limited_by": self.limited_by,
            "window": self.window,
            "noise_curvature_target": NOISE_CURVATURE_TARGET,
            "radius_bounds_spacings": [MIN_RADIUS_SPACINGS, MAX_RADIUS_SPACINGS],
        }


def estimate_noise(points, *, valid=None, rng=0, shape=None, neighborhoods=None) -> float:
    """Standard deviation of the points about a locally flat surface.

    The median smallest eigenvalue of ``NOISE_K``-point neighbourhoods is the
    variance along the normal; at that small scale a smooth surface's own
    bending adds almost nothing, so it measures the sensor noise. The median
    of the k-point sample variance of a Gaussian is scaled up by
    ``k / (k - 3)`` for the three degrees of freedom the plane fit removes.
    Where the typical ``NOISE_K``-point neighbourhood is collinear (scan
    lines: points dense along lines far apart), ``k`` is doubled until it is
    two-dimensional (:func:`~curvskel.core.neighbors.planar_rows`).
    Computed on at most 20 000 points drawn with ``rng``. On an organized
    cloud (``shape`` given) the ``NOISE_K`` nearest points are looked for in a
    7 x 7 pixel window (``NOISE_WINDOW``) instead of a kd-tree of the frame;
    with ``neighborhoods`` from :func:`~curvskel.core.neighbors.neighbors_knn`
    (``k >= NOISE_K``) the first ``NOISE_K`` of each sorted row are used.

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
    """
    return _noise(points, valid, rng, shape, neighborhoods, None)


def _noise(points, valid, rng, shape, neighborhoods, probed):
    """:func:`estimate_noise`; with ``probed``, the probes and their sorted rows ``(at, table)``
    the spacing found (:func:`~curvskel.core.neighbors.point_spacing`, the same sample size):
    the same probes, their first ``NOISE_K`` neighbours read instead of searched again."""
    pts = np.asarray(points, dtype=np.float64)
    ok = finite_rows(pts) if valid is None else np.asarray(valid, dtype=bool)
    idx = np.flatnonzero(ok)
    k = min(NOISE_K, len(idx))
    if k < 4:
        return 0.0
    at, rows = (None, None) if probed is None else probed
    if at is None:
        at = np.arange(len(idx))
        if (
            len(idx) > _SAMPLE
        ):  # whole neighbourhoods are needed: sample the centres, search all points
            at = np.random.default_rng(rng).choice(len(idx), _SAMPLE, replace=False)
    centres = idx[at]
    if shape is not None and _knn_rows(neighborhoods, len(pts), centres, k) is None:
        nn, _ = _window_nearest(pts, idx, shape, centres, k, NOISE_WINDOW // 2)
        nn = nn[(nn >= 0).all(axis=1)]
        if len(nn) == 0:
            return 0.0
        evals = row_eigenvalues(pts, nn)
    else:
        # scan lines: a small neighbourhood along one line measures no noise at all
        _, evals, k = planar_rows(pts, idx, at, k, neighborhoods=neighborhoods, rows=rows)
    lam0 = evals[:, 0]
    return float(np.sqrt(max(median(lam0), 0.0) * k / (k - 3)))


def _cloud_arrays(points, valid, shape):
    """A :class:`~curvskel.cloud.PointCloud`'s points, validity and grid shape, as
    :func:`~curvskel.core.pipeline.analyze` passes them; arrays are returned as given."""
    if isinstance(points, PointCloud):
        if valid is not None or shape is not None:
            raise ValueError(
                "`valid` and `shape` come from the PointCloud; give them only with an array"
            )
        return points.points, points.valid, points.shape
    return points, valid, shape


def choose_radius(points, *, valid=None, rng=0, shape=None) -> ScaleChoice:
    """Neighbourhood radius for the curvature, from spacing and noise.

    ``points`` is an ``(N, 3)`` array (with ``valid`` and, for an organized
    cloud, its ``(H, W)`` ``shape``) or a :class:`~curvskel.cloud.PointCloud`.

    Parameters
    ----------
    points : (N, 3) array_like of float, or PointCloud
        The cloud (a PointCloud brings its own validity and grid shape).
    valid : (N,) array_like of bool, optional
        Points to use (default: the finite ones).
    rng : int or numpy.random.Generator, optional
        Seed of the subsample the spacing and noise are measured on (one sample of
        probes, whose nearest neighbours are searched once for both).
    shape : (int, int), optional
        ``(H, W)`` of an organized cloud.

    Returns
    -------
    ScaleChoice
        The radius, with the spacing and noise it was chosen from.

    Notes
    -----
    On a flat disc of radius :math:`r` with noise :math:`\\sigma` along the
    normal, :math:`\\lambda_0 \\approx \\sigma^2` and
    :math:`\\lambda_1 = \\lambda_2 \\approx r^2 / 4`, so the curvature of pure
    noise is :math:`c \\approx 2\\sigma^2 / r^2`, while a bend of curvature
    :math:`\\kappa` gives :math:`c \\approx \\kappa^2 r^2 / 24`: noise falls and
    shape grows with the radius (the paper's Fig. 5). The rule takes the
    radius at which noise alone gives ``NOISE_CURVATURE_TARGET``,

    .. math:: r = \\sigma \\sqrt{2 / c_{target}}

    clipped to ``[MIN_RADIUS_SPACINGS, MAX_RADIUS_SPACINGS]`` point spacings.
    """
    points, valid, shape = _cloud_arrays(points, valid, shape)
    # one search of the sampled probes' nearest serves both (the noise reads the first NOISE_K)
    spacing, probed = _spacing(points, valid, rng, shape, None)
    noise = _noise(points, valid, rng, shape, None, probed)
    r = noise * np.sqrt(2.0 / NOISE_CURVATURE_TARGET)
    lo, hi = MIN_RADIUS_SPACINGS * spacing, MAX_RADIUS_SPACINGS * spacing
    limited = "noise"
    if r < lo:
        r, limited = lo, "min_spacing"
    elif r > hi:
        r, limited = hi, "max_spacing"
    return ScaleChoice(float(r), float(spacing), float(noise), limited)


def choose_window(points, *, valid=None, rng=0, shape=None) -> ScaleChoice:
    """:func:`choose_radius`, with the odd pixel window spanning that radius
    (:func:`window_for_radius`) recorded in ``ScaleChoice.window``: ``window="auto"``.

    Parameters
    ----------
    points : (N, 3) array_like of float, or PointCloud
        The cloud (a PointCloud brings its own validity and grid shape).
    valid : (N,) array_like of bool, optional
        Points to use (default: the finite ones).
    rng : int or numpy.random.Generator, optional
        Seed of the subsamples the spacing and noise are measured on.
    shape : (int, int), optional
        ``(H, W)`` of an organized cloud.

    Returns
    -------
    ScaleChoice
        As :func:`choose_radius`, with ``window`` set.
    """
    choice = choose_radius(points, valid=valid, rng=rng, shape=shape)
    return replace(choice, window=window_for_radius(choice.radius, choice.spacing))


def window_for_radius(radius: float, spacing: float) -> int:
    """Odd pixel window whose half-width is ``radius`` in pixels of ``spacing``.

    On a range image with pixel spacing :math:`s` (the median distance
    between neighbouring points) a ball of radius :math:`r` spans about
    :math:`r / s` pixels each way, so the square window of side
    :math:`2 \\operatorname{round}(r / s) + 1` (at least 3) sees the same scale
    at the typical depth: the automatic scale, at the cost of an image
    window, which :func:`curvskel.core.curvature.compute_curvature` takes in O(1)
    per pixel.

    Parameters
    ----------
    radius : float
        Neighbourhood radius, in the cloud's units.
    spacing : float
        Distance between neighbouring pixels' points, in the same units.

    Returns
    -------
    int
        An odd window side, at least 3.

    Examples
    --------
    >>> window_for_radius(0.01, 0.001)
    21
    """
    half = max(1, int(round(float(radius) / float(spacing))))
    return 2 * half + 1


_REACH_SAMPLE = 5_000


def _neighborhoods(cloud: PointCloud, k, radius, window, rng, scale: ScaleChoice | None = None):
    """The neighbourhoods :func:`~curvskel.analyze` uses: k nearest, a fixed radius, a pixel
    window, a :class:`ScaleChoice` made beforehand, or (none given) the automatic radius;
    and the choice made (None when the scale was given)."""
    given = [
        (name, v) for name, v in (("k", k), ("radius", radius), ("window", window)) if v is not None
    ]
    if len(given) > 1:
        raise ValueError(
            f"give at most one of `k`, `radius` and `window`; got {', '.join(n for n, _ in given)}"
        )
    choice: ScaleChoice | None = None
    if scale is not None:
        if not isinstance(scale, ScaleChoice):
            raise TypeError(
                f"`scale` must be a ScaleChoice (from choose_radius or choose_window); "
                f"got {type(scale).__name__}"
            )
        if given:
            raise ValueError(f"give either `scale` or `{given[0][0]}`, not both")
        if scale.window is not None and not cloud.organized:
            raise ValueError(
                "`scale` holds a pixel window, which needs an organized cloud; "
                "choose it with choose_radius for unstructured clouds"
            )
        # the chosen window or radius, built below as if given
        choice = scale
        if scale.window is not None:
            window = scale.window
        else:
            radius = scale.radius
    if k is not None:
        k = check_positive_int(k, "k", minimum=3)
        nb = _knn_with_moments(cloud.points, k, valid=cloud.valid)
    elif window is not None:
        if cloud.shape is None:
            raise ValueError(
                "`window` needs an organized cloud (a depth-camera grid); use `k` or `radius`"
            )
        if isinstance(window, str):
            if window != "auto":
                raise ValueError(
                    f"`window` must be an odd number of pixels or 'auto'; got {window!r}"
                )
            choice = choose_window(cloud.points, valid=cloud.valid, rng=rng, shape=cloud.shape)
            window = choice.window
        nb = neighbors_window(cloud.valid, cloud.shape, window)
    else:
        if radius is None:
            choice = choose_radius(cloud.points, valid=cloud.valid, rng=rng, shape=cloud.shape)
            radius = choice.radius
        radius = check_positive(radius, "radius")
        nb = neighbors_radius(cloud.points, radius, valid=cloud.valid, shape=cloud.shape)
    return nb, choice


def _neighborhood_reach(points, nb: Neighborhoods, sizes, rng) -> float:
    """Typical radius of the neighbourhoods (the scale the curvature sees): the radius, or
    the median farthest-neighbour distance over at most ``_REACH_SAMPLE`` rows (for a pixel
    window divided by sqrt 2: the half-width, not the corner)."""
    if nb.method == "radius":
        return float(nb.parameters["radius"])
    rows = np.flatnonzero(sizes >= 3)
    if len(rows) > _REACH_SAMPLE:
        rows = np.sort(np.random.default_rng(rng).choice(rows, _REACH_SAMPLE, replace=False))
    reach = median(nb.radii(points, rows)[rows])
    # a square window spans the disc of its half-width (window="auto" is chosen so, from
    # the automatic radius); its farthest neighbours, the corners, are sqrt(2) farther
    return reach / np.sqrt(2.0) if nb.method == "window" else reach
