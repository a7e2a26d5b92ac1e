"""A sequence report's series: boundary points, depth and area per frame and the onset, peak
and release, given (a :class:`~curvskel.sequence.SequenceAnalysis` or a mapping) or computed
from the frames."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ._plot_data import ResultView

__all__ = ["sequence_series"]


def _events_from(views, boundary, depth):
    present = [bool(v.deformations) for v in views]
    onset = next((i for i, p in enumerate(present) if p), None)
    peak = int(np.argmax(depth)) if np.any(depth > 0) else None
    release = None
    if peak is not None:
        release = next((i for i in range(peak + 1, len(views)) if not present[i]), None)
    return onset, peak, release


def sequence_series(views: list[ResultView], series) -> dict:
    n = len(views)
    out: dict = {
        "frames": np.arange(n, dtype=float),
        "boundary_points": np.array(
            [float(sum(d.boundary_indices.size for d in v.deformations)) for v in views]
        ),
        "depth": np.array(
            [max((abs(d.depth) for d in v.deformations), default=0.0) for v in views]
        ),
        "area": np.array([float(sum(d.area for d in v.deformations)) for v in views]),
    }
    events = dict(
        zip(
            ("onset", "peak", "release"),
            _events_from(views, out["boundary_points"], out["depth"]),
            strict=True,
        )
    )
    if series is not None and callable(getattr(series, "series", None)):
        # a curvskel.sequence.SequenceAnalysis (or anything shaped like one)
        given = {
            "boundary_points": series.series("n_boundary"),
            "depth": series.series("max_depth"),
            "area": series.series("total_area"),
            "onset": series.onset,
            "peak": series.peak,
            "release": series.release,
            "contact": getattr(series, "contact", None),
        }
    elif isinstance(series, Mapping):
        unknown = set(series) - {
            "frames",
            "boundary_points",
            "depth",
            "area",
            "onset",
            "peak",
            "release",
            "contact",
        }
        if unknown:
            raise ValueError(
                f"`series` has unknown key(s) {sorted(unknown)}; use frames, boundary_points, "
                "depth, area, onset, peak, release, contact"
            )
        given = dict(series)
    elif series is None:
        given = {}
    else:
        raise TypeError(
            f"`series` must be a mapping or a SequenceAnalysis; got {type(series).__name__}"
        )
    for key in ("frames", "boundary_points", "depth", "area"):
        if key in given:
            arr = np.asarray(given[key], dtype=float).reshape(-1)
            if arr.size != n:
                raise ValueError(
                    f"`series[{key!r}]` must have one value per frame ({n}); got {arr.size}"
                )
            out[key] = arr
    for key in ("onset", "peak", "release"):
        out[key] = given[key] if key in given else events[key]
    # Sequence.json's contact block: the force-indentation curve
    out["contact"] = given.get("contact")
    return out
