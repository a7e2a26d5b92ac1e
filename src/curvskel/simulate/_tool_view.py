"""The pressing tool seen by the camera of a simulated sequence (``simulate_sequence(show_indenter=True)``).

A depth camera watching a press sees the tool too: it hides part of the sheet
(the dent's bottom under a ball, a strip under a finger) and is a surface of
its own in the frame. Each indenter is drawn with the scene zoo's analytic
primitives (:mod:`curvskel.simulate._scene_zoo_cast`) at its place in the
frame: a :class:`~curvskel.simulate.Sphere` as a ball-ended tool (the ball and
a shaft of half its radius rising :data:`SHAFT_LENGTH` along the sheet's
normal), a :class:`~curvskel.simulate.Fingertip` as its capsule. The lowest
point of indenter ``i`` lies ``depth - lift_i`` below the undeformed sheet
(above it before contact), which is where the sheet under it has been pushed.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._indenters import Fingertip, Sphere
from ._scene_zoo_cast import Ball, Capsule, cast

__all__ = ["SHAFT_LENGTH", "TOOL_LABEL", "check_drawable", "tool_depth"]

#: Length of a ball-ended tool's shaft above the ball's centre (m).
SHAFT_LENGTH = 0.15
#: The truth label of a pixel that sees the tool: no point of the sheet.
TOOL_LABEL = -2


def check_drawable(indenters) -> None:
    """A ValueError naming the first indenter the camera cannot draw."""
    for i, ind in enumerate(indenters):
        if not isinstance(ind, (Sphere, Fingertip)):
            raise ValueError(
                f"`show_indenter` draws Sphere and Fingertip indenters; `indenters[{i}]` is a "
                f"{type(ind).__name__}: leave show_indenter=False for it"
            )


def _primitives(indenters, depth: float, offset, base) -> list:
    out: list[Ball | Capsule] = []
    for ind in indenters:
        c = np.asarray(ind.center, dtype=np.float64) + np.asarray(offset, dtype=np.float64)
        lowest = float(base(c[None])[0]) + ind.lift - float(depth)
        tip = np.array([c[0], c[1], lowest + ind.radius])
        if isinstance(ind, Fingertip):
            out.append(Capsule(TOOL_LABEL, tip, tip + ind.length * ind.axis, ind.radius))
        else:
            out.append(Ball(TOOL_LABEL, tip, ind.radius))
            out.append(
                Capsule(TOOL_LABEL, tip, tip + np.array([0.0, 0.0, SHAFT_LENGTH]), 0.5 * ind.radius)
            )
    return out


def tool_depth(camera, rays, indenters, depth: float, offset, base) -> NDArray[np.float64]:
    """Per pixel, the camera depth at which its ray meets the tool first (NaN: it misses it,
    or the hit is outside the camera's depth range)."""
    rot, position = camera.pose()
    dirs = np.ascontiguousarray(rays @ rot)  # sheet-frame directions scaled to camera depth
    s = cast(position, dirs, _primitives(indenters, depth, offset, base)).depth
    with np.errstate(invalid="ignore"):
        seen = (s >= camera.min_range) & (s <= camera.max_range)
    return np.where(seen, s, np.nan)
