"""The checks of :func:`~curvskel.core.pipeline.analyze`'s options (moved out of pipeline.py)."""

from __future__ import annotations

import warnings

from .._validation import (
    MAX_BINS,
    MAX_LEVELS,
    MAX_PATHS,
    check_fraction,
    check_positive,
    check_positive_int,
    count_duplicates,
)
from ..errors import CurvskelWarning


def _check_options(bins, n_levels, n_paths, min_points, footprint_fraction, octaves, min_depth,
                   seed_threshold, boundary_threshold):
    bins = check_positive_int(bins, "bins", minimum=2, maximum=MAX_BINS)
    n_levels = check_positive_int(n_levels, "n_levels", minimum=2, maximum=MAX_LEVELS)
    n_paths = check_positive_int(n_paths, "n_paths", minimum=1, maximum=MAX_PATHS)
    min_points = check_positive_int(min_points, "min_points", minimum=1)
    footprint_fraction = check_fraction(footprint_fraction, "footprint_fraction")
    octaves = check_positive_int(octaves, "octaves", minimum=0, allow_none=True)
    min_depth = check_positive(min_depth, "min_depth", allow_none=True)
    for name, v in (("seed_threshold", seed_threshold), ("boundary_threshold", boundary_threshold)):
        if v is not None:
            check_positive(v, name)
    return bins, n_levels, n_paths, min_points, footprint_fraction, octaves, min_depth


def _check_paper_options(boundary_threshold, octaves) -> int:
    """The paper mode's single scale; an error for what it has no use for."""
    if boundary_threshold is not None:
        raise ValueError("`boundary_threshold` has no meaning with method='paper': its regions are bounded "
                         "by the seed level itself (Otsu's, or `seed_threshold`); leave it out")
    if octaves:
        raise ValueError(f"`octaves` = {octaves}: method='paper' runs the paper's single curvature scale; "
                         "leave `octaves` out or give 0")
    return 0


def _check_duplicates(vpts) -> int:
    """The number of duplicate valid points (a warning if any; an error if all coincide)."""
    n_dup = count_duplicates(vpts)
    if n_dup:
        warnings.warn(f"the cloud has {n_dup} duplicate point(s); they add no information and "
                      "can make small neighbourhoods degenerate", CurvskelWarning, stacklevel=3)
    if n_dup == len(vpts) - 1:  # every point repeats the first
        raise ValueError("all valid points coincide; there is no surface to analyse")
    return n_dup
