"""The pressing tool drawn in a simulated camera's frames (``simulate_sequence(show_indenter=True)``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from curvskel.sequence.evaluate import score_frame
from curvskel.simulate import Camera, Cube, Fingertip, Sheet, Sphere, Trajectory, simulate_sequence

_TRAJ = Trajectory(n_frames=4, approach=1, press=1, hold=1, release=1, max_depth=0.006)
_EXACT = Camera(depth_noise=0.0, quantization=0.0)  # 0.5 m straight above the sheet's centre


def _pair(indenter, camera=_EXACT):
    kw = dict(sheet=Sheet(size=(0.2, 0.2)), sampling="camera", camera=camera, rng=2)
    return (
        simulate_sequence(indenter, _TRAJ, **kw),
        simulate_sequence(indenter, _TRAJ, show_indenter=True, **kw),
    )


def _centre_depth(frame, camera):
    h, w = camera.height, camera.width
    grid = frame.cloud.points.reshape(h, w, 3)
    return grid[(h - 1) // 2, (w - 1) // 2, 2] if h % 2 and w % 2 else None


def test_the_tool_hides_the_sheet_at_its_analytic_depth():
    """Straight above a ball-ended tool (R = 20 mm) pressed ``d`` deep, the ray along its axis
    meets the end cap of its shaft (radius R / 2, SHAFT_LENGTH above the ball's centre, which
    is R - d above the sheet) at camera depth 0.5 - (R - d + SHAFT_LENGTH + R / 2); the frame
    without the tool sees the sheet there at 0.5 + d (the dent's bottom)."""
    from curvskel.simulate._tool_view import SHAFT_LENGTH

    cam = Camera(width=321, height=241, depth_noise=0.0, quantization=0.0)
    plain, drawn = _pair(Sphere(0.02), cam)
    for fa, fb in zip(plain.frames, drawn.frames, strict=True):
        d = fb.truth["depth_command"]
        assert _centre_depth(fb, cam) == pytest.approx(
            0.5 - (0.02 - d + SHAFT_LENGTH + 0.01), abs=1e-9
        )
        assert _centre_depth(fa, cam) == pytest.approx(0.5 + max(d, 0.0), abs=2e-5)


@pytest.mark.parametrize("indenter", [Sphere(0.02), Fingertip(0.008, 0.04, angle=math.radians(50))])
def test_tool_pixels_are_labelled_and_the_sheet_truth_is_what_stays_visible(indenter):
    cam = Camera(depth_noise=1.5e-3, tilt=math.radians(40))
    plain, drawn = _pair(indenter, cam)
    assert drawn.truth["parameters"]["show_indenter"] is True
    for fa, fb in zip(plain.frames, drawn.frames, strict=True):
        tool = fb.labels == -2
        assert tool.any()
        assert fb.cloud.valid[tool].all()  # the tool is seen: valid points of the frame
        assert np.isnan(fb.displacement[tool]).all()  # and no point of the sheet
        # the sheet's truth is the same where the tool does not hide it, and nothing where it does
        assert np.array_equal(fb.labels[~tool], fa.labels[~tool])
        # the tool is nearer the camera than the sheet it hides
        hidden = tool & fa.cloud.valid
        assert (fb.cloud.points[hidden, 2] < fa.cloud.points[hidden, 2]).all()


def test_show_indenter_needs_a_camera_and_a_drawable_tool():
    with pytest.raises(ValueError, match="sampling='camera'"):
        simulate_sequence(Sphere(0.02), _TRAJ, sheet=Sheet(size=(0.2, 0.2)), show_indenter=True)
    with pytest.raises(ValueError, match=r"indenters\[0\]` is a Cube"):
        simulate_sequence(
            Cube(0.03), _TRAJ, sheet=Sheet(size=(0.2, 0.2)), sampling="camera", show_indenter=True
        )


def test_a_detection_is_scored_on_the_sheet_points_only():
    # 10 true points; the detection covers 8 of them, 2 other sheet points and 5 tool points
    labels = np.full(40, -1)
    labels[:10] = 0
    labels[30:] = -2
    region = np.full(40, -1)
    region[2:12] = 7
    region[30:35] = 7
    det = [
        {"id": 7, "critical_point": {"xyz": [0, 0, 0]}, "depth": -1.0, "area": 1.0, "volume": -1.0}
    ]
    truth = [{"id": 0, "center": [0, 0, 0], "depth": -1.0, "area": 1.0, "volume": -1.0}]
    score = score_frame(0, region, det, labels, truth)
    assert score.iou == [pytest.approx(8 / 12)]  # the 5 tool points are not in the union
    labels[30:] = -1  # the same points as sheet: they count against it
    assert score_frame(0, region, det, labels, truth).iou == [pytest.approx(8 / 17)]
