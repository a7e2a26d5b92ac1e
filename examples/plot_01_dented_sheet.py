"""
A dented sheet
==============

The basic case: one unstructured scan of a mostly flat surface with two dents, a
round one and an elongated one, and sensor noise. :func:`curvskel.analyze` finds
both with its automatic scale, and each deformation carries its depth, area and
volume and its curvature skeleton: the minimum paths from the critical point (the
point of largest curvature) to the footprint's boundary.
"""

import matplotlib.pyplot as plt
import numpy as np

import curvskel
from curvskel.simulate import Bump, dented_sheet
from curvskel.viz.plot import plot_curvature, plot_deformations, plot_histogram

# %%
# A 30 x 30 cm sheet sampled every 2 mm (jittered, as a scan is), 0.5 mm of noise,
# a round dent 10 mm deep and a 3:1 dent 8 mm deep. Lengths are in metres.
scene = dented_sheet(
    [Bump((-0.06, 0.0), -0.010, (0.015, 0.015)), Bump((0.07, 0.04), -0.008, (0.024, 0.008))],
    size=(0.3, 0.3),
    spacing=0.002,
    noise=0.0005,
    rng=1,
)
result = curvskel.analyze(scene.cloud)
print(result.summary())

# %%
# Each deformation against the scene's truth (its depth is the Bump's).
for d, bump in zip(
    sorted(result.deformations, key=lambda d: d.description.centroid[0]),
    sorted(scene.bumps, key=lambda b: b.center[0]),
    strict=True,
):
    s = d.description
    print(
        f"{s.kind}: depth {1000 * s.depth:.2f} mm (true {1000 * bump.depth:.2f} mm), "
        f"area {1e4 * s.area:.1f} cm2, homogeneous: {s.homogeneous}, "
        f"{len(s.paths)} skeleton paths of {1000 * np.mean(s.path_lengths):.1f} mm on average"
    )

# %%
# The curvature map, the footprints with their skeletons, and the curvature histogram with
# Otsu's threshold and the noise floor (Figs. 1-3 of the paper).
fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
plot_curvature(result, ax=axes[0])
plot_deformations(result, ax=axes[1])
plot_histogram(result, ax=axes[2], log=True)
fig.tight_layout()
