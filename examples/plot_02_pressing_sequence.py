"""
A pressing sequence
===================

A robot presses a sphere into an elastic sheet and a sensor records it frame by frame.
:func:`curvskel.sequence.analyze_sequence` analyses every frame with the same
parameters, measures each against the first (undeformed) frame, follows the
deformation over time and reads the contact's onset, peak and release. The
simulation knows the true displacement, so the measured depth can be checked frame by
frame.
"""

import matplotlib.pyplot as plt
import numpy as np

from curvskel.sequence import analyze_sequence
from curvskel.simulate import Sheet, Sphere, Trajectory, simulate_sequence

# %%
# A 20 mm sphere pressed 6 mm into a 20 x 20 cm elastic sheet (Hertz contact), seen as
# an unstructured cloud of 3 mm spacing with 0.3 mm noise: 3 frames of approach, 6 of
# pressing, 4 of holding and 3 of release.
trajectory = Trajectory(n_frames=16, approach=3, press=6, hold=4, release=3, max_depth=0.006)
sim = simulate_sequence(
    [Sphere(0.02)], trajectory, sheet=Sheet(size=(0.2, 0.2)), spacing=0.003, noise=0.0003, rng=0
)
seq = analyze_sequence([f.cloud for f in sim.frames], reference="first")
print(
    f"onset at frame {seq.onset} (true {sim.truth['onset_frame']}), "
    f"peak {seq.peak} (true {sim.truth['peak_frame']})"
)

# %%
# The measured depth of each frame beside the true largest displacement.
frames = np.arange(len(seq.frames))
measured = [1000 * f.max_depth for f in seq.frames]
true = [
    1000 * max((abs(d["max_displacement"]) for d in t["deformations"]), default=0.0)
    for t in sim.truth["frames"]
]
fig, ax = plt.subplots(figsize=(7, 3.8))
ax.plot(frames, true, "k--", label="truth (simulation)")
ax.plot(frames, measured, "o-", label="curvskel")
for name, frame in (("onset", seq.onset), ("peak", seq.peak), ("release", seq.release)):
    if frame is not None:
        ax.axvline(frame, color="0.7", lw=1)
        ax.annotate(name, (frame, ax.get_ylim()[1]), ha="center", va="bottom", fontsize=8)
ax.set_xlabel("frame")
ax.set_ylabel("depth (mm)")
ax.legend()
fig.tight_layout()
