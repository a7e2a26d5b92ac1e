"""Histogram of curvature (Eq. 7) and the thresholds that split it."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import MAD_TO_SIGMA, median, otsu_threshold
from .._validation import MAX_BINS, check_positive, check_positive_int
from ..errors import CurvskelDeprecationWarning
from .defaults import HISTOGRAM_BINS

__all__ = [
    "CurvatureHistogram",
    "Thresholds",
    "curvature_histogram",
    "threshold_otsu",
    "threshold_noise_floor",
    "noise_floors",
    "hysteresis_thresholds",
    "NOISE_FLOOR_MADS",
    "SEED_MADS",
    "BOUNDARY_SEED_FRACTION",
    "ROUNDOFF_CURVATURE",
]

#: The boundary level (the "no curvature" side) sits this many robust
#: standard deviations (1.4826 MAD) above the median curvature.
NOISE_FLOOR_MADS = 3.0
#: A seed (a deformation's critical point) must lie this many robust
#: standard deviations above the median curvature, as well as above Otsu's.
SEED_MADS = 10.0
#: On clean (noise-free) clouds the noise floor is ~0 and every point of the
#: sheet would join one region: the boundary level is at least this fraction
#: of the seed threshold.
BOUNDARY_SEED_FRACTION = 0.05
#: Curvature below this is float64 round-off on a plane (the eigen-solver is
#: exact to ~1e-15 of the trace): the automatic seed threshold is at least this,
#: so a noise-free flat sheet has no deformation.
ROUNDOFF_CURVATURE = 1e-12


@dataclass(frozen=True, eq=False)
class CurvatureHistogram:
    """The normalised curvature histogram :math:`H_P` of Eq. (7).

    Attributes
    ----------
    counts : (bins,) ndarray of int64
        Points per bin.
    edges : (bins + 1,) ndarray of float64
        Bin edges, from 0 to the largest curvature.
    density : (bins,) ndarray of float64
        ``counts / n_points``: the fraction of points per bin, Eq. (7). Sums
        to 1 unless an ``upper`` below the largest value left some out.
    n_points : int
        Points with a finite curvature that were counted.
    """

    counts: NDArray[np.int64]
    edges: NDArray[np.float64]
    density: NDArray[np.float64]
    n_points: int

    @property
    def centers(self) -> NDArray[np.float64]:
        return 0.5 * (self.edges[:-1] + self.edges[1:])

    @property
    def bins(self) -> int:
        return int(self.counts.shape[0])


def _finite(curvature) -> NDArray[np.float64]:
    c = np.asarray(curvature, dtype=np.float64).reshape(-1)
    c = c[np.isfinite(c)]
    if c.size == 0:
        raise ValueError(
            "`curvature` has no finite values; every neighbourhood was degenerate or invalid"
        )
    return c


def curvature_histogram(
    curvature, *, bins: int = HISTOGRAM_BINS, upper: float | None = None
) -> CurvatureHistogram:
    """Histogram of the finite curvature values, normalised by their count.

    Parameters
    ----------
    curvature : (N,) array_like of float
        Per-point curvature; NaN values (invalid or degenerate) are skipped.
    bins : int, optional
        Number of equal-width bins on ``[0, upper]``.
    upper : float, optional
        Upper edge; the largest curvature by default.

    Returns
    -------
    CurvatureHistogram

    Notes
    -----
    .. math:: H_P = \\frac{\\mathrm{Number}(c_{ij})}{\\mathrm{size}(P)}

    Eq. (7) of [1]_, with size(P) the number of points with a defined
    curvature, so ``density.sum() == 1`` (values above ``upper``, if given,
    fall in no bin but still count in size(P)).

    References
    ----------
    .. [1] Mateo, C. M., Gil, P., Torres, F.: Computation of curvature
       skeleton to measure deformations in surfaces. ROBOT 2017 (Iberian
       Robotics Conference); DOI not verified.
    """
    c = _finite(curvature)
    bins = check_positive_int(bins, "bins", minimum=2, maximum=MAX_BINS)
    top = float(c.max()) if upper is None else check_positive(upper, "upper")
    if top <= 0:
        top = 1e-12  # a perfect plane: every value is 0; keep a non-empty range
    counts, edges = np.histogram(c, bins=bins, range=(0.0, top))
    return CurvatureHistogram(counts.astype(np.int64), edges, counts / c.size, int(c.size))


def threshold_otsu(histogram: CurvatureHistogram) -> float:
    """Otsu's threshold :math:`\\varepsilon_{otsu}` of a curvature histogram.

    scikit-image's ``threshold_otsu`` on the histogram and its bin centres
    (bit for bit; a numpy copy of its algorithm, so that an analysis does not
    import ``skimage.filters``); points above it are the "curvature" class.

    Parameters
    ----------
    histogram : CurvatureHistogram
        From :func:`curvature_histogram`.

    Returns
    -------
    float

    References
    ----------
    .. [1] Otsu, N.: A threshold selection method from gray-level
       histograms. IEEE Trans. Syst. Man Cybern. 9(1), 62-66 (1979).
       :doi:`10.1109/TSMC.1979.4310076`
    """
    if not isinstance(histogram, CurvatureHistogram):
        raise TypeError(f"`histogram` must be a CurvatureHistogram; got {type(histogram).__name__}")
    if np.count_nonzero(histogram.counts) < 2:
        return float(histogram.edges[-1])  # a single occupied bin: nothing to split
    return float(otsu_threshold(histogram.counts, histogram.centers))


def threshold_noise_floor(curvature, *, n_mad: float = NOISE_FLOOR_MADS) -> float:
    """Curvature that a flat but noisy surface rarely exceeds.

    ``median + n_mad * 1.4826 * MAD`` of the finite curvatures.

    Parameters
    ----------
    curvature : (N,) array_like of float
    n_mad : float, optional
        Robust standard deviations above the median.

    Returns
    -------
    float

    Notes
    -----
    Otsu's method always splits a histogram, even that of a perfectly flat
    noisy sheet. On a *mostly flat* surface the median and the median
    absolute deviation describe the flat part (the noise) whatever the
    deformations do, so a value far above this floor is a real change of
    shape. The rule assumes deformations cover less than half the surface.
    """
    return noise_floors(curvature, (n_mad,))[0]


def _median_mad(c):
    """Median and median absolute deviation of the finite values ``c``."""
    med = median(c)
    dev = np.subtract(c, med)
    return med, median(np.abs(dev, out=dev))  # one full-size temporary, not two


def noise_floors(curvature, n_mads) -> list[float]:
    """:func:`threshold_noise_floor` for several ``n_mads`` at once (one median and MAD)."""
    c = _finite(curvature)
    n_mads = [check_positive(v, "n_mad") for v in n_mads]
    med, mad = _median_mad(c)
    return [med + v * MAD_TO_SIGMA * mad for v in n_mads]


@dataclass(frozen=True)
class Thresholds:
    """The seed and boundary levels of the region growing, with what they came from.

    Attributes
    ----------
    seed : float
        Curvature a critical point must reach: the larger of ``otsu`` and ``seed_floor``, at
        least ``ROUNDOFF_CURVATURE`` (or the level given).
    boundary : float
        Curvature down to which regions grow: the noise floor, at least
        ``BOUNDARY_SEED_FRACTION`` of the seed and at most the seed (or the level given).
    otsu : float
        Otsu's threshold :math:`\\varepsilon_{otsu}` of the histogram.
    noise_floor : float
        ``NOISE_FLOOR_MADS`` robust deviations above the median curvature.
    seed_floor : float
        ``SEED_MADS`` robust deviations above the median curvature.
    median : float
        Median of the finite curvatures.
    sigma : float
        Their robust standard deviation (1.4826 MAD).
    bins : int
        Bins of the histogram Otsu's threshold was taken on.
    histogram : CurvatureHistogram
        That histogram (left out of comparisons and of :meth:`to_dict`).
    levels : tuple of float
        Lower edges of the curvature levels above the flat one
        (:func:`~curvskel.core.levels.level_edges`), filled in by
        :func:`~curvskel.analyze`, which knows the number of levels; empty from
        :func:`hysteresis_thresholds`.
    """

    seed: float
    boundary: float
    otsu: float
    noise_floor: float
    seed_floor: float
    median: float
    sigma: float
    bins: int
    histogram: CurvatureHistogram = field(compare=False, repr=False)
    levels: tuple[float, ...] = ()

    def to_dict(self) -> dict:
        """The ``thresholds`` entry of ``analysis.json`` (JSON-ready)."""
        return {
            "otsu": self.otsu,
            "noise_floor": self.noise_floor,
            "seed_floor": self.seed_floor,
            "seed": self.seed,
            "boundary": self.boundary,
            "levels": list(self.levels),
            "bins": self.bins,
        }

    def __getitem__(self, key: str):
        """``thresholds["seed"]``, as when this record was a dict (before 0.3): deprecated, read
        ``thresholds.seed`` (or ``to_dict()[key]``) instead."""
        if key not in {f.name for f in fields(self)}:
            raise KeyError(key)
        warnings.warn(
            f"`thresholds[{key!r}]` is deprecated: Thresholds is a record now, read "
            f"`thresholds.{key}`",
            CurvskelDeprecationWarning,
            stacklevel=2,
        )
        return getattr(self, key)


def hysteresis_thresholds(
    curvature,
    *,
    bins: int = HISTOGRAM_BINS,
    seed_threshold: float | None = None,
    boundary_threshold: float | None = None,
) -> Thresholds:
    """The seed and boundary levels of the region growing, with what they came from.

    Parameters
    ----------
    curvature : (N,) array_like of float
        NaN = undefined, left out.
    bins : int, optional
        Histogram bins for Otsu's threshold.
    seed_threshold, boundary_threshold : float, optional
        Given levels; the automatic ones otherwise.

    Returns
    -------
    Thresholds
        The pair used, ``seed`` and ``boundary``, and ``otsu``, ``noise_floor``,
        ``seed_floor``, ``median`` and ``sigma`` it came from, with the
        :class:`CurvatureHistogram` Otsu's threshold was taken on (no ``levels``).

    Raises
    ------
    ValueError
        If a given ``boundary_threshold`` exceeds the seed threshold.
    """
    c = _finite(curvature)
    hist = curvature_histogram(c, bins=bins)
    otsu = threshold_otsu(hist)
    med, mad = _median_mad(c)
    sigma = MAD_TO_SIGMA * mad
    floor, seed_floor = med + NOISE_FLOOR_MADS * sigma, med + SEED_MADS * sigma
    seed = (
        seed_threshold if seed_threshold is not None else max(otsu, seed_floor, ROUNDOFF_CURVATURE)
    )
    if boundary_threshold is not None:
        boundary = boundary_threshold
    else:
        boundary = min(max(floor, BOUNDARY_SEED_FRACTION * seed), seed)
    if boundary > seed:
        raise ValueError(
            f"`boundary_threshold` ({boundary:g}) must not exceed the seed threshold ({seed:g})"
        )
    return Thresholds(
        seed=float(seed),
        boundary=float(max(boundary, np.finfo(float).tiny)),
        otsu=otsu,
        noise_floor=floor,
        seed_floor=seed_floor,
        median=med,
        sigma=sigma,
        bins=hist.bins,
        histogram=hist,
    )
