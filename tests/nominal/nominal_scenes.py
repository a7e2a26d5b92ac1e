"""CAD-like parts and their simulated scans for the inspection tests (tests/test_nominal.py).

A curved panel with folded flanges (a door skin, a hood): the top is a
cylinder section of radius ``R`` curved along x, the four flanges fall
vertically ``FLANGE`` below its border. Everything is analytic, so a scan's
true displacement and the true distance to the part are known exactly.
"""

from __future__ import annotations

import numpy as np

R = 1.0
HALF = (0.3, 0.2)
FLANGE = 0.05


def top_z(x):
    """Height of the curved top: a cylinder of radius R about the y axis, 0 at x = 0."""
    return np.sqrt(R * R - x * x) - R


def panel_mesh(step: float = 0.005):
    """Vertices and faces of the flanged panel, wound with the normals outwards (up, and away
    from the middle on the flanges)."""
    nx, ny = round(2 * HALF[0] / step) + 1, round(2 * HALF[1] / step) + 1
    xs, ys = np.linspace(-HALF[0], HALF[0], nx), np.linspace(-HALF[1], HALF[1], ny)
    gx, gy = np.meshgrid(xs, ys)
    verts = [np.column_stack([gx.ravel(), gy.ravel(), top_z(gx.ravel())])]
    idx = np.arange(nx * ny).reshape(ny, nx)
    faces = [
        np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()]),
        np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]),
    ]
    # the border loop of the top, then the same loop FLANGE lower
    loop = np.concatenate([idx[0, :], idx[1:, -1], idx[-1, -2::-1], idx[-2:0:-1, 0]])
    top = verts[0][loop]
    bottom = top - [0.0, 0.0, FLANGE]
    base = len(verts[0])
    verts.append(bottom)
    m = len(loop)
    j = np.arange(m)
    a, b = loop[j], loop[(j + 1) % m]
    c, d = base + j, base + (j + 1) % m
    faces += [np.column_stack([a, c, d]), np.column_stack([a, d, b])]
    v, f = np.vstack(verts), np.vstack(faces)
    # outward winding: up on the top, away from the middle on the flanges
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    out = np.where(
        (np.abs(n[:, 2]) > 1e-3 * np.linalg.norm(n, axis=1))[:, None],
        [0.0, 0.0, 1.0],
        tri.mean(axis=1) * [1, 1, 0],
    )
    flip = (n * out).sum(axis=1) < 0
    f[flip] = f[flip][:, ::-1]
    return v, f


def panel_scan(*, spacing=0.003, noise=0.0003, dent=(0.1, 0.05, 0.004, 0.02), rng=0, flanges=True):
    """A scan of the panel with a Gaussian dent on the top, noise along the true normals.

    ``dent`` = (x, y, depth, width sigma). Returns the points, the true signed
    displacement of each point (the dent, negative), and the true normals.
    """
    g = np.random.default_rng(rng)
    cx, cy, depth, w = dent
    gx, gy = np.meshgrid(
        np.arange(-HALF[0], HALF[0] + 1e-9, spacing), np.arange(-HALF[1], HALF[1] + 1e-9, spacing)
    )
    x = np.clip(gx.ravel() + g.uniform(-0.3, 0.3, gx.size) * spacing, -HALF[0], HALF[0])
    y = np.clip(gy.ravel() + g.uniform(-0.3, 0.3, gy.size) * spacing, -HALF[1], HALF[1])
    pts = [np.column_stack([x, y, top_z(x)])]
    normals = [np.column_stack([x / R, np.zeros_like(x), (top_z(x) + R) / R])]
    disp = [-depth * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * w * w))]
    if flanges:
        for axis, half, other in ((0, HALF[0], HALF[1]), (1, HALF[1], HALF[0])):
            for sign in (-1.0, 1.0):
                s = np.arange(-other, other + 1e-9, spacing)
                h = np.arange(spacing / 2, FLANGE, spacing)
                ss, hh = np.meshgrid(s, h)
                ss, hh = ss.ravel(), hh.ravel()
                p = np.empty((ss.size, 3))
                p[:, axis] = sign * half
                p[:, 1 - axis] = ss
                p[:, 2] = (top_z(p[:, 0])) - hh
                nrm = np.zeros_like(p)
                nrm[:, axis] = sign
                pts.append(p)
                normals.append(nrm)
                disp.append(np.zeros(len(p)))
    p, n, d = np.vstack(pts), np.vstack(normals), np.concatenate(disp)
    return p + (d + g.normal(0.0, noise, len(p)))[:, None] * n, d, n


def rigid(degrees, axis, translation):
    """The 4 x 4 rotation by ``degrees`` about ``axis`` (through the origin), then translation."""
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    th = np.radians(degrees)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    m = np.eye(4)
    m[:3, :3] = np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k
    m[:3, 3] = translation
    return m


def pose_error_bound(points, normals, noise, probes):
    """Standard deviation of a probe point's displacement under the least-squares pose estimate
    from point-to-plane residuals of the given noise: sqrt(trace(J C J^T)) with
    C = noise^2 (A^T A)^-1, A = [p x n, n] (the Cramer-Rao bound of the pose), largest over probes."""
    c = points.mean(axis=0)
    a = np.hstack([np.cross(points - c, normals), normals])
    cov = noise**2 * np.linalg.inv(a.T @ a)
    worst = 0.0
    for q in np.asarray(probes) - c:
        j = np.hstack(
            [-np.array([[0, -q[2], q[1]], [q[2], 0, -q[0]], [-q[1], q[0], 0]]), np.eye(3)]
        )
        worst = max(worst, float(np.sqrt(np.trace(j @ cov @ j.T))))
    return worst


def corners():
    """The panel's four top corners."""
    return np.array(
        [[sx * HALF[0], sy * HALF[1], top_z(HALF[0])] for sx in (-1, 1) for sy in (-1, 1)]
    )
