"""The live tests' shared scene."""

from __future__ import annotations

import pytest
from live_press import write_press

from curvskel.simulate import Trajectory

#: Frames of the shared press: 2 before contact, 3 pressing, 2 held, 1 released.
PRESS_FRAMES = 8


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A folder of PCD frames: a 20 mm sphere pressing 8 mm into a 20 cm sheet, camera-sampled."""
    traj = Trajectory(
        n_frames=PRESS_FRAMES, approach=2, press=3, hold=2, release=1, max_depth=0.008
    )
    folder = tmp_path_factory.mktemp("scene")
    write_press(folder, traj)
    assert len(list(folder.glob("frame_*.pcd"))) == PRESS_FRAMES
    return folder
