"""Synthetic scenes to test on: dented sheets and pressing sequences, with ground truth.

Static sheets
-------------
dented_sheet
    A flat sheet with analytic Gaussian dents or bulges (:class:`Bump`) and noise.

Pressing sequences (the experiments of Sect. 4 of Mateo, Gil & Torres)
----------------------------------------------------------------------
simulate_sequence
    A planar sheet pressed by rigid indenters along a :class:`Trajectory`,
    sampled as a CAD-like cloud or seen by a depth :class:`Camera`, with the
    true displacement, contact and footprint of every frame.
write_sequence, read_truth
    Frames as PLY / PCD files, ground truth as ``.npz`` and ``truth.json``.

Indenters: :class:`Sphere`, :class:`Cube`, :class:`FlatPunch`,
:class:`Fingertip`, and :func:`hand_grasp` for several fingers at once.

Contact mechanics
-----------------
hertz_displacement, hertz_pressure, hertz_load, hertz_contact_radius
    Rigid sphere on an elastic half-space (closed form).
flat_punch_displacement, flat_punch_load
    Rigid flat-ended cylinder (closed form).
solve_contact, influence_coefficients
    Any indenter shape: FFT boundary elements with the non-negative pressure
    constraint (Polonsky & Keer).
falloff
    Sculpting falloffs (Blender's proportional editing) for the "profile" mode.
"""

from ._camera import Camera
from ._contact import (
    ContactSolution,
    flat_punch_displacement,
    flat_punch_load,
    hertz_contact_radius,
    hertz_displacement,
    hertz_load,
    hertz_pressure,
    influence_coefficients,
    solve_contact,
)
from ._indenters import Cube, Fingertip, FlatPunch, Sphere, falloff, hand_grasp
from ._scene import SimFrame
from ._scenefiles import SequenceTruth, read_truth, write_sequence
from ._sequence import Sheet, SimSequence, Trajectory, simulate_sequence
from ._sheet import Bump, SheetScene, dented_sheet

__all__ = [
    "Bump",
    "SheetScene",
    "dented_sheet",
    "Sphere",
    "Cube",
    "FlatPunch",
    "Fingertip",
    "hand_grasp",
    "Sheet",
    "Trajectory",
    "Camera",
    "SimFrame",
    "SimSequence",
    "simulate_sequence",
    "SequenceTruth",
    "write_sequence",
    "read_truth",
    "ContactSolution",
    "solve_contact",
    "influence_coefficients",
    "hertz_displacement",
    "hertz_pressure",
    "hertz_load",
    "hertz_contact_radius",
    "flat_punch_displacement",
    "flat_punch_load",
    "falloff",
]
