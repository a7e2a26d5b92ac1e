"""Static dented sheets: a flat sheet with analytic Gaussian dents or bulges, and its truth."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._validation import check_positive
from ..cloud import PointCloud

__all__ = ["Bump", "SheetScene", "dented_sheet"]


@dataclass(frozen=True)
class Bump:
    """An anisotropic Gaussian dent (``depth < 0``) or bulge (``depth > 0``).

    Attributes
    ----------
    center : (float, float)
        Position on the sheet.
    depth : float
        Signed displacement at the centre, along the sheet normal.
    sigma : (float, float)
        Standard deviations along the bump's own axes.
    angle : float
        Rotation of the first axis from the sheet's x axis, radians.
    """

    center: tuple[float, float]
    depth: float
    sigma: tuple[float, float]
    angle: float = 0.0

    def displacement(self, xy) -> NDArray[np.float64]:
        d = np.asarray(xy, dtype=np.float64) - np.asarray(self.center)
        ca, sa = np.cos(self.angle), np.sin(self.angle)
        u = d[:, 0] * ca + d[:, 1] * sa
        v = -d[:, 0] * sa + d[:, 1] * ca
        return self.depth * np.exp(-0.5 * ((u / self.sigma[0]) ** 2 + (v / self.sigma[1]) ** 2))


@dataclass(frozen=True, eq=False)
class SheetScene:
    """A generated cloud and its ground truth.

    Attributes
    ----------
    cloud : PointCloud
    displacement : (N,) ndarray of float64
        True displacement of each point along the sheet normal (noise excluded).
    labels : (N,) ndarray of int32
        Index of the bump whose footprint holds the point, -1 elsewhere. A
        footprint is where that bump displaces the sheet by at least
        ``footprint_fraction`` of its depth.
    bumps : list of Bump
    normal : (3,) ndarray of float64
        The undeformed sheet's unit normal.
    parameters : dict
        Everything that generated the scene.
    """

    cloud: PointCloud
    displacement: NDArray[np.float64]
    labels: NDArray[np.int32]
    bumps: list[Bump]
    normal: NDArray[np.float64]
    parameters: dict = field(default_factory=dict)


def _rotation_to(normal):
    n = np.asarray(normal, dtype=np.float64)
    n = n / np.linalg.norm(n)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, n)
    s, c = np.linalg.norm(v), float(z @ n)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx * ((1 - c) / s**2)


def dented_sheet(
    bumps=None,
    *,
    size=(0.3, 0.3),
    spacing=0.002,
    noise=0.0005,
    jitter=0.25,
    normal=(0.0, 0.0, 1.0),
    offset=(0.0, 0.0, 0.0),
    footprint_fraction=0.1,
    rng=0,
) -> SheetScene:
    """A flat sheet sampled on a jittered grid, with Gaussian dents or bulges and sensor noise.

    Parameters
    ----------
    bumps : list of Bump, optional
        Default: one round dent 10 mm deep, sigma 15 mm, at the centre.
    size : (float, float)
        Sheet size, centred on the origin (metres).
    spacing : float
        Grid spacing before jitter.
    noise : float
        Standard deviation of Gaussian noise along the normal.
    jitter : float
        In-plane jitter of each grid point, as a fraction of ``spacing``
        (makes the cloud unstructured like a CAD sampling or a scan).
    normal : (3,) array_like
        Normal of the undeformed sheet (tilt it to test tilted sheets).
    offset : (3,) array_like
        Translation of the whole sheet.
    footprint_fraction : float
        Footprint definition of the truth (see ``SheetScene.labels``).
    rng : int or Generator
        Seed; the scene is deterministic for a given seed.

    Returns
    -------
    SheetScene
    """
    spacing = check_positive(spacing, "spacing")
    gen = np.random.default_rng(rng)
    if bumps is None:
        bumps = [Bump((0.0, 0.0), -0.010, (0.015, 0.015))]
    nx = int(round(size[0] / spacing)) + 1
    ny = int(round(size[1] / spacing)) + 1
    gx, gy = np.meshgrid(
        np.linspace(-size[0] / 2, size[0] / 2, nx), np.linspace(-size[1] / 2, size[1] / 2, ny)
    )
    xy = np.column_stack([gx.ravel(), gy.ravel()])
    xy = xy + gen.uniform(-jitter, jitter, xy.shape) * spacing
    disp = np.zeros(len(xy))
    labels = np.full(len(xy), -1, dtype=np.int32)
    for i, b in enumerate(bumps):
        d = b.displacement(xy)
        disp += d
        labels[(np.abs(d) >= footprint_fraction * abs(b.depth)) & (labels < 0)] = i
    z = disp + gen.normal(0.0, noise, len(xy)) if noise > 0 else disp
    local = np.column_stack([xy, z])
    rot = _rotation_to(normal)
    pts = local @ rot.T + np.asarray(offset, dtype=np.float64)
    cloud = PointCloud.from_points(pts, source="simulate.dented_sheet", up=rot[:, 2])
    params = {
        "size": list(size),
        "spacing": spacing,
        "noise": noise,
        "jitter": jitter,
        "normal": list(map(float, rot[:, 2])),
        "offset": list(map(float, offset)),
        "footprint_fraction": footprint_fraction,
        "bumps": [
            {"center": list(b.center), "depth": b.depth, "sigma": list(b.sigma), "angle": b.angle}
            for b in bumps
        ],
        "seed": rng if isinstance(rng, int) else None,
    }
    return SheetScene(cloud, disp, labels, list(bumps), rot[:, 2].copy(), params)
