"""The options of :func:`~curvskel.core.pipeline.analyze` as one record, and their checks."""

from __future__ import annotations

import dataclasses
import warnings
from typing import TYPE_CHECKING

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

if TYPE_CHECKING:
    from .scale import ScaleChoice


@dataclasses.dataclass(frozen=True)
class _Options:
    """The options of one :func:`~curvskel.core.pipeline.analyze` call that every part of it is
    analysed with: the call again on a survey plan's cell grids, each crop of the change gate,
    each surface of a scene. The cloud, how it is read, the reference, the plan and the gate
    are the call's own and not here. Each field is the ``analyze`` parameter of its name."""

    k: int | None
    radius: float | None
    window: int | str | None
    seed_threshold: float | None
    boundary_threshold: float | None
    bins: int
    n_levels: int
    n_paths: int
    min_points: int
    min_depth: float | None
    footprint_fraction: float
    leaf: float | None
    scale: ScaleChoice | None
    octaves: int | None
    rng: int
    method: str
    surface: object
    up: object
    viewpoint: object


def _check_options(o: _Options) -> _Options:
    """``o`` with its counts and fractions checked (an error naming the first bad one)."""
    bins = check_positive_int(o.bins, "bins", minimum=2, maximum=MAX_BINS)
    n_levels = check_positive_int(o.n_levels, "n_levels", minimum=2, maximum=MAX_LEVELS)
    n_paths = check_positive_int(o.n_paths, "n_paths", minimum=1, maximum=MAX_PATHS)
    min_points = check_positive_int(o.min_points, "min_points", minimum=1)
    footprint_fraction = check_fraction(o.footprint_fraction, "footprint_fraction")
    octaves = check_positive_int(o.octaves, "octaves", minimum=0, allow_none=True)
    min_depth = check_positive(o.min_depth, "min_depth", allow_none=True)
    for name, v in (
        ("seed_threshold", o.seed_threshold),
        ("boundary_threshold", o.boundary_threshold),
    ):
        if v is not None:
            check_positive(v, name)
    return dataclasses.replace(
        o,
        bins=bins,
        n_levels=n_levels,
        n_paths=n_paths,
        min_points=min_points,
        footprint_fraction=footprint_fraction,
        octaves=octaves,
        min_depth=min_depth,
    )


def _check_paper_options(boundary_threshold, octaves) -> int:
    """The paper mode's single scale; an error for what it has no use for."""
    if boundary_threshold is not None:
        raise ValueError(
            "`boundary_threshold` has no meaning with method='paper': its regions are bounded "
            "by the seed level itself (Otsu's, or `seed_threshold`); leave it out"
        )
    if octaves:
        raise ValueError(
            f"`octaves` = {octaves}: method='paper' runs the paper's single curvature scale; "
            "leave `octaves` out or give 0"
        )
    return 0


def _check_duplicates(vpts) -> int:
    """The number of duplicate valid points (a warning if any; an error if all coincide)."""
    n_dup = count_duplicates(vpts)
    if n_dup:
        warnings.warn(
            f"the cloud has {n_dup} duplicate point(s); they add no information and "
            "can make small neighbourhoods degenerate",
            CurvskelWarning,
            stacklevel=3,
        )
    if n_dup == len(vpts) - 1:  # every point repeats the first
        raise ValueError("all valid points coincide; there is no surface to analyse")
    return n_dup


def options_key(value) -> object:
    """A hashable key of ``value`` (an options record, a field of one) that tells two values
    apart when their results would differ: arrays by their dtype, shape and a digest of their
    bytes (``repr`` truncates a large array, so two masks could share one), dataclasses,
    sequences and mappings item by item, anything else by its ``repr``. For the caches of a
    reference that several calls share (:mod:`curvskel.core._gate`, ``PixelReference.segment``)."""
    import hashlib

    import numpy as np

    if isinstance(value, np.ndarray):
        data = np.ascontiguousarray(value)
        digest = hashlib.blake2b(data.tobytes(), digest_size=16).hexdigest()
        return ("array", data.dtype.str, data.shape, digest)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return (type(value).__name__,) + tuple(
            (f.name, options_key(getattr(value, f.name))) for f in dataclasses.fields(value)
        )
    if isinstance(value, (list, tuple)):
        return (type(value).__name__,) + tuple(options_key(v) for v in value)
    if isinstance(value, dict):
        return ("dict",) + tuple(sorted((repr(k), options_key(v)) for k, v in value.items()))
    return repr(value)
