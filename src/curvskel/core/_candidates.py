"""The candidates of :func:`~curvskel.core.regions.find_regions` beside their growth: each
curvature candidate's significance against its scale's noise, and the patches of a
displacement from a reference that stand out of its noise before the surface bends."""

from __future__ import annotations

import numpy as np

from .._kernels.graph import mask_components
from .._kernels.stats import MAD_TO_SIGMA, median
from .footprint import DISPLACEMENT_SEED_SIGMAS
from .threshold import _median_mad


def _candidates(curvature, labels, n_curvature, radius, median_c=None, sigma=None):
    """``(significance, members, radius, the members' curvature)`` of each candidate of one scale
    (their values, not the scale's per-point array: the queue of every scale's candidates
    holds no full-size array).

    Labels from ``n_curvature`` on are the displacement's candidates (NaN
    significance). The median and robust deviation of the scale's curvature
    are computed here when not given.
    """
    if median_c is None:
        finite = curvature[np.isfinite(curvature)]
        median_c, mad = _median_mad(finite) if finite.size else (0.0, 0.0)
        sigma = MAD_TO_SIGMA * mad
    out = []
    if labels.size == 0 or labels.max() < 0:
        return out
    inside = np.flatnonzero(labels >= 0)
    order = inside[np.argsort(labels[inside], kind="stable")]
    bounds_ = np.searchsorted(labels[order], np.arange(int(labels.max()) + 2))
    for label in range(int(labels.max()) + 1):
        members = order[bounds_[label] : bounds_[label + 1]]
        at = curvature[members]
        if label >= n_curvature:
            out.append((float("nan"), members, radius, at))
            continue
        peak = np.nanmax(at) if members.size else -np.inf
        z = (peak - median_c) / sigma if sigma > 0 else float("inf")
        out.append((float(z), members, radius, at))
    return out


def _displacement_candidates(candidates, hs, ok, graph, min_points, noise=None):
    """Add, after the curvature candidates, the connected patches where the smoothed
    displacement from a reference stands ``DISPLACEMENT_SEED_SIGMAS`` deviations of its noise
    out of its median and that no curvature candidate touches.

    A shallow press moves the surface long before it bends it measurably: with
    a reference scan, the displacement sees it first. The noise is ``noise``, per point the
    smoothed displacement's as a fixed camera measures it (on the difference, locally, from
    neighbouring pixels, with the correlated part its undeformed frames showed:
    :mod:`curvskel.core.change`); else the robust spread of ``hs`` itself. That spread holds
    the noise's correlated part, which smoothing keeps and one frame pair cannot tell from a
    displacement, but a press that moves most of the view (a half-space falls off as 1/r)
    widens it past the noise and hides the press it comes from. The median stays the zero: a
    depth camera's frames drift by a common offset.
    """
    v = hs[ok]
    med = median(v)
    if noise is not None and bool(np.all(noise[ok] > 0)):
        sigma = noise
    else:
        sigma = MAD_TO_SIGMA * median(np.abs(v - med))
        if sigma <= 0:
            return candidates
    out = candidates.copy()
    next_label = int(candidates.max()) + 1 if candidates.size else 0
    pieces = np.empty(len(hs), dtype=np.int32)
    for sign in (-1, 1):
        mask = ok & (sign * (hs - med) >= DISPLACEMENT_SEED_SIGMAS * sigma)
        idx = np.flatnonzero(mask)
        if idx.size < min_points:
            continue
        mask_components(graph.indptr, graph.indices, graph.data, mask, pieces)
        comp = pieces[idx]
        for k in np.flatnonzero(np.bincount(comp) >= min_points):
            members = idx[comp == k]
            if (out[members] >= 0).any():
                continue  # a curvature candidate holds it already
            out[members] = next_label
            next_label += 1
    return out
