"""The live tests' shared scene."""

from __future__ import annotations

import pytest

from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence, write_sequence

#: Frames of the shared press: 2 before contact, 3 pressing, 2 held, 1 released.
PRESS_FRAMES = 8


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A folder of PCD frames: a 20 mm sphere pressing 8 mm into a 20 cm sheet, camera-sampled."""
    traj = Trajectory(
        n_frames=PRESS_FRAMES, approach=2, press=3, hold=2, release=1, max_depth=0.008
    )
    sim = simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        camera=Camera(width=160, height=120, fx=200.0, distance=0.3),
        rng=3,
    )
    folder = tmp_path_factory.mktemp("scene")
    write_sequence(sim, folder)
    assert len(list(folder.glob("frame_*.pcd"))) == PRESS_FRAMES
    return folder
