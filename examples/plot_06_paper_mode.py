"""
The paper mode beside the default
=================================

``analyze(cloud, method="paper")`` runs Mateo, Gil & Torres's algorithm as written:
Otsu's threshold seeds and bounds the regions, the boundary is where the curvature
crosses it, and the level curves are clusters whose nesting the gradient paths cross.
The default adds significance tests, a footprint measured on the heights and a local
reference around each deformation. Otsu's threshold always splits the histogram, and a
curvature region is a dent's bottom or rim rather than what moved: on this sheet the
paper mode also reports the four corners, where the border cuts the neighbourhoods and
lifts their curvature above the threshold, which the default's significance tests leave
out.
"""

import matplotlib.pyplot as plt

import curvskel
from curvskel.simulate import Bump, dented_sheet
from curvskel.viz.plot import plot_deformations, plot_level_clusters

scene = dented_sheet(
    [Bump((0.0, 0.0), -0.010, (0.02, 0.02))], size=(0.24, 0.24), spacing=0.002, noise=0.0005, rng=4
)
default = curvskel.analyze(scene.cloud)
paper = curvskel.analyze(scene.cloud, method="paper")
for name, result in (("default", default), ("paper", paper)):
    deepest = max(result.deformations, key=lambda d: abs(d.description.depth))
    print(
        f"{name}: {len(result.deformations)} deformation(s); the deepest "
        f"{1000 * deepest.description.depth:.2f} mm (true -10.00 mm), "
        f"{deepest.region.indices.size} points (truth: {(scene.labels == 0).sum()})"
    )

# %%
# The paper's branches and curvature slopes of the deepest region (Sect. 4.1), read off its
# gradient paths and off its minimum (Dijkstra) paths alike.
d = max(paper.deformations, key=lambda d: abs(d.description.depth))
for reading in (d.paper.gradient_reading, d.paper.minimum):
    print(
        f"{reading.kind} paths: branches {reading.branches.n_branches}, "
        f"groups {reading.branches.n_groups}, curvature slope {reading.slope_classes}"
    )

# %%
# Left to right: the default's footprints, the paper mode's regions, and the paper's level
# curves as clusters (the look of its Figs. 1 and 2b).
fig, axes = plt.subplots(1, 3, figsize=(15, 4.8))
plot_deformations(default, ax=axes[0], title="default")
plot_deformations(paper, ax=axes[1], title="method='paper'")
plot_level_clusters(paper, ax=axes[2])
fig.tight_layout()
