"""The online analysis: each frame as it comes, its deformations tracked, contact events causal.

:class:`Monitor` runs the per-frame step of :func:`~curvskel.sequence.analyze_sequence`
(:mod:`curvskel.sequence._step`: the same set-up, analysis, summary and tracking) one frame
at a time, keeping no per-point data of past frames.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from .._validation import check_positive_int
from .._version import __version__
from ..core.pipeline import Analysis, analyze
from ..io.frames import open_frames
from ..sequence._analyze import SequenceAnalysis, _contact_block
from ..sequence._reference import parse_reference, reference_frames, reference_record
from ..sequence._step import FrameSetup, FrameStep, frame_setup, given_surface
from ..sequence._summary import FrameSummary
from ..sequence.tracking import (
    ONSET_PERSISTENCE,
    RELEASE_PERSISTENCE,
    TRACK_GATE_RADII,
    ContactEvent,
    ContactEvents,
    sequence_events,
)

__all__ = ["Monitor", "MonitorUpdate", "ContactEvent"]


@dataclass(frozen=True, eq=False)
class MonitorUpdate:
    """What :meth:`Monitor.update` returns for one frame.

    Attributes
    ----------
    index : int
        The frame's position in the stream (0 for the first frame given).
    label : str
    analysis : Analysis or None
        The frame's analysis (per-point arrays included); None while the frame is one of the
        first ones a ``"first:N"`` reference is still being gathered from (they are analysed
        once it is complete: see ``backlog``).
    summary : FrameSummary or None
        Its summary (what ``sequence.json`` keeps of a frame), None with ``analysis``.
    events : list of ContactEvent
        The contact events decided at this frame.
    latency_ms : float
        Wall time of the :meth:`~Monitor.update` call, reading the frame included.
    backlog : list of FrameSummary
        The reference frames analysed at this update (the update completing a
        ``"first:N"`` reference), in order, before this frame.
    """

    index: int
    label: str
    analysis: Analysis | None
    summary: FrameSummary | None
    events: list[ContactEvent]
    latency_ms: float
    backlog: list[FrameSummary] = field(default_factory=list)

    @property
    def deformations(self) -> list[dict]:
        """This frame's deformations, each with its persistent ``track`` id (``id`` indexes
        ``analysis.deformations``), ``depth``, ``area``, ``centroid`` ... (see
        :class:`~curvskel.sequence.FrameSummary`); empty while no analysis."""
        return [] if self.summary is None else self.summary.deformations

    @property
    def pending(self) -> bool:
        """True while the reference is being gathered (no analysis of this frame yet)."""
        return self.analysis is None


class _Pending:
    """The frames seen before the set-up, as the loader :func:`reference_frames` reads from."""

    def __init__(self, decimate: int):
        self.source: list = []
        self.decimate = decimate

    def load(self, i: int):
        return self.source[i][2]


class Monitor:
    """The online analysis of a fixed camera's frames: ``update(frame)`` as each one arrives.

    Parameters
    ----------
    reference : {None, "first", "first:N"} or PointCloud, path, list or surface, optional
        The undeformed frame(s), as in :func:`~curvskel.sequence.analyze_sequence` (the same
        default, None): ``"first"`` the first frame given, ``"first:N"`` the per-pixel mean
        and spread of the first N (gathered as they come: those updates return no analysis
        until the N-th, which analyses them all), a cloud, a file, a list of frames, or a
        :class:`~curvskel.core.reference.ReferenceSurface` /
        :class:`~curvskel.core.change.PixelReference` built beforehand.
    per_frame_scale, rng, decimate, intrinsics, depth_scale, max_depth, contact, **options
        As in :func:`~curvskel.sequence.analyze_sequence`: the scale is chosen once on the
        (first) reference frame, else on the first frame.

    Notes
    -----
    A frame replayed through the monitor is analysed, summarised and tracked exactly as
    ``analyze_sequence`` does it (one code path, :mod:`curvskel.sequence._step`). The
    contact events are causal (:class:`~curvskel.sequence.tracking.ContactEvents`): an
    onset at the first of ``ONSET_PERSISTENCE`` frames in a row with a deformation,
    decided ``ONSET_PERSISTENCE - 1`` frames after it (the frame the offline onset names,
    while it has that run); a release at the first of ``RELEASE_PERSISTENCE`` frames in a
    row without one, decided ``RELEASE_PERSISTENCE - 1`` frames after it; none without a
    reference (the default method's deformations are then the scene's shapes). The offline
    release is the first frame without a deformation after the deepest frame of the whole
    recording, which a causal rule cannot know; a one-frame drop-out before it is no
    release here. In the paper mode the offline onset is Fig. 5's boundary growth; the
    causal one keeps the persistence rule.

    Kept: per frame its summary (a few numbers per deformation), the previous frame's
    deformations for the matching, and the reference; no per-point array of a past frame.
    """

    def __init__(
        self,
        reference=None,
        *,
        per_frame_scale: bool = False,
        rng: int = 0,
        decimate: int = 1,
        intrinsics=None,
        depth_scale: float | None = None,
        max_depth: float | None = None,
        contact=None,
        **options,
    ):
        self._reading = {
            k: v
            for k, v in (
                ("intrinsics", intrinsics),
                ("depth_scale", depth_scale),
                ("max_depth", max_depth),
            )
            if v is not None
        }
        self._reference = parse_reference(reference)
        if isinstance(self._reference, int) and not isinstance(self._reference, bool):
            raise ValueError(
                f"a Monitor takes 'first', 'first:N', a cloud, a file, frames or a surface as its "
                f"reference; a frame index ({reference!r}) names a frame of a recording given up "
                "front: use analyze_sequence, or 'first'"
            )
        self._options, self._per_frame_scale, self._rng = dict(options), per_frame_scale, rng
        self._pending = _Pending(check_positive_int(decimate, "decimate"))
        self._setup: FrameSetup | None = None
        self._step = FrameStep(contact)
        self._contact = contact
        self._causal = ContactEvents()
        self.events: list[ContactEvent] = []
        self.frames: list[FrameSummary] = []
        self._n_seen = 0
        self._units = None
        ref = self._reference
        if ref is None or ref == "first" or (isinstance(ref, tuple) and ref[:1] == ("first",)):
            self._needed = 1 if not isinstance(ref, tuple) else ref[1]
        else:  # clouds, files or a surface given: set up now (a surface may still need a first frame)
            self._needed = 0
            if not given_surface(ref) or self._scale_given():
                self._start()

    def _scale_given(self) -> bool:
        o = self._options
        return (
            o.get("scale") is not None
            or any(o.get(k) is not None for k in ("k", "radius"))
            or o.get("window") not in (None, "auto")
            or self._per_frame_scale
        )

    def _start(self) -> None:
        ref = self._reference
        given = ref if given_surface(ref) else None
        ref_frames = (
            None if given is not None else reference_frames(ref, self._pending, self._reading)
        )

        def first():
            if not self._pending.source:
                raise ValueError(
                    "the scale is chosen on the first frame: give a frame first"
                )  # pragma: no cover
            return self._pending.source[0][2]

        self._setup = frame_setup(
            self._options,
            ref_frames,
            first,
            per_frame_scale=self._per_frame_scale,
            rng=self._rng,
            surface=given,
        )

    @property
    def parameters(self) -> dict:
        """What every frame is analysed with, as ``sequence.json`` records it (empty before the set-up)."""
        s = self._setup
        if s is None:
            return {}
        return {
            "curvskel_version": __version__,
            "options": dict(s.shared),
            "per_frame_scale": self._per_frame_scale,
            "reference": reference_record(self._reference),
            "scale_choice": s.chosen.to_dict() if s.chosen is not None else None,
            "onset_persistence": ONSET_PERSISTENCE,
            "release_persistence": RELEASE_PERSISTENCE,
            "track_gate_radii": TRACK_GATE_RADII,
            "rng": self._rng,
            "decimate": self._pending.decimate,
            "units": self._units,
            "method": self._options.get("method", "default"),
            "live": True,
        }

    def read(self, frame):
        """``frame`` as the monitor analyses it: read (a file, an array, a cloud) and decimated."""
        return open_frames([frame], **self._reading).load(0).decimate(self._pending.decimate)

    def update(self, frame, *, label: str | None = None) -> MonitorUpdate:
        """Analyse the next frame.

        Parameters
        ----------
        frame : PointCloud, array_like, Open3D cloud or path
            The frame (a depth image with the monitor's ``intrinsics``).
        label : str, optional
            What to call it (default: the file name, else ``"frame N"``).

        Returns
        -------
        MonitorUpdate
        """
        t0 = time.perf_counter()
        index = self._n_seen
        if label is None:
            label = (
                os.path.basename(os.fspath(frame))
                if isinstance(frame, (str, os.PathLike))
                else f"frame {index}"
            )
        cloud = self.read(frame)
        self._n_seen += 1
        self._units = self._units or cloud.units
        if self._setup is None:
            self._pending.source.append((index, label, cloud))
            if len(self._pending.source) < max(self._needed, 1):
                return MonitorUpdate(index, label, None, None, [], 1e3 * (time.perf_counter() - t0))
            self._start()
        backlog: list[FrameSummary] = []
        events: list[ContactEvent] = []
        if self._pending.source:  # the frames the reference was gathered from, analysed now
            waiting, self._pending.source = self._pending.source, []
            for i, lab, c in waiting[:-1]:  # the last is this frame
                backlog.append(self._analyse(i, lab, c, events)[1])
        result, summary = self._analyse(index, label, cloud, events)
        return MonitorUpdate(
            index, label, result, summary, events, 1e3 * (time.perf_counter() - t0), backlog
        )

    def _analyse(self, index, label, cloud, events):
        result, summary = self._step.step(index, label, cloud, analyze(cloud, **self._setup.kwargs))
        self.frames.append(summary)
        # without a reference, the default method's deformations are the scene's shapes, no contact
        # (as `sequence` says: "no reference: no onset"); the paper mode keeps its events
        watching = self._reference is not None or self._options.get("method", "default") == "paper"
        decided = self._causal.push(index, summary.n_deformations > 0) if watching else []
        self.events.extend(decided)
        events.extend(decided)
        return result, summary

    @property
    def tracks(self) -> dict[int, list[int]]:
        """For each track id, the frames it was seen in."""
        return self._step.tracks

    def summary(self) -> SequenceAnalysis:
        """The frames so far as a :class:`~curvskel.sequence.SequenceAnalysis` (per-frame
        summaries only), its onset, peak and release by the offline rules over the frames seen;
        the causal events are in ``parameters["live_events"]``."""
        onset, peak, release = sequence_events(self.frames, self._options.get("method", "default"))
        parameters = self.parameters | {"live_events": [e.to_dict() for e in self.events]}
        return SequenceAnalysis(
            list(self.frames),
            parameters,
            onset,
            peak,
            release,
            {k: list(v) for k, v in self.tracks.items()},
            contact=_contact_block(self.frames, self._contact),
        )
