"""Keys of the caches a reference shares between calls: two option sets whose results differ
never share an entry (a large mask's repr is truncated), equal ones do."""

import dataclasses

import numpy as np

from curvskel.core._checks import options_key
from curvskel.core.change import pixel_reference
from curvskel.simulate import Camera, Sphere, Trajectory, simulate_sequence


def test_arrays_are_told_apart_by_their_bytes():
    a = np.zeros(5000, dtype=bool)
    b = a.copy()
    b[2500] = True
    assert repr(a) == repr(b)  # what the template's key was: the two masks collided
    assert options_key(a) != options_key(b)
    assert options_key(a) == options_key(a.copy())
    assert options_key(a) != options_key(a.astype(np.uint8))  # the dtype counts
    assert options_key(a) != options_key(a.reshape(50, 100))  # and the shape

    @dataclasses.dataclass(frozen=True)
    class Opts:
        surface: object
        window: int

    assert options_key(Opts(a, 5)) != options_key(Opts(b, 5))
    assert options_key(Opts(a, 5)) == options_key(Opts(a.copy(), 5))
    assert options_key(Opts(a, 5)) != options_key(Opts(a, 7))
    assert options_key({"x": [a, 1]}) != options_key({"x": [b, 1]})


def test_reference_surfaces_found_again_under_other_options():
    traj = Trajectory(n_frames=4, approach=2, press=1, hold=0, release=1, max_depth=0.004)
    sim = simulate_sequence(
        Sphere(0.02), traj, sampling="camera", camera=Camera(width=80, height=60, fx=100.0), rng=0
    )
    ref = pixel_reference([f.cloud for f in sim.frames[:2]])  # before contact
    calls = []

    def surfaces(label):
        def find(cloud):
            calls.append(label)
            return np.where(cloud.valid, 0 if label == "one" else 1, -1)

        return find

    ref.segment(surfaces("one"), key=options_key((5, None)))
    ref.segment(surfaces("one"), key=options_key((5, None)))  # the same options: kept
    assert calls == ["one"] and ref._normals["surfaces"].max() == 0
    ref.segment(surfaces("two"), key=options_key((7, None)))  # other options: found again
    assert calls == ["one", "two"] and ref._normals["surfaces"].max() == 1
