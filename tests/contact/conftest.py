"""Shared by the contact tests: a short sphere press written to disk with its forces."""

from __future__ import annotations

import warnings

import pytest


@pytest.fixture
def sphere_press_with_forces(tmp_path):
    """A 6-frame sphere press (R 2 cm, E* 1 MPa) written as a scene, and the simulator's forces
    per frame as a force file: ``(scene, forces)`` paths."""
    from curvskel.simulate import Sheet, Sphere, Trajectory, simulate_sequence, write_sequence

    traj = Trajectory(n_frames=6, approach=1, press=3, hold=1, release=1, max_depth=0.006)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = simulate_sequence(
            Sphere(0.02), traj, sheet=Sheet(size=(0.12, 0.12)), spacing=0.002, rng=2
        )
    scene = write_sequence(seq, tmp_path / "scene")
    forces = tmp_path / "forces.csv"
    forces.write_text(
        "frame,force\n"
        + "".join(
            f"{f['index']},{sum(d['force'] or 0.0 for d in f['deformations'])}\n"
            for f in seq.truth["frames"]
        )
    )
    return scene, forces
