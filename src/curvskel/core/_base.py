"""A curved surface's own shape as its base: a can, a pipe, a ball (private; the analysis).

Heights over the base plane find a broad or shallow deformation on a flat surface (the pooled
height candidates of :func:`~curvskel.core.regions.find_regions`). On a surface that is not
flat at all -- a can's side, a pipe, a ball -- the plane misses the surface itself by
centimetres, and a 7 mm dent drowns in that misfit: its heights are the can's bulge.

Cylinders, cones, spheres, ellipsoids and saddles are quadrics, and so is a plane. Where the
plane misses the surface by more than ``CURVED_BASE_SIGMAS`` of its sensor noise, no plane
holds ``PLANE_SHARE`` of it within that (a flat sheet with a wide dent has its flat part),
and a quadric fitted robustly fits it within that and within a ``CURVED_BASE_SIGMAS``-th of
the plane's misfit (a rough or warped flat surface, a road, misses both alike), the quadric
is the base: heights over it (the signed
distance, positive on the sensor's side) are what stands out of the surface's own shape, and
the deformations are measured from it as from a reference. Taubin's fit (G. Taubin, *Estimation
of planar curves, surfaces and nonplanar space curves defined by implicit equations*, IEEE PAMI
13, 1991), which normalises the algebraic distance by its gradient, reweighted with Tukey's
biweight at 4 robust deviations so that the deformation itself does not pull the fit.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import MAD_TO_SIGMA, median

__all__ = ["CURVED_BASE_SIGMAS", "curved_heights"]

#: The base is curved where the base plane's robust misfit exceeds this many sensor-noise
#: deviations and a quadric's does not: a flat surface's misfit is its noise, plus a deformation
#: on a small share of it, which a robust spread does not see.
CURVED_BASE_SIGMAS = 3.0
#: A surface is flat with a deformation on it, not curved, where a plane fitted robustly (at
#: the noise's scale) holds at least this share of its points within ``CURVED_BASE_SIGMAS``:
#: a dent a third of a sheet wide still leaves most of the sheet on its plane, a can's side a
#: strip.
PLANE_SHARE = 0.5
#: Points the quadric is fitted on (a seeded sample of the surface's).
_FIT_SAMPLE = 20_000
_REWEIGHTS = 4
_TUKEY = 4.0


def _spread(v) -> float:
    return float(MAD_TO_SIGMA * median(np.abs(v - median(v))))


def _terms(q):
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    o, one = np.zeros(len(q)), np.ones(len(q))
    design = np.column_stack([x * x, y * y, z * z, x * y, x * z, y * z, x, y, z, one])
    dx = np.column_stack([2 * x, o, o, y, z, o, one, o, o, o])
    dy = np.column_stack([o, 2 * y, o, x, o, z, o, one, o, o])
    dz = np.column_stack([o, o, 2 * z, o, x, y, o, o, one, o])
    return design, (dx, dy, dz)


def _distance(q, a):
    """The quadric's first-order signed distance (algebraic value over its gradient's norm) and
    the unit gradient, at the normalised points ``q``."""
    design, (dx, dy, dz) = _terms(q)
    g = np.column_stack([dx @ a, dy @ a, dz @ a])
    norm = np.linalg.norm(g, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (design @ a) / norm, g / norm[:, None]


def _tukey(r, scale):
    u = np.nan_to_num(r / scale, nan=np.inf)
    return np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)


def _plane_share(p, height, noise) -> float:
    """The share of the points within ``CURVED_BASE_SIGMAS`` noise deviations of a plane fitted
    with Tukey's weights at ``_TUKEY`` deviations, from the base plane's median height: the
    plane of the flat part, whatever share a deformation takes of the rest."""
    r = height - median(height)
    for _ in range(_REWEIGHTS + 1):
        w = _tukey(r, _TUKEY * noise)
        if np.count_nonzero(w) < 3:
            return 0.0
        c = (w[:, None] * p).sum(axis=0) / w.sum()
        d = p - c
        n = np.linalg.eigh((w[:, None] * d).T @ d)[1][:, 0]
        r = d @ n
    return float(np.mean(np.abs(r) <= CURVED_BASE_SIGMAS * noise))


def _taubin(q, w):
    import scipy.linalg

    design, grads = _terms(q)
    m = (design * w[:, None]).T @ design
    n = sum((g * w[:, None]).T @ g for g in grads)
    vals, vecs = scipy.linalg.eig(m, n + 1e-12 * np.trace(n) * np.eye(10))
    vals, vecs = np.real(vals), np.real(vecs)
    ok = np.isfinite(vals) & (vals > -1e-9 * max(1.0, float(np.nanmax(np.abs(vals)))))
    if not ok.any():
        return None
    a = vecs[:, np.flatnonzero(ok)[np.argmin(vals[ok])]]
    return a / np.linalg.norm(a)


def curved_heights(points, valid, height, noise: float, up, rng=0) -> NDArray[np.float64] | None:
    """Per point the height over the surface's own quadric (NaN where invalid), where the base
    plane's ``height`` misses the surface by more than ``CURVED_BASE_SIGMAS`` sensor deviations
    ``noise`` and the quadric does not; None where the plane is the base (or no quadric fits).
    ``up``: the plane's normal, the side heights are positive on."""
    ok = np.asarray(valid, dtype=bool) & np.isfinite(height)
    if noise <= 0 or np.count_nonzero(ok) < 50:
        return None
    limit = CURVED_BASE_SIGMAS * noise
    flat_misfit = _spread(height[ok])
    if flat_misfit <= limit:
        return None
    p = np.asarray(points, dtype=np.float64)[ok]
    if _plane_share(p, height[ok], noise) >= PLANE_SHARE:
        return None
    centre = p.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((p - centre) ** 2, axis=1))))
    if scale <= 0:
        return None
    q = (p - centre) / scale
    idx = np.random.default_rng(rng).permutation(len(q))[:_FIT_SAMPLE]
    fit, w = q[idx], np.ones(len(idx))
    a = None
    for _ in range(_REWEIGHTS):
        a = _taubin(fit, w)
        if a is None:
            return None
        r, _ = _distance(fit, a)
        s = _spread(r[np.isfinite(r)]) if np.isfinite(r).any() else 0.0
        if s <= 0:
            break
        w = _tukey(r, _TUKEY * s)
    r, g = _distance(q, a)
    if not np.isfinite(r).all():
        return None
    # the side of the plane's normal: the sign the gradient takes towards it, over the surface
    side = np.sign(median(g @ np.asarray(up, dtype=np.float64)))
    r = side * scale * r
    # the quadric fits to the noise, and it is the surface's shape that the plane missed: a
    # rough or warped flat surface (a road) misses both by much the same
    misfit = _spread(r)
    if side == 0 or misfit > limit or CURVED_BASE_SIGMAS * misfit > flat_misfit:
        return None
    out = np.full(len(ok), np.nan)
    out[ok] = r
    return out
