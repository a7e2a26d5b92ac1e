"""Exact fixed-radius neighbourhoods on organized (pinhole depth-camera) clouds.

A kd-tree ignores that a depth frame is already sorted by pixel. For a
pinhole camera, every point within distance ``r`` of a point ``p`` projects
into a pixel rectangle around ``p`` whose size follows from the focal length
and the depths; scanning that rectangle finds exactly the kd-tree's
neighbours, several times faster.
"""

from __future__ import annotations

import numba
import numpy as np

from .cellgrid import _index_dtype, in_ball
from .eigen import NO_MOMENTS, add_centred, eig3_moments

__all__ = ["fit_pinhole", "RadiusPixels", "PINHOLE_TOLERANCE_PX"]

#: The cloud is a pinhole view when the fitted projection reproduces every
#: valid pixel's column and row to within this many pixels.
PINHOLE_TOLERANCE_PX = 0.05


def fit_pinhole(points, valid, shape):
    """Fit ``u = fx X / Z + cx`` and ``v = fy Y / Z + cy`` to an organized cloud.

    Returns ``(fx, fy, cx, cy)``, or None when the cloud is not a pinhole view
    (too few points, a point at or behind the camera, or a residual above
    ``PINHOLE_TOLERANCE_PX``).
    """
    h, w = shape
    ok = np.asarray(valid, dtype=bool).reshape(-1)
    if ok.sum() < 10:
        return None
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)[ok]
    z = pts[:, 2]
    if not (z > 0).all():
        return None
    pix = np.flatnonzero(ok)
    u, v = (pix % w).astype(float), (pix // w).astype(float)
    out = []
    for coord, a in ((u, pts[:, 0] / z), (v, pts[:, 1] / z)):
        design = np.column_stack([a, np.ones_like(a)])
        (f, c), *_ = np.linalg.lstsq(design, coord, rcond=None)
        if (
            not np.isfinite(f)
            or f <= 0
            or np.abs(design @ [f, c] - coord).max() > PINHOLE_TOLERANCE_PX
        ):
            return None
        out.append((f, c))
    (fx, cx), (fy, cy) = out
    return fx, fy, cx, cy


@numba.njit(cache=True, inline="always")
def _half_window(px, py, pz, r, fx, fy):  # pragma: no cover - compiled
    """Half-widths (columns, rows) of the pixel window holding every point within ``r`` of
    (px, py, pz), for depths above ``r``.

    A neighbour q = p + d, |d| <= r, has depth Z_q >= pz - r > 0, and its column
    u = fx X/Z + cx moves from p's by fx |dX pz - px dZ| / (Z_q pz), at most
    fx r sqrt(pz^2 + px^2) / ((pz - r) pz) (Cauchy-Schwarz on (dX, dZ)); rows
    likewise with fy and py. One pixel more covers the pinhole fit's residual
    (``PINHOLE_TOLERANCE_PX``) at both ends and the round-off.
    """
    scale = r / ((pz - r) * pz)
    hu = int(np.ceil(fx * scale * np.sqrt(pz * pz + px * px))) + 1
    hv = int(np.ceil(fy * scale * np.sqrt(pz * pz + py * py))) + 1
    return hu, hv


@numba.njit(cache=True)
def _scan_task(
    i, points, valid, h, w, r, fx, fy, indptr, out, counts
):  # pragma: no cover - compiled
    """One index ``i`` of :func:`_scan`'s parallel loop."""
    r2 = r * r
    fill = indptr.shape[0] > 0
    if not valid[i]:
        return
    row, col = i // w, i % w
    px, py, pz = points[i, 0], points[i, 1], points[i, 2]
    hu, hv = _half_window(px, py, pz, r, fx, fy)
    p = indptr[i] if fill else 0
    if fill:
        out[p] = i  # the point itself first, as in the other searches
        p += 1
    n = 1
    for rr in range(max(0, row - hv), min(h, row + hv + 1)):
        for cc in range(max(0, col - hu), min(w, col + hu + 1)):
            j = rr * w + cc
            if j != i and valid[j] and in_ball(points, j, px, py, pz, r2):
                if fill:
                    out[p] = j
                    p += 1
                n += 1
    counts[i] = n


@numba.njit(parallel=True, cache=True)
def _scan(points, valid, h, w, r, fx, fy, indptr, out, counts):  # pragma: no cover - compiled
    """Count (``indptr`` empty) or write each valid pixel's neighbours, itself first."""
    for i in numba.prange(h * w):  # the body compiled once: see compiling.py
        _scan_task(np.int64(i), points, valid, h, w, r, fx, fy, indptr, out, counts)


@numba.njit(cache=True)
def _moments_task(
    i, points, valid, h, w, r, fx, fy, coords, evals, normals, counts
):  # pragma: no cover - compiled
    """One index ``i`` of :func:`_moments`'s parallel loop."""
    r2 = r * r
    if not valid[i]:
        return
    a = np.empty((3, 3))
    v = np.empty((3, 3))
    row, col = i // w, i % w
    px, py, pz = points[i, 0], points[i, 1], points[i, 2]
    hu, hv = _half_window(px, py, pz, r, fx, fy)
    r0, r1 = max(0, row - hv), min(h, row + hv + 1)
    c0, c1 = max(0, col - hu), min(w, col + hu + 1)
    # the gathered kernel's sums start at 0.0 and take the point itself first
    mx, my, mz = 0.0 + coords[i, 0], 0.0 + coords[i, 1], 0.0 + coords[i, 2]
    m = 1
    for rr in range(r0, r1):
        for cc in range(c0, c1):
            j = rr * w + cc
            if j != i and valid[j] and in_ball(points, j, px, py, pz, r2):
                mx += coords[j, 0]
                my += coords[j, 1]
                mz += coords[j, 2]
                m += 1
    counts[i] = m
    if m < 3:
        for k in range(3):
            evals[i, k] = np.nan
            normals[i, k] = np.nan
        return
    mx /= m
    my /= m
    mz /= m
    s = add_centred(NO_MOMENTS, coords, i, mx, my, mz)  # the point itself first
    for rr in range(r0, r1):
        for cc in range(c0, c1):
            j = rr * w + cc
            if j != i and valid[j] and in_ball(points, j, px, py, pz, r2):
                s = add_centred(s, coords, j, mx, my, mz)
    eig3_moments(s[0], s[1], s[2], s[3], s[4], s[5], m, a, v, evals, normals, i)


@numba.njit(parallel=True, cache=True)
def _moments(
    points, valid, h, w, r, fx, fy, coords, evals, normals, counts
):  # pragma: no cover - compiled
    """PCA of every valid pixel's radius neighbourhood straight from its pixel window.

    Membership is decided on ``points`` exactly as :func:`_scan` does and the
    neighbours are visited in the order it writes them (the pixel itself,
    then the window row by row), twice, once per centred pass; the sums over
    ``coords`` are those of the gathered kernel (``eigen.pca_rows`` on the
    listed rows), bit for bit.
    """
    for i in numba.prange(h * w):  # the body compiled once: see compiling.py
        _moments_task(np.int64(i), points, valid, h, w, r, fx, fy, coords, evals, normals, counts)


class RadiusPixels:
    """The radius neighbourhoods of a pinhole frame, implied by the pixel windows that hold them.

    As :class:`curvskel._kernels.radius.RadiusCells`: :meth:`pca` sums each ball
    straight from its window, :meth:`lists` writes the CSR rows only when
    asked for. ``points`` (kept) decides membership.
    """

    def __init__(self, points, valid, shape, radius, camera):
        self._points = points
        self._valid = valid
        self.shape = shape
        self.radius = float(radius)
        self._f = camera[:2]  # the window bound needs the focal lengths only
        self.n = shape[0] * shape[1]

    @classmethod
    def build(cls, points, valid, shape, radius, camera):
        """None if the camera is too close (the window bound needs every point deeper than ``radius``)."""
        # copies: the rows are listed later, from the cloud as it is now
        pts = np.array(points, dtype=np.float64).reshape(-1, 3)
        ok = np.array(valid, dtype=np.bool_).reshape(-1)
        if not (pts[ok, 2] > radius).all():
            return None
        return cls(pts, ok, tuple(shape), radius, camera)

    def counts(self):
        """Row sizes (the pixel itself included; 0 for invalid pixels), without listing the rows."""
        h, w = self.shape
        counts = np.zeros(self.n, dtype=np.int64)
        _scan(
            self._points,
            self._valid,
            h,
            w,
            self.radius,
            *self._f,
            np.zeros(0, dtype=np.int64),
            np.zeros(1, dtype=_index_dtype(self.n)),
            counts,
        )
        return counts

    def lists(self):
        """CSR ``(indptr, indices)``, each row led by its own pixel."""
        h, w = self.shape
        counts = self.counts()
        indptr = np.concatenate([[0], np.cumsum(counts)])
        indices = np.empty(int(indptr[-1]), dtype=_index_dtype(self.n))
        _scan(self._points, self._valid, h, w, self.radius, *self._f, indptr, indices, counts)
        return indptr, indices

    def pca(self, points):
        """Eigenvalues (ascending), unoriented normals and sizes of every pixel's ball, from ``points``."""
        h, w = self.shape
        evals = np.full((self.n, 3), np.nan)
        normals = np.full((self.n, 3), np.nan)
        counts = np.zeros(self.n, dtype=np.int64)
        _moments(
            self._points,
            self._valid,
            h,
            w,
            self.radius,
            *self._f,
            np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3),
            evals,
            normals,
            counts,
        )
        return evals, normals, counts
