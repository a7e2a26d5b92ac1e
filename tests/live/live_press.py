"""The live tests' pressing scene: a 20 mm sphere pressing a 20 cm sheet, camera-sampled."""

from __future__ import annotations

from curvskel.simulate import Camera, Sheet, Sphere, simulate_sequence, write_sequence


def write_press(folder, traj):
    """Simulate the sphere's press over ``traj`` (a ``Trajectory``), write its PCD frames to
    ``folder`` and return the simulation."""
    sim = simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        camera=Camera(width=160, height=120, fx=200.0, distance=0.3),
        rng=3,
    )
    write_sequence(sim, folder)
    return sim
