"""One frame of a sequence after another: what :func:`~curvskel.sequence.analyze_sequence`
(all the frames, offline) and :class:`~curvskel.live.Monitor` (each frame as it comes) share.

The set-up made once (the scale on the reference or the first frame, the reference surface)
and the step made per frame (the analysis, its summary, the tracking) live here, so that a
frame replayed through the monitor is analysed exactly as in a sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.change import PixelReference
from ..core.pipeline import analyze, reference_surface
from ..core.reference import ReferenceSurface
from ..core.scale import ScaleChoice, choose_radius, choose_window
from ._reference import sequence_surface
from ._summary import FrameSummary
from .tracking import TRACK_GATE_RADII, _summaries, _Tracker

__all__ = ["FrameSetup", "FrameStep", "frame_setup", "given_surface"]


def given_surface(reference) -> bool:
    """Whether ``reference`` is a surface built beforehand (used as it is, not read as frames)."""
    return isinstance(reference, (ReferenceSurface, PixelReference))


@dataclass(frozen=True, eq=False)
class FrameSetup:
    """What every frame of a sequence is analysed with.

    Attributes
    ----------
    shared : dict
        The options, as recorded (the scale chosen once included).
    per_frame : dict
        The options as passed to :func:`~curvskel.analyze` for every frame.
    chosen : ScaleChoice or None
        The scale chosen once (or given).
    surface : PixelReference, ReferenceSurface or None
        The reference every frame is measured against.
    rng : int
    """

    shared: dict
    per_frame: dict
    chosen: ScaleChoice | None
    surface: object
    rng: int = 0

    @property
    def kwargs(self) -> dict:
        """What :func:`~curvskel.analyze` is given with every frame: ``analyze(frame, **setup.kwargs)``."""
        return {"rng": self.rng, "reference": self.surface, **self.per_frame}


def frame_setup(
    options, ref_frames, first, *, per_frame_scale=False, rng=0, surface=None
) -> FrameSetup:
    """The set-up of a sequence: its options, the scale chosen once (on the first reference frame,
    else ``first()``, the sequence's first frame) and the reference surface (``surface`` when
    built beforehand; else of ``ref_frames``: pixel by pixel for organized frames of one camera,
    the first frame analysed once for its normals otherwise)."""
    ref_cloud = None if ref_frames is None else ref_frames[0]
    shared, per_frame, chosen = _frame_options(options, ref_cloud, first, per_frame_scale, rng)
    if surface is None and ref_frames is not None:
        surface = sequence_surface(ref_frames)  # a fixed camera's, pixel by pixel
        if surface is None:  # the reference frame analysed once, for its normals
            result = analyze(ref_cloud, rng=rng, **per_frame)
            nb_opts = {
                key: shared[key] for key in ("k", "radius", "window") if shared.get(key) is not None
            }
            surface = reference_surface(
                ref_cloud, direction=result.plane.normal, rng=rng, **nb_opts
            )
    return FrameSetup(shared, per_frame, chosen, surface, rng)


def _frame_options(options, ref_cloud, first, per_frame_scale, rng):
    """The options every frame is analysed with, as recorded and as passed to analyze, and the
    scale chosen once for the sequence (on the reference, else the first frame) or given."""
    options = dict(options)
    auto_window = options.get("window") == "auto"
    scale_given = (
        any(options.get(k) is not None for k in ("k", "radius", "window", "scale"))
        and not auto_window
    )
    shared = dict(options)  # the options every frame is analysed with, as recorded
    per_frame = dict(options)  # ... as passed to analyze
    chosen = shared.pop("scale", None)  # given: recorded as the scale choice
    if chosen is not None:
        if not isinstance(chosen, ScaleChoice):
            raise TypeError(
                f"`scale` must be a ScaleChoice (from choose_radius or choose_window); "
                f"got {type(chosen).__name__}"
            )
    elif not scale_given and not per_frame_scale:
        base = ref_cloud if ref_cloud is not None else first()
        if auto_window:  # the window spanning the radius, chosen once too
            chosen = choose_window(base.points, valid=base.valid, rng=rng, shape=base.shape)
            shared["window"] = chosen.window
        else:
            chosen = choose_radius(base.points, valid=base.valid, rng=rng, shape=base.shape)
            shared["radius"] = chosen.radius
        # its spacing and noise hold for every frame of the camera: not measured again per frame
        per_frame.pop("window", None)
        per_frame["scale"] = chosen
    return shared, per_frame, chosen


class FrameStep:
    """The per-frame step after the analysis: contact, summary and the incremental tracking.

    Holds only the previous frame's deformation summaries (for the matching) and the frames
    each track was seen in: no per-point data of past frames.
    """

    def __init__(self, contact=None):
        self.contact = contact
        self.tracker: _Tracker | None = None

    @property
    def tracks(self) -> dict[int, list[int]]:
        return {} if self.tracker is None else self.tracker.tracks

    def track(self, i: int, reach: float, deformations: list[dict]) -> None:
        """Give ``deformations`` (frame ``i``'s summaries) their track ids, in place."""
        if self.tracker is None:
            self.tracker = _Tracker(TRACK_GATE_RADII * reach)
        self.tracker.assign(i, deformations)

    def replay(self, summary):
        """A frame done before (a resumed run) through the tracking: a tracked copy of its summary."""
        summary = FrameSummary.from_record(summary.to_record())
        self.track(summary.index, summary.reach, summary.deformations)
        return summary

    def step(self, i: int, label: str, cloud, result):
        """Frame ``i``'s (result, summary): its contact (with a model), its deformations tracked."""
        reach = float(result.parameters["neighborhood"]["reach"])
        if self.contact is not None:
            from ..contact._sequence import frame_contact

            result = frame_contact(result, self.contact, i, (cloud.acquisition or {}).get("stamp"))
        defs = _summaries(result)
        self.track(i, reach, defs)
        return result, frame_summary(i, label, result, cloud, defs, reach)


def frame_summary(i, label, result, cloud, defs, reach):
    """The :class:`~curvskel.sequence.FrameSummary` of an analysed frame."""
    disp = None
    u = result.displacement
    if u is not None:
        v = u[np.isfinite(u)]
        disp = (
            {"min": float(v.min()), "max": float(v.max()), "rms": float(np.sqrt(np.mean(v * v)))}
            if v.size
            else {"min": None, "max": None, "rms": None}
        )
        change = result.parameters.get("change")
        if change is not None:  # a fixed camera's: what was left out of the comparison
            disp.update(
                occluded=change["n_occluded"],
                occluders=change["n_occluders"],
                unmatched=change["n_unmatched"],
            )
    stamp = (cloud.acquisition or {}).get("stamp")
    return FrameSummary(
        i, label, len(defs), int(sum(d["n_boundary"] for d in defs)), defs, disp, stamp, reach
    )
