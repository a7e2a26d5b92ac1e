"""Level curves: points grouped into bands of similar curvature (Eq. 6, Fig. 1-2)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._validation import MAX_LEVELS, check_positive, check_positive_int
from .defaults import N_LEVELS

__all__ = ["curvature_levels", "level_edges"]


def level_edges(curvature, boundary_threshold: float, n_levels: int) -> NDArray[np.float64]:
    """Lower edges of levels 1 .. ``n_levels - 1``, geometrically spaced.

    Level 0 is the flat surface (curvature below ``boundary_threshold``); the others
    split ``[boundary_threshold, max]`` into bands of equal width in log-curvature,
    because curvature spans orders of magnitude between a dent's rim and its
    bottom.

    Parameters
    ----------
    curvature : (N,) array_like of float
        Per-point curvature (NaN ignored).
    boundary_threshold : float
        The boundary threshold (a curvature value): curvature below it is the flat level 0.
    n_levels : int
        Levels, the flat one included.

    Returns
    -------
    (n_levels - 1,) ndarray of float
        ``edges[0] == boundary_threshold``.
    """
    n_levels = check_positive_int(n_levels, "n_levels", minimum=2, maximum=MAX_LEVELS)
    boundary_threshold = check_positive(boundary_threshold, "boundary_threshold")
    c = np.asarray(curvature, dtype=np.float64)
    top = np.nanmax(c) if np.isfinite(c).any() else boundary_threshold
    top = max(float(top), boundary_threshold * (1 + 1e-9))
    return np.geomspace(boundary_threshold, top, n_levels)[:-1]


def curvature_levels(
    curvature, boundary_threshold: float, *, n_levels: int = N_LEVELS
) -> NDArray[np.int32]:
    """The level (0 = flat, ``n_levels - 1`` = most curved) of each point.

    Parameters
    ----------
    curvature : (N,) array_like of float
        Per-point curvature; NaN gets level -1.
    boundary_threshold : float
        The boundary threshold (a curvature value): below it a point is flat (level 0).
    n_levels : int, optional
        Number of levels, the flat one included.

    Returns
    -------
    (N,) ndarray of int32
        -1 for undefined curvature.

    Notes
    -----
    The level curves of Eq. (6) of the paper are the sets
    :math:`\\{p : \\Phi(p) = l\\}`; on a sampled surface they become bands
    :math:`l \\le c < l'`. Every defined point gets exactly one level.

    Examples
    --------
    >>> curvature_levels([0.0, 0.001, 0.01, 0.1, np.nan], 0.001, n_levels=3)
    array([ 0,  1,  2,  2, -1], dtype=int32)
    """
    c = np.asarray(curvature, dtype=np.float64).reshape(-1)
    edges = level_edges(c, boundary_threshold, n_levels)
    levels = np.searchsorted(edges, c, side="right").astype(np.int32)
    levels[~np.isfinite(c)] = -1
    return levels
