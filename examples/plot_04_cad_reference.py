"""
A scan against its CAD model
============================

An inspector asks how far a part's surface is from what it should be. Given the
part's mesh, :func:`curvskel.nominal.analyze_against` first registers the scan to it
(trimmed point-to-plane ICP: the dent does not pull the fit), then measures every
point's signed distance to the triangles, exactly, and uses it as the displacement:
the dent is measured against the design, in the design's frame, and every point gets
its deviation from it.
"""

import matplotlib.pyplot as plt
import numpy as np

from curvskel.nominal import analyze_against, mesh_reference


def nominal(x, y):
    """The designed surface: a doubly curved panel (radii of curvature 0.3 m and 0.2 m)."""
    return -(x**2 / 0.6 + y**2 / 0.4)


# %%
# The CAD model: the panel, 30 x 20 cm, as a triangle mesh (vertices and faces, made a
# reference by :func:`~curvskel.nominal.mesh_reference`; a ``trimesh.Trimesh`` or an
# STL / OBJ path work the same).
gx, gy = np.meshgrid(np.linspace(-0.15, 0.15, 61), np.linspace(-0.10, 0.10, 41), indexing="ij")
vertices = np.column_stack([gx.ravel(), gy.ravel(), nominal(gx, gy).ravel()])
i, j = np.meshgrid(np.arange(60), np.arange(40), indexing="ij")
a = (i * 41 + j).ravel()
faces = np.vstack([np.column_stack([a, a + 41, a + 1]), np.column_stack([a + 1, a + 41, a + 42])])

# %%
# The scan: the panel sampled every 2.5 mm with 0.3 mm of noise, a dent 4 mm deep pressed
# into it, and the whole scan moved by 2 degrees and 1 cm, as it comes from the scanner.
rng = np.random.default_rng(0)
n = int(0.30 * 0.20 / 0.0025**2)
x, y = rng.uniform(-0.15, 0.15, n), rng.uniform(-0.10, 0.10, n)
dent = -0.004 * np.exp(-0.5 * ((x - 0.05) ** 2 + y**2) / 0.015**2)
scan = np.column_stack([x, y, nominal(x, y) + dent + rng.normal(0, 0.0003, n)])
c, s = np.cos(np.radians(2)), np.sin(np.radians(2))
scan = scan @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T + [0.01, -0.004, 0.002]

# The scan is a bare array: ``up`` says which side is outside (a scanner's file would).
result = analyze_against(scan, mesh_reference((vertices, faces)), align=True, up=(0, 0, 1))
alignment = result.parameters["alignment"]
print(
    f"aligned: rotation {alignment['rotation_deg']:.3f} deg (true 2), "
    f"residual {1000 * alignment['residual']:.3f} mm (noise 0.3 mm)"
)
for d in result.deformations:
    print(
        f"{d.description.kind}: depth {1000 * d.description.depth:.2f} mm (true -4.00 mm), "
        f"area {1e4 * d.description.area:.1f} cm2"
    )
distance = result.displacement
outside = np.abs(distance[result.region < 0])
print(
    f"away from the dent, 99 % of the points within {1000 * np.nanpercentile(outside, 99):.2f} mm "
    "of the design"
)

# %%
# The distance to the CAD surface of every point, after alignment, and the dent's boundary.
points = result.cloud.points
fig, ax = plt.subplots(figsize=(8, 5))
order = np.argsort(np.abs(np.nan_to_num(distance)))
image = ax.scatter(
    points[order, 0], points[order, 1], c=1000 * distance[order], s=3, cmap="RdBu", vmin=-4, vmax=4
)
for d in result.deformations:
    b = d.region.boundary_indices
    ax.plot(points[b, 0], points[b, 1], "k.", ms=2)
fig.colorbar(image, ax=ax, label="signed distance to the CAD surface (mm)")
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
fig.tight_layout()
