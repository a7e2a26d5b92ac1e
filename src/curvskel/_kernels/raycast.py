"""Rays of a pinhole camera cast onto the simulated sheet, a height field over its rectangle.

:class:`curvskel.simulate._camera.Camera` casts each pixel's ray here: the
sheet's height is its base quadric minus the bilinear displacement of a grid
(:func:`_height`, with its gradient), and a ray's *first* crossing is
bracketed by samples between the surface's highest and lowest levels (so a
ridge in front of a dent hides it), then refined by the Illinois variant of
regula falsi (:func:`_cast`).
"""

from __future__ import annotations

import numba
import numpy as np

from . import compiling  # noqa: F401 - numba's compilations timed from the first


@numba.njit(cache=True)
def _height(x, y, w, x0, y0, h, kx, ky):  # pragma: no cover - compiled
    """Sheet height and its gradient at (x, y): base minus bilinear displacement."""
    ny, nx = w.shape
    fx = min(max((x - x0) / h, 0.0), nx - 1.0)
    fy = min(max((y - y0) / h, 0.0), ny - 1.0)
    i0 = min(int(fx), nx - 2)
    j0 = min(int(fy), ny - 2)
    t = fx - i0
    u = fy - j0
    w00, w01, w10, w11 = w[j0, i0], w[j0, i0 + 1], w[j0 + 1, i0], w[j0 + 1, i0 + 1]
    val = (1 - t) * (1 - u) * w00 + t * (1 - u) * w01 + (1 - t) * u * w10 + t * u * w11
    dwx = ((1 - u) * (w01 - w00) + u * (w11 - w10)) / h
    dwy = ((1 - t) * (w10 - w00) + t * (w11 - w01)) / h
    return 0.5 * (kx * x * x + ky * y * y) - val, kx * x - dwx, ky * y - dwy


@numba.njit(cache=True)
def _cast(
    position, dirs, w, x0, y0, h, ox, oy, kx, ky, hx_half, hy_half, lo, hi, n_samples, n_refine, tol
):  # pragma: no cover - compiled
    n = dirs.shape[0]
    s_out = np.full(n, np.nan)
    gx = np.zeros(n)
    gy = np.zeros(n)
    gx0, gy0 = x0 + ox, y0 + oy  # the grid in sheet coordinates this frame
    for i in range(n):
        dx, dy, dz = dirs[i, 0], dirs[i, 1], dirs[i, 2]
        if dz >= 0.0:
            continue
        s_top = (hi - position[2]) / dz
        s_bot = (lo - position[2]) / dz
        if s_top <= 0.0:
            continue
        # skip rays passing beside the sheet over the whole bracket
        xa, xb = position[0] + s_top * dx, position[0] + s_bot * dx
        ya, yb = position[1] + s_top * dy, position[1] + s_bot * dy
        if (
            min(xa, xb) > hx_half
            or max(xa, xb) < -hx_half
            or min(ya, yb) > hy_half
            or max(ya, yb) < -hy_half
        ):
            continue
        a = s_top
        za, _, _ = _height(position[0] + a * dx, position[1] + a * dy, w, gx0, gy0, h, kx, ky)
        fa = position[2] + a * dz - za
        b = a
        fb = fa
        found = fa <= 0.0
        if not found:
            for k in range(1, n_samples + 1):
                s = s_top + (s_bot - s_top) * k / n_samples
                zs, _, _ = _height(
                    position[0] + s * dx, position[1] + s * dy, w, gx0, gy0, h, kx, ky
                )
                fs = position[2] + s * dz - zs
                if fs <= 0.0:
                    b, fb = s, fs
                    found = True
                    break
                a, fa = s, fs
        if not found:
            continue
        s_hit = b
        if fa > 0.0:
            side = 0
            s_hit = b
            for _ in range(n_refine):
                c = a + fa * (b - a) / (fa - fb)
                zc, _, _ = _height(
                    position[0] + c * dx, position[1] + c * dy, w, gx0, gy0, h, kx, ky
                )
                fc = position[2] + c * dz - zc
                s_hit = c
                if abs(fc) <= tol:
                    break
                if fc > 0.0:
                    if side == 1:
                        fb *= 0.5  # Illinois: the end kept twice is pulled in
                    a, fa = c, fc
                    side = 1
                else:
                    if side == -1:
                        fa *= 0.5
                    b, fb = c, fc
                    side = -1
        s_out[i] = s_hit
        _, gxi, gyi = _height(
            position[0] + s_hit * dx, position[1] + s_hit * dy, w, gx0, gy0, h, kx, ky
        )
        gx[i] = gxi
        gy[i] = gyi
    return s_out, gx, gy
