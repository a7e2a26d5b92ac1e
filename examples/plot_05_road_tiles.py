"""
A road survey in tiles
======================

A survey can be larger than one process's memory. :func:`curvskel.tiles.analyze_tiled`
(``curvskel analyze survey.laz --tile SIZE``) cuts it into square XY tiles with a
halo, analyses each tile as a task, and decides the whole-survey numbers once (the
survey plan: scale, thresholds, grids), so that a pothole on a tile's border is
measured from the same points with the same numbers as in an analysis of the whole
survey, and is reported once, by the tile holding its critical point.
"""

import tempfile

import matplotlib.pyplot as plt
import numpy as np

import curvskel
from curvskel.core.plan import survey_plan
from curvskel.simulate import Bump, dented_sheet
from curvskel.tiles import analyze_tiled

# %%
# A 3 x 1 m strip of road at 1 cm spacing with 2 mm of noise, a 1 % grade, and five
# potholes 15-30 mm deep, one of them across the border of two 1 m tiles; placed at
# survey coordinates (UTM-like offsets of 500 km and 4000 km).
potholes = [
    Bump((-1.1, 0.15), -0.020, (0.05, 0.05)),
    Bump((-0.5, -0.2), -0.015, (0.06, 0.04)),
    Bump((0.0, 0.1), -0.030, (0.05, 0.05)),
    Bump((0.55, -0.1), -0.020, (0.07, 0.05)),
    Bump((1.15, 0.2), -0.025, (0.05, 0.06)),
]
scene = dented_sheet(
    potholes,
    size=(3.0, 1.0),
    spacing=0.01,
    noise=0.002,
    normal=(0.01, 0.0, 1.0),
    offset=(500_000.0, 4_000_000.0, 100.0),
    rng=2,
)
cloud = scene.cloud
print(f"{len(cloud.points)} points")

# %%
# Tiles of 1 m, in this process (``workers=2`` or a Dask ``client=`` runs them in
# parallel); the plan is decided once, on the whole strip, as it fits in memory.
plan = survey_plan(cloud)
out = tempfile.mkdtemp()
tiled = analyze_tiled(cloud, 1.0, out=out, plan=plan)
print(f"{len(tiled.tiles)} tiles, halo {tiled.halo:.2f} m, {len(tiled.deformations)} deformations")

# %%
# The same deformations as one analysis of the whole strip with the same plan.
whole = curvskel.analyze(cloud, plan=plan)
tiled_points = sorted(d["critical_point"]["index"] for d in tiled.deformations)
whole_points = sorted(d.region.critical for d in whole.deformations)
print("same critical points as the whole-strip analysis:", tiled_points == whole_points)
for d in sorted(tiled.deformations, key=lambda d: d["centroid"]["value"][0]):
    x = d["centroid"]["value"][0] - 500_000.0
    print(
        f"tile {d['tile']}: {d['kind']} at x = {x:+.2f} m, depth {1000 * d['depth']['value']:.1f} mm"
    )

# %%
# The strip's tiles (shaded alternately) with each pothole's footprint, coloured by the tile
# that reports it; + marks the true centres.
xy = cloud.points[:, :2] - [500_000.0, 4_000_000.0]
fig, ax = plt.subplots(figsize=(11, 4))
x0 = tiled.grid.origin[0] - 500_000.0
for i in range(tiled.grid.nx):
    ax.axvspan(
        x0 + i * tiled.grid.size,
        x0 + (i + 1) * tiled.grid.size,
        color="0.93" if i % 2 else "0.86",
        zorder=0,
    )
for d in tiled.deformations:
    f = np.asarray(d["footprint"])
    ax.scatter(
        xy[f, 0], xy[f, 1], s=2, label=f"tile {d['tile']}: {1000 * abs(d['depth']['value']):.0f} mm"
    )
for b in potholes:
    ax.plot(*b.center, "k+", ms=10)
ax.set_aspect("equal")
ax.set_xlabel("x (m)")
ax.set_ylabel("y (m)")
ax.set_xlim(xy[:, 0].min(), xy[:, 0].max())
ax.set_ylim(xy[:, 1].min(), xy[:, 1].max())
ax.legend(loc="lower center", ncol=5, fontsize=8, markerscale=4)
fig.tight_layout()
