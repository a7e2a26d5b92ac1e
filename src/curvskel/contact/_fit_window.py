"""The points around one dent that are its pressed surface: in-plane coordinates and the displacement
into the surface, without another body's (the tool in view) or another deformation's."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.stats import norm

__all__ = ["window_points", "pressed_surface"]


def window_points(analysis, deformation):
    """In-plane coordinates, displacement into the surface and the points' indices around one dent."""
    cloud = analysis.cloud
    pts = cloud.points
    region = deformation.region
    plane = region.plane
    idx = region.indices
    ok = cloud.valid.copy() if cloud.valid is not None else np.ones(len(pts), dtype=bool)
    if analysis.surface is not None:
        ok &= analysis.surface == deformation.surface
    ok &= pressed_surface(analysis, deformation)
    other_body = np.flatnonzero(~ok & (cloud.valid if cloud.valid is not None else True))
    # the other deformations are not this one's fall-off
    ok &= (analysis.region == -1) | (analysis.region == deformation.id)
    cand = np.flatnonzero(ok)
    if analysis.displacement is not None:
        w_all = region.sign * analysis.displacement[cand]
    else:
        w_all = region.sign * plane.height(pts[cand])
    uv = plane.project(pts[cand])
    idx = idx[ok[idx]]  # the tool's pixels in the region are not the dent
    ruv = plane.project(pts[idx])
    rw = w_all[np.searchsorted(cand, idx)]
    return cand, uv, w_all, ruv, rw, plane.project(pts[other_body])


def pressed_surface(analysis, deformation) -> NDArray[np.bool_]:
    """Per point: False where the point cannot be the pressed surface.

    Under a non-negative pressure the surface of a half-space moves only into itself
    (:math:`w = \\int K p \\ge 0`: it never rises toward the indenter). A point standing out of
    the surface's plane on the indenter's side by more than the noise allows is another body:
    the tool in view. The bound is :math:`z\\sigma` with :math:`\\sigma` the noise measured
    around the dent and :math:`z` the one-sided normal quantile that the noise of N points passes
    once in N (no point of a noisy flat surface is dropped, on average, by chance).
    """
    region = deformation.region
    n = len(analysis.cloud.points)
    keep = np.ones(n, dtype=bool)
    noise = float(region.noise)
    if not (np.isfinite(noise) and noise > 0) or n < 2:
        return keep
    bound = -float(norm.isf(1.0 / n)) * noise
    out = region.sign * region.plane.height(analysis.cloud.points)
    with np.errstate(invalid="ignore"):
        keep &= ~(out < bound)
    return keep
