"""Tests of curvskel.core.threshold: Eq. (7) histogram, Otsu (skimage + its definition), noise floor."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curvskel._kernels.stats import otsu_threshold, otsu_threshold_values
from curvskel.core.threshold import (
    NOISE_FLOOR_MADS,
    CurvatureHistogram,
    curvature_histogram,
    hysteresis_thresholds,
    threshold_noise_floor,
    threshold_otsu,
)
from curvskel.errors import CurvskelDeprecationWarning
from strategies import seeds

skfilters = pytest.importorskip("skimage.filters")


def _mixture(seed: int, n: int = 2000, frac: float = 0.15):
    """Curvature-like values (a flat majority near 0, a curved minority, one exact 0) and which are curved."""
    rng = np.random.default_rng(seed)
    flat = np.abs(rng.normal(0.0, 2e-3, n))
    curved = rng.normal(0.1, 0.01, int(frac * n))
    c = np.concatenate([flat, curved])
    c[0] = 0.0  # so that skimage's (min, max) range is our (0, max) range
    return c, np.arange(c.size) >= n


def _between_class_variance(counts, centers, i):
    """Otsu's sigma_B^2 = w1 w2 (mu1 - mu2)^2 for classes bins[:i+1] and bins[i+1:]."""
    w1, w2 = counts[: i + 1].sum(), counts[i + 1 :].sum()
    if w1 == 0 or w2 == 0:
        return 0.0
    mu1 = (counts[: i + 1] * centers[: i + 1]).sum() / w1
    mu2 = (counts[i + 1 :] * centers[i + 1 :]).sum() / w2
    return w1 * w2 * (mu1 - mu2) ** 2


# ---------------------------------------------------------------- histogram


@pytest.mark.parametrize("bins", [2, 16, 256])
def test_histogram_equals_numpy(bins):
    c, _ = _mixture(0)
    c_nan = np.concatenate([c, [np.nan, np.nan]])
    hist = curvature_histogram(c_nan, bins=bins)
    assert isinstance(hist, CurvatureHistogram)
    counts, edges = np.histogram(c, bins=bins, range=(0.0, c.max()))
    np.testing.assert_array_equal(hist.counts, counts)
    np.testing.assert_allclose(hist.edges, edges, rtol=0, atol=0)
    np.testing.assert_allclose(hist.density, counts / c.size, rtol=1e-15)
    assert hist.density.sum() == pytest.approx(1.0, rel=1e-12)
    assert hist.n_points == c.size and hist.bins == bins
    np.testing.assert_allclose(hist.centers, 0.5 * (edges[:-1] + edges[1:]))


def test_histogram_counts_by_hand():
    # values in the middle of bins of width 0.1 on [0, 1]; the max (1.0) falls in the last bin
    c = np.array([0.05, 0.05, 0.25, 0.95, 1.0, np.nan])
    hist = curvature_histogram(c, bins=10)
    np.testing.assert_array_equal(hist.counts, [2, 0, 1, 0, 0, 0, 0, 0, 0, 2])
    np.testing.assert_allclose(hist.density, np.array([2, 0, 1, 0, 0, 0, 0, 0, 0, 2]) / 5)
    # with an explicit upper edge 0.5 (edges 0, 0.25, 0.5; 0.25 opens the second
    # bin), values above it fall in no bin but still count in size(P) of Eq. (7)
    capped = curvature_histogram(c, bins=2, upper=0.5)
    np.testing.assert_array_equal(capped.counts, [2, 1])
    np.testing.assert_allclose(capped.density, [2 / 5, 1 / 5])
    assert capped.n_points == 5


def test_histogram_of_a_perfect_plane():
    hist = curvature_histogram(np.zeros(50), bins=8)
    assert hist.counts[0] == 50 and hist.counts[1:].sum() == 0
    assert hist.edges[-1] > 0


@given(seed=seeds, n=st.integers(1, 300), bins=st.integers(2, 64))
@settings(max_examples=40)
def test_property_density_sums_to_one(seed, n, bins):
    c = np.random.default_rng(seed).exponential(0.01, n)
    hist = curvature_histogram(c, bins=bins)
    assert hist.counts.sum() == n
    assert hist.density.sum() == pytest.approx(1.0, rel=1e-12)


# -------------------------------------------------------------------- Otsu


@pytest.mark.parametrize("seed, frac", [(0, 0.15), (1, 0.4), (2, 0.05)])
@pytest.mark.parametrize("bins", [32, 256])
def test_otsu_equals_skimage_on_the_data(seed, frac, bins):
    c, curved = _mixture(seed, frac=frac)
    hist = curvature_histogram(c, bins=bins)
    eps = threshold_otsu(hist)
    # skimage bins the raw data on [min, max] = [0, max], the same bins
    assert eps == pytest.approx(float(skfilters.threshold_otsu(c, nbins=bins)), rel=1e-12)
    # The modes (|N(0, 2e-3)| and N(0.1, 0.01)) are separated by empty bins and
    # sigma_B^2 is the same for every split in that gap: the threshold (a bin
    # centre; its bin is the lower class) separates the two classes exactly.
    half_bin = 0.5 * (hist.edges[1] - hist.edges[0])
    assert np.all(c[~curved] < eps + half_bin)
    assert np.all(c[curved] > eps + half_bin)


@given(seed=seeds, bins=st.integers(2, 128), n=st.integers(2, 400))
@settings(max_examples=40)
def test_otsu_maximises_between_class_variance(seed, bins, n):
    rng = np.random.default_rng(seed)
    c = np.concatenate([rng.exponential(0.01, n), rng.uniform(0.0, 0.3, n // 5)])
    hist = curvature_histogram(c, bins=bins)
    eps = threshold_otsu(hist)
    counts = hist.counts.astype(np.float64)
    centers = hist.centers
    if np.count_nonzero(counts) < 2:
        assert eps == hist.edges[-1]
        return
    # Brute force over every bin centre: the threshold's between-class
    # variance is the maximum (ties to round-off allowed).
    scores = np.array([_between_class_variance(counts, centers, i) for i in range(bins - 1)])
    i = int(np.flatnonzero(np.isclose(centers, eps, rtol=1e-12, atol=0))[0])
    assert i < bins - 1
    assert scores[i] >= scores.max() * (1 - 1e-6)


def _histograms(seed):
    """Histograms of every shape the pipeline meets: counts of random mixtures with empty runs
    (also at both ends), spikes, ties, a single pair of bins; centres on [0, top]."""
    rng = np.random.default_rng(seed)
    bins = int(rng.integers(2, 300))
    kind = seed % 4
    if kind == 0:
        counts = rng.integers(0, 50, bins)
    elif kind == 1:
        counts = np.bincount(rng.integers(0, bins, int(rng.integers(2, 5000))), minlength=bins)
    elif kind == 2:
        counts = (rng.random(bins) < 0.1) * rng.integers(1, 10**6, bins)
    else:
        counts = np.zeros(bins, dtype=np.int64)
        counts[rng.choice(bins, size=min(bins, 2), replace=False)] = rng.integers(1, 100, 2)[
            : min(bins, 2)
        ]
    counts[int(rng.integers(bins))] += 1  # at least one occupied bin
    edges = np.linspace(0.0, float(rng.exponential(0.05)) + 1e-9, bins + 1)
    return counts.astype(np.int64), (edges[:-1] + edges[1:]) / 2


@pytest.mark.parametrize("seed", range(400))
def test_otsu_is_skimage_bit_for_bit(seed):
    # the numpy copy of skimage's algorithm (so that an analysis does not import
    # skimage.filters) must give the same float, not a close one
    counts, centers = _histograms(seed)
    if np.count_nonzero(counts) >= 2:
        assert otsu_threshold(counts, centers) == skfilters.threshold_otsu(hist=(counts, centers))
    values = np.random.default_rng(seed).gamma(1 + seed % 3, 0.01, 4 + seed % 97)
    if seed % 5 == 0:
        values = np.round(values, 2)  # ties
    assert otsu_threshold_values(values) == skfilters.threshold_otsu(values)
    assert otsu_threshold_values(np.full(7, 0.25)) == skfilters.threshold_otsu(np.full(7, 0.25))


def test_otsu_of_a_histogram_does_not_import_skimage():
    code = (
        "import sys, numpy as np; from curvskel.core.threshold import curvature_histogram, "
        "threshold_otsu; threshold_otsu(curvature_histogram(np.arange(10.0), bins=4)); "
        "assert 'skimage.filters' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_otsu_single_occupied_bin_returns_the_top_edge():
    hist = curvature_histogram(np.full(20, 0.01), bins=16)
    assert threshold_otsu(hist) == hist.edges[-1]


def test_otsu_bimodal_by_hand():
    # two spikes at bin centres 0.5 and 9.5 of 10 unit bins: every split in
    # between has the same classes, so the first (the lower spike's bin) wins
    c = np.array([0.5] * 10 + [9.5] * 10 + [0.0, 10.0])
    hist = curvature_histogram(c, bins=10)
    assert threshold_otsu(hist) == pytest.approx(0.5)


def test_otsu_type_error():
    with pytest.raises(TypeError, match=r"`histogram` must be a CurvatureHistogram; got ndarray"):
        threshold_otsu(np.zeros(10))


# -------------------------------------------------------------- noise floor


def _median(x):
    s = np.sort(x)
    m = len(s)
    return s[m // 2] if m % 2 else 0.5 * (s[m // 2 - 1] + s[m // 2])


@pytest.mark.parametrize("seed, n", [(0, 101), (1, 1000), (2, 2)])
@pytest.mark.parametrize("n_mad", [NOISE_FLOOR_MADS, 1.0, 10.0])
def test_noise_floor_by_hand(seed, n, n_mad):
    c = np.random.default_rng(seed).exponential(0.003, n)
    c_nan = np.concatenate([c, [np.nan]])
    med = _median(c)
    mad = _median(np.abs(c - med))
    expected = med + n_mad * 1.4826 * mad
    assert threshold_noise_floor(c_nan, n_mad=n_mad) == pytest.approx(expected, rel=1e-13)


def test_noise_floor_small_example():
    # median of [1, 2, 3, 4, 100] is 3, |c - 3| = [2, 1, 0, 1, 97], MAD = 1
    assert threshold_noise_floor([1.0, 2, 3, 4, 100], n_mad=2.0) == pytest.approx(3 + 2 * 1.4826)
    assert threshold_noise_floor([1.0, 2, 3, 4, 100]) == pytest.approx(3 + 3 * 1.4826)


def test_noise_floor_ignores_a_minority_of_outliers():
    rng = np.random.default_rng(3)
    c = np.abs(rng.normal(0, 1e-3, 1000))
    with_dent = np.concatenate([c, rng.uniform(0.05, 0.3, 100)])
    floor = threshold_noise_floor(with_dent)
    assert floor < 0.01
    assert (with_dent > floor).sum() < 200


# ------------------------------------------------------------------- errors


def test_errors():
    for func in (curvature_histogram, threshold_noise_floor):
        with pytest.raises(ValueError, match=r"`curvature` has no finite values"):
            func(np.full(5, np.nan))
        with pytest.raises(ValueError, match=r"`curvature` has no finite values"):
            func([])
    with pytest.raises(ValueError, match=r"`bins` must be an integer >= 2; got 1"):
        curvature_histogram([0.1, 0.2], bins=1)
    with pytest.raises(TypeError, match=r"`bins` must be an integer >= 2"):
        curvature_histogram([0.1, 0.2], bins=2.5)
    with pytest.raises(ValueError, match=r"`upper` must be a finite number > 0; got -1.0"):
        curvature_histogram([0.1, 0.2], upper=-1.0)
    with pytest.raises(ValueError, match=r"`n_mad` must be a finite number > 0; got 0.0"):
        threshold_noise_floor([0.1, 0.2], n_mad=0.0)


def test_otsu_of_values_equal_but_for_round_off_is_their_smallest():
    # 256 bins cannot split a range of one ulp: numpy (and so skimage) refuse the histogram;
    # the values are one level, and the threshold puts every one of them at or above it
    values = np.array(
        [1e-3, np.nextafter(1e-3, 1.0), 1e-3, np.nextafter(np.nextafter(1e-3, 1.0), 1.0)]
    )
    with pytest.raises(ValueError, match="Too many bins"):
        np.histogram(values, bins=256)
    t = otsu_threshold_values(values)
    assert t == values.min()
    assert np.all(values >= t)


def test_thresholds_read_by_key_as_the_old_dict_warns_and_agrees():
    rng = np.random.default_rng(3)
    t = hysteresis_thresholds(np.abs(rng.normal(0.0, 0.01, 2000)))
    with pytest.warns(CurvskelDeprecationWarning, match=r"thresholds\.seed"):
        seed = t["seed"]
    assert seed == t.seed and seed == t.to_dict()["seed"]
    with pytest.warns(CurvskelDeprecationWarning):
        assert t["sigma"] == t.sigma
    with pytest.raises(KeyError):
        t["no such key"]
