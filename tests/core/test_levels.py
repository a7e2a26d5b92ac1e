"""Tests of curvskel.core.levels: one level per defined point, geometric bands, monotone in curvature."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from curvskel.core.levels import curvature_levels, level_edges
from strategies import seeds


def _reference_levels(c, boundary, n_levels):
    """Level by the log formula: bands of equal width in log c on [boundary, max c].

    For boundary <= c < top the band is 1 + floor((n - 1) log(c / b) / log(top / b)),
    the top value itself is in the last band, below the boundary is level 0.
    """
    c = np.asarray(c, float)
    top = max(np.nanmax(c), boundary * (1 + 1e-9))
    out = np.full(c.shape, -1, dtype=np.int64)
    fin = np.isfinite(c)
    out[fin & (c < boundary)] = 0
    up = fin & (c >= boundary)
    with np.errstate(divide="ignore"):
        band = 1 + np.floor((n_levels - 1) * np.log(c[up] / boundary) / np.log(top / boundary))
    out[up] = np.minimum(band, n_levels - 1)
    return out


def _curvatures(seed, n):
    rng = np.random.default_rng(seed)
    c = 10.0 ** rng.uniform(-6, -0.5, n)  # curvature spans orders of magnitude
    c[rng.random(n) < 0.1] = np.nan
    return c


def test_docstring_example():
    got = curvature_levels([0.0, 0.001, 0.01, 0.1, np.nan], 0.001, n_levels=3)
    # edges geomspace(1e-3, 0.1, 3)[:-1] = [1e-3, 1e-2]: 0 -> 0, 1e-3 -> 1, 1e-2 and 0.1 -> 2
    np.testing.assert_array_equal(got, [0, 1, 2, 2, -1])
    assert got.dtype == np.int32


@pytest.mark.parametrize("n_levels", [2, 3, 8, 20])
def test_matches_log_band_formula(n_levels):
    c = _curvatures(0, 500)
    boundary = 1e-4
    np.testing.assert_array_equal(
        curvature_levels(c, boundary, n_levels=n_levels), _reference_levels(c, boundary, n_levels)
    )


def test_level_edges_are_geometric():
    edges = level_edges([1e-4, 1e-2, np.nan], 1e-4, 3)
    # 3 levels: edges at 1e-4 and sqrt(1e-4 * 1e-2) = 1e-3
    np.testing.assert_allclose(edges, [1e-4, 1e-3], rtol=1e-12)


def test_boundary_above_every_value_gives_level_zero():
    c = np.array([1e-5, 2e-5, np.nan])
    np.testing.assert_array_equal(curvature_levels(c, 1e-3), [0, 0, -1])


def test_all_nan():
    np.testing.assert_array_equal(curvature_levels(np.full(4, np.nan), 1e-3), [-1] * 4)


@given(seed=seeds, n=st.integers(1, 300), n_levels=st.integers(2, 12), log_b=st.floats(-6.0, -0.5))
@settings(max_examples=50)
def test_property_levels(seed, n, n_levels, log_b):
    c = _curvatures(seed, n)
    boundary = 10.0**log_b
    levels = curvature_levels(c, boundary, n_levels=n_levels)
    fin = np.isfinite(c)
    assert levels.shape == (n,)
    # NaN -> -1, every finite point exactly one level in [0, n_levels - 1]
    np.testing.assert_array_equal(levels[~fin], -1)
    assert np.all((levels[fin] >= 0) & (levels[fin] <= n_levels - 1))
    # level 0 iff below the boundary
    np.testing.assert_array_equal(levels[fin] == 0, c[fin] < boundary)
    # monotone: sorting by curvature sorts the levels
    order = np.argsort(c[fin], kind="stable")
    assert np.all(np.diff(levels[fin][order]) >= 0)
    # the most curved point is in the top level when it is above the boundary
    if fin.any() and np.nanmax(c) >= boundary:
        assert levels[np.nanargmax(c)] == n_levels - 1
    np.testing.assert_array_equal(levels, _reference_levels(c, boundary, n_levels))


def test_errors():
    with pytest.raises(ValueError, match=r"`n_levels` must be an integer >= 2; got 1"):
        curvature_levels([0.1], 0.01, n_levels=1)
    with pytest.raises(
        ValueError, match=r"`boundary_threshold` must be a finite number > 0; got 0.0"
    ):
        curvature_levels([0.1], 0.0)
    with pytest.raises(
        ValueError, match=r"`boundary_threshold` must be a finite number > 0; got nan"
    ):
        curvature_levels([0.1], np.nan)
    with pytest.raises(TypeError, match=r"`n_levels` must be an integer"):
        curvature_levels([0.1], 0.01, n_levels=2.5)
