"""Poisson-disk (blue-noise) samples of a rectangle: Bridson's algorithm, compiled.

:func:`curvskel.simulate._camera.sample_poisson` draws the random numbers
beforehand and calls :func:`_bridson`, so the sample depends on the seed only.

References
----------
.. [1] R. Bridson, "Fast Poisson disk sampling in arbitrary dimensions",
       ACM SIGGRAPH 2007 Sketches. doi:10.1145/1278780.1278807
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import compiling  # noqa: F401 - numba's compilations timed from the first


@numba.njit(cache=True)
def _bridson(lx, ly, radius, k, pool):  # pragma: no cover - compiled
    cell = radius / math.sqrt(2.0)
    nx = int(math.ceil(lx / cell)) + 1
    ny = int(math.ceil(ly / cell)) + 1
    grid = -np.ones((ny, nx), dtype=np.int64)
    cap = nx * ny
    pts = np.empty((cap, 2))
    active = np.empty(cap, dtype=np.int64)
    used = 0
    pts[0, 0] = pool[0] * lx
    pts[0, 1] = pool[1] * ly
    used = 2
    grid[int(pts[0, 1] / cell), int(pts[0, 0] / cell)] = 0
    active[0] = 0
    n_active = 1
    count = 1
    r2 = radius * radius
    while n_active > 0:
        if used + 2 * k + 1 > pool.size:
            return pts, count, True
        j = int(pool[used] * n_active)
        used += 1
        if j >= n_active:
            j = n_active - 1
        base = active[j]
        placed = False
        for _ in range(k):
            rr = radius * math.sqrt(1.0 + 3.0 * pool[used])  # uniform in the annulus r..2r
            th = 2.0 * math.pi * pool[used + 1]
            used += 2
            x = pts[base, 0] + rr * math.cos(th)
            y = pts[base, 1] + rr * math.sin(th)
            if x < 0.0 or x >= lx or y < 0.0 or y >= ly:
                continue
            gi = int(y / cell)
            gj = int(x / cell)
            ok = True
            for a in range(max(gi - 2, 0), min(gi + 3, ny)):
                for b in range(max(gj - 2, 0), min(gj + 3, nx)):
                    m = grid[a, b]
                    if m >= 0:
                        dx = pts[m, 0] - x
                        dy = pts[m, 1] - y
                        if dx * dx + dy * dy < r2:
                            ok = False
                            break
                if not ok:
                    break
            if ok:
                pts[count, 0] = x
                pts[count, 1] = y
                grid[gi, gj] = count
                active[n_active] = count
                n_active += 1
                count += 1
                placed = True
                break
        if not placed:
            n_active -= 1
            active[j] = active[n_active]
    return pts, count, False
