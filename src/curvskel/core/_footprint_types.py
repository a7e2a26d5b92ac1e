"""What a footprint stage is given and what it returns: the seam of :mod:`curvskel.core.footprint`.

:func:`~curvskel.core.regions.find_regions` measures every candidate on one
:class:`Surface` and calls its footprint stage (by default
:func:`~curvskel.core.footprint.measure_footprint`) once per candidate; the
stage returns a :class:`Footprint`, or the :class:`Rejection` saying why the
candidate is none. A stage of one's own takes and returns these (all three are
public in :mod:`curvskel.core.footprint`).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._kernels.graph import Smoother
from .defaults import FOOTPRINT_FRACTION
from .reference import Plane

__all__ = ["Rejection", "Surface", "Footprint"]


class Rejection(Enum):
    """Why a candidate is no deformation: the keys of :attr:`RegionSearch.rejected
    <curvskel.core.regions.RegionSearch>` (``Rejection.TOO_SHALLOW.value == "too_shallow"``).

    A footprint stage (:func:`measure_footprint`) returns the first five;
    :func:`~curvskel.core.regions.find_regions` counts the others.
    """

    #: The reference ring around the candidate has too few points, or no plane fits it.
    NO_RIM = "no_rim"
    #: The depth is not finite, or within float64 round-off of zero.
    DEGENERATE = "degenerate"
    #: The ring's heights spread by more than ``RIM_SPREAD_DEPTH`` of the depth:
    #: it straddles two surfaces.
    RIM_NOT_ONE_SURFACE = "rim_not_one_surface"
    #: Shallower than ``min_depth`` (or ``DEPTH_SIGMAS`` of the ring's noise).
    TOO_SHALLOW = "too_shallow"
    #: The ring leaves more than ``RING_GAP_DEG`` of the turn about the deepest point unseen.
    NOT_SURROUNDED = "not_surrounded"
    #: Fewer points than ``min_points``.
    TOO_SMALL = "too_small"
    #: The same deformation as one accepted before (another scale, or its rim).
    MERGED = "merged"
    #: One more deformation from a footprint split into lobes (counted, not lost).
    SPLIT = "split"


@dataclass(frozen=True, eq=False)
class Surface:
    """What every candidate's footprint is measured on (one per :func:`find_regions` call).

    Attributes
    ----------
    points : (N, 3) ndarray of float64
    valid : (N,) ndarray of bool
    graph : (N, N) scipy.sparse.csr_matrix
        Euclidean-weighted adjacency.
    smoother : Smoother
        Ring means over ``graph`` (``SMOOTHING_PASSES`` passes).
    up : (3,) array_like of float or None
        Towards the sensor; sets the sign of heights (default +z).
    fraction : float
        The footprint is where the displacement exceeds this fraction of the depth.
    min_depth : float or None
        Smallest |depth| kept (default: from the reference ring's noise).
    displacement : (N,) ndarray of float64 or None
        Signed displacement from a known undeformed surface (0 at invalid
        points), measured on instead of on each candidate's own reference.
    smoothed : (N,) ndarray of float64 or None
        ``smoother(displacement)``, computed once for every candidate.
    sensor_noise : float
        Standard deviation of the sensor noise (0: unknown).
    edge : float or None
        Median edge length of ``graph`` (None for a graph without edges).
    displacement_noise : RefNoise or None
        A fixed camera's measured noise of ``displacement`` (:mod:`curvskel.core._refnoise`).
    others : (B, 3) ndarray of float64 or None
        The points of the scene's other surfaces (:mod:`curvskel.core._surround`).
    """

    points: NDArray[np.float64]
    valid: NDArray[np.bool_]
    graph: sp.csr_matrix
    smoother: Smoother
    up: object = None
    fraction: float = FOOTPRINT_FRACTION
    min_depth: float | None = None
    displacement: NDArray[np.float64] | None = None
    smoothed: NDArray[np.float64] | None = None
    sensor_noise: float = 0.0
    edge: float | None = None
    displacement_noise: tuple | None = None
    others: NDArray[np.float64] | None = None


@dataclass(frozen=True, eq=False)
class Footprint:
    """One candidate's measured footprint (:func:`measure_footprint`).

    Full-size arrays are NaN off the points the measurement reached (kept as those
    points' values, :class:`~curvskel.core._local.LocalValues`, unless a displacement
    was given: it is defined everywhere).

    Attributes
    ----------
    indices : (M,) ndarray of int64
        The footprint's points, sorted.
    plane : Plane
        The reference the heights are measured from (with its quadric where curved).
    sign : int
        -1 for a dent, +1 for a bulge.
    depth : float
        Signed depth (negative for a dent).
    noise : float
        Robust deviation of the heights on the reference ring.
    displacement : (N,) ndarray of float64
        Smoothed height (every pass), times ``sign``: positive on the
        deformation's side.
    height : (N,) ndarray of float64
        Raw height over the reference.
    prominence : float
        The lobes' noise floor (:func:`curvskel.core.lobes.split_lobes`).
    rim : (R,) ndarray of int64
        The reference ring's points.
    edge_displacement : (N,) ndarray of float64
        Smoothed height, times ``sign``, the footprint edge was tested on
        (after the fewest passes that keep its noise a third of the threshold).
    edge_floor : float
        The edge test's noise floor: the threshold is
        ``max(fraction * |depth|, edge_floor)``.
    """

    indices: NDArray[np.int64]
    plane: Plane
    sign: int
    depth: float
    noise: float
    displacement: NDArray[np.float64]
    height: NDArray[np.float64]
    prominence: float
    rim: NDArray[np.int64]
    edge_displacement: NDArray[np.float64]
    edge_floor: float
