"""Sequences of frames: the analysis per frame, deformations tracked over time, and radius sweeps.

The paper's experiments (Sect. 4.2) press an elastic sheet over 60 frames and
follow the curvature levels, the boundary points and the skeleton paths
through time (Figs. 4-6). :func:`analyze_sequence` runs :func:`~curvskel.analyze`
on every frame with the same parameters and reports what changes.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._kernels.compiling import method_clock, records_compile_time
from .._validation import check_positive_int
from .._version import __version__
from ..cloud import PointCloud
from ..core.pipeline import Analysis, analyze
from ..errors import CloudFormatError
from ..io import as_cloud
from ..io.frames import FrameSource, list_frames, open_frames
from ._budget import BUDGET_TRIAL_FRAMES, choose_decimation
from ._reference import reference_frames, reference_record
from ._step import FrameStep, frame_setup, given_surface
from ._summary import FrameSummary, SkippedFrame
from .tracking import (
    ONSET_PERSISTENCE,
    TRACK_GATE_RADII,
    sequence_events,
)

__all__ = [
    "FrameSummary",
    "SkippedFrame",
    "SequenceAnalysis",
    "analyze_sequence",
    "list_frames",
    "radius_sweep",
    "SweepPoint",
    "ONSET_PERSISTENCE",
    "TRACK_GATE_RADII",
]


@dataclass(frozen=True, eq=False)
class SequenceAnalysis:
    """The analysis of every frame and what happened over the sequence.

    Attributes
    ----------
    frames : list of FrameSummary
    parameters : dict
        The parameters shared by every frame (the scale chosen once, unless
        ``per_frame_scale``) and the version.
    onset : int or None
        Contact onset: the first frame of the first run of
        ``ONSET_PERSISTENCE`` frames with a deformation.
    peak : int or None
        Frame with the deepest deformation.
    release : int or None
        First frame after the peak without any deformation.
    tracks : dict of int to list of int
        For each track id, the frames where it was seen.
    interrupted : bool
        True when the run was stopped (Ctrl-C) before the last frame; the
        frames done are kept.
    analyses : list of Analysis
        The per-frame results, when ``keep_analyses`` was set (else empty).
    skipped : list of SkippedFrame
        Frames that could not be read, with ``skip_unreadable`` (else empty).
    contact : dict or None
        With ``contact``: the model, each frame's force and the stiffness fit (:mod:`curvskel.contact`).
    compile_s : float
        Seconds this process spent compiling numba kernels in the call (Dask workers' apart).
    """

    frames: list[FrameSummary]
    parameters: dict
    onset: int | None
    peak: int | None
    release: int | None
    tracks: dict[int, list[int]]
    interrupted: bool = False
    analyses: list[Analysis] = field(default_factory=list)
    skipped: list[SkippedFrame] = field(default_factory=list)
    contact: dict | None = None
    compile_s: float = 0.0

    def __repr__(self) -> str:
        from ..core._display import sequence_repr

        return sequence_repr(self)

    def _repr_html_(self) -> str:
        from ..core._display import sequence_html

        return sequence_html(self)

    def series(self, name: str) -> NDArray[np.float64]:
        """A per-frame series: ``n_deformations``, ``n_boundary``, ``max_depth`` or ``total_area``."""
        if name not in ("n_deformations", "n_boundary", "max_depth", "total_area"):
            raise ValueError(
                f"unknown series {name!r}; use n_deformations, n_boundary, max_depth or total_area"
            )
        return np.array([float(getattr(f, name)) for f in self.frames])

    def to_dict(self) -> dict:
        """The ``sequence.json`` document."""
        return {
            "curvskel_version": __version__,
            "parameters": self.parameters,
            "n_frames": len(self.frames),
            "interrupted": self.interrupted,
            "n_skipped": len(self.skipped),
            "skipped": [f.to_record() for f in self.skipped],
            "events": {
                "onset_frame": self.onset,
                "peak_frame": self.peak,
                "release_frame": self.release,
            },
            "tracks": {str(k): v for k, v in self.tracks.items()},
            "compile_s": self.compile_s,
            "frames": [
                {
                    "index": f.index,
                    "label": f.label,
                    "stamp": f.stamp,
                    "n_deformations": f.n_deformations,
                    "n_boundary": f.n_boundary,
                    "max_depth": f.max_depth,
                    "total_area": f.total_area,
                    "displacement": f.displacement,
                    "deformations": f.deformations,
                }
                for f in self.frames
            ],
        } | ({} if self.contact is None else {"contact": self.contact})

    def rows(self) -> list[dict]:
        """Tidy rows, one per frame and deformation (a frame without one gets one empty row)."""
        out = []
        for f in self.frames:
            base = {
                "frame": f.index,
                "label": f.label,
                "stamp": f.stamp,
                "n_deformations": f.n_deformations,
                "n_boundary_frame": f.n_boundary,
            }
            if f.displacement:
                base.update({f"displacement_{k}": v for k, v in f.displacement.items()})
            if not f.deformations:
                out.append(dict(base, track=None, deformation=None))
            for d in f.deformations:
                row = dict(base, track=d["track"], deformation=d["id"])
                for key in (
                    "kind",
                    "depth",
                    "area",
                    "volume",
                    "n_points",
                    "n_boundary",
                    "mean_path_length",
                    "length_cv",
                    "homogeneous",
                ):
                    row[key] = d[key]
                row["centroid_x"], row["centroid_y"], row["centroid_z"] = d["centroid"]
                row.update({k: v for k, v in (d.get("contact") or {}).items() if k != "fit"})
                out.append(row)
        return out


@records_compile_time
def analyze_sequence(
    frames,
    *,
    reference=None,
    per_frame_scale: bool = False,
    keep_analyses: bool = False,
    on_frame: Callable | None = None,
    skip_unreadable: bool = False,
    on_skip: Callable | None = None,
    completed: dict | None = None,
    rng: int = 0,
    decimate: int = 1,
    intrinsics=None,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    client=None,
    budget_ms: float | None = None,
    contact=None,
    **options,
) -> SequenceAnalysis:
    """Analyse every frame of a sequence with the same parameters and follow the deformations.

    Parameters
    ----------
    frames : FrameSource, str, os.PathLike or iterable
        A :class:`~curvskel.io.frames.FrameSource` (:func:`~curvskel.io.frames.open_frames`:
        a ROS / RealSense bag topic, with frames picked by index or time);
        a folder or glob of frame files (see :func:`list_frames`); or
        PointClouds, arrays, Open3D clouds or paths to frame files, in time order.
    reference : {None, "first", "first:N"} or int or PointCloud or list, optional
        The undeformed frame(s): each frame's points then also get a signed
        displacement from them, and footprints and depths are measured on
        that displacement (see ``reference`` of :func:`~curvskel.analyze`).
        ``"first"`` uses frame 0; an int, that frame; ``"first:N"`` or a list
        of frames (``frames[:N]``: clouds or files) the per-pixel median and
        spread of those organized frames of one camera (invalid pixels and
        flicker tolerated), the noise of the difference then known per pixel;
        they stay in the sequence as frames (with nothing found on them when
        they are undeformed). Organized frames of the reference's camera are
        compared pixel by pixel along the ray (:mod:`curvskel.core.change`:
        a frame against itself gives exactly 0; occluders left out and
        counted), others to the nearest reference point along its normal.
    per_frame_scale : bool, optional
        Choose the automatic neighbourhood radius (or ``window="auto"``) on
        every frame. By default it is chosen once, on the reference (or
        first) frame, and shared with its spacing and noise (``analyze``'s
        ``scale=``; on unstructured frames the spacing sets the octree
        leaf), so that frames are comparable and those estimates are not
        repeated per frame. A ``scale=`` given in ``options`` is shared the
        same way.
    keep_analyses : bool, optional
        Keep every frame's :class:`~curvskel.Analysis` in the result (memory!).
    on_frame : callable, optional
        Called as ``on_frame(index, label, analysis, summary, displacement)``
        after each frame (progress bars, writing per-frame results as they
        come); ``displacement`` is the (N,) per-point signed displacement from
        the reference, or None without one.
    skip_unreadable : bool, optional
        A frame whose file is corrupt (:class:`~curvskel.CloudFormatError`)
        is skipped and listed in ``skipped`` with its error, instead of
        stopping the run; ``on_skip(SkippedFrame)`` is called for it. The
        reference frame must be readable.
    completed : dict of int to FrameSummary or SkippedFrame, optional
        Frames done by an earlier, interrupted run with the same parameters
        (a resumed run): not read again, only replayed through the tracking,
        so the result is the one an uninterrupted run gives.
    rng : int, optional
        Seed of the automatic choices.
    decimate : int, optional
        Analyse every ``decimate``-th pixel of every ``decimate``-th row of
        each (organized) frame and of the reference
        (:meth:`~curvskel.PointCloud.decimate`): resolution traded for frame
        rate. Per-point results refer to the decimated grids.
    intrinsics, depth_scale, max_depth : optional
        How depth-image frames become points (see :func:`~curvskel.io.frames.open_frames`):
        the camera, the raw depth units per metre (Open3D's convention) and
        the range cut in metres. Not with a ``FrameSource``, which has them.
    budget_ms : float, optional
        A time budget per frame in milliseconds: the first frames are
        analysed at each step of ``BUDGET_STEPS`` in turn and the finest
        decimation whose median frame time is within the budget is used
        (organized frames only; not with ``decimate``); recorded in
        ``parameters["budget"]`` (see :mod:`curvskel.sequence._budget`).
    client : distributed.Client, optional
        Analyse the frames as Dask tasks on this client's cluster
        (``curvskel[dask]``), once the reference surface and the scale are
        fixed on this process: frames are then independent. Frames are read
        here (a bag stays open in one place) and sent to the workers; results
        come back, and ``on_frame`` and the tracking run here, in frame
        order, so the result is the serial run's.
    contact : curvskel.contact.ContactModel, optional
        Estimate every deformation's contact (:func:`~curvskel.contact.with_contact`) with the
        model's modulus or each frame's force, and fit the stiffness over the frames.
    **options
        Passed to :func:`~curvskel.analyze` for every frame (``k``, ``radius``,
        ``window``, thresholds ...).

    Returns
    -------
    SequenceAnalysis
        On Ctrl-C the frames already done are returned with
        ``interrupted=True``.

    Notes
    -----
    Tracking matches the deformations of consecutive frames by centroid
    (Hungarian assignment) within ``TRACK_GATE_RADII`` neighbourhood radii
    (or the deformation's semi-major axis, if larger). The contact onset is
    the frame where the boundary points appear and stay (Sect. 4.2, Fig. 5):
    the first of ``ONSET_PERSISTENCE`` consecutive frames with a deformation;
    with ``method="paper"`` in ``options``, the paper's reading of Fig. 5
    instead: the frame where the boundary points start to grow quickly
    (:func:`~curvskel.sequence.tracking.onset_boundary_growth`).
    """
    source = _frame_source(
        frames, intrinsics=intrinsics, depth_scale=depth_scale, max_depth=max_depth
    )
    if (
        contact is not None
    ):  # curvskel.contact (scipy.optimize, scipy.stats) loads only when asked for
        from ..contact._sequence import check_forces

        check_forces(contact, source)
    budget = None
    if budget_ms is not None:
        decimate, budget = _within_budget(
            source, budget_ms, decimate, reference, per_frame_scale, rng, options
        )
    loader = _Loader(source, check_positive_int(decimate, "decimate"))
    # A surface built beforehand, used as it is
    given = reference if given_surface(reference) else None
    ref_frames = (
        None
        if given is not None
        else reference_frames(
            reference,
            loader,
            {"intrinsics": intrinsics, "depth_scale": depth_scale, "max_depth": max_depth},
        )
    )
    setup = frame_setup(
        options,
        ref_frames,
        lambda: loader.load(0),
        per_frame_scale=per_frame_scale,
        rng=rng,
        surface=given,
    )
    shared, chosen = setup.shared, setup.chosen
    run = _Run(
        source, dict(completed or {}), skip_unreadable, on_frame, on_skip, keep_analyses, contact
    )
    results = run.results(loader, client, setup)
    try:
        for i in range(len(source)):
            run.frame(i, results)
    except KeyboardInterrupt:
        run.interrupted = True
    finally:
        results.close()  # a parallel run's pending tasks are cancelled
    if loader.units is None and run.summaries and not run.interrupted:
        # every frame was taken from an interrupted run: the units are those of a frame, read again
        try:
            loader.load(run.summaries[0].index)
        except CloudFormatError:
            pass
    method = options.get("method", "default")
    onset, peak, release = sequence_events(run.summaries, method)
    parameters = {
        "curvskel_version": __version__,
        "options": {k: v for k, v in shared.items()},
        "per_frame_scale": per_frame_scale,
        "reference": reference_record(reference),
        "scale_choice": chosen.to_dict() if chosen is not None else None,
        "onset_persistence": ONSET_PERSISTENCE,
        "track_gate_radii": TRACK_GATE_RADII,
        "rng": rng,
        "decimate": loader.decimate,
        "units": loader.units,
        "source": {**source.parameters, "acquisition": run.first_acquisition or None},
        "method": method,
    }
    parameters.update({} if budget is None else {"budget": budget})  # only when asked for
    return SequenceAnalysis(
        run.summaries,
        parameters,
        onset,
        peak,
        release,
        run.step.tracks,
        run.interrupted,
        run.analyses,
        run.skipped,
        _contact_block(run.summaries, contact),
    )


# -- the steps of analyze_sequence --------------------------------------------------------


def _within_budget(source, budget_ms, decimate, reference, per_frame_scale, rng, options):
    """The decimation step a frame budget asks for, timed on the sequence's first frames."""
    if decimate != 1:
        raise ValueError("give `budget_ms` (the decimation is then chosen) or `decimate`, not both")
    loader = _Loader(source, 1)
    first = loader.load(0)
    if not first.organized:
        raise ValueError(
            "`budget_ms` chooses a decimation, which needs organized frames (depth images, "
            "organized PCD or PointCloud2); these frames are unstructured"
        )
    frames = [first] + [loader.load(i) for i in range(1, min(len(source), BUDGET_TRIAL_FRAMES + 1))]
    # Short sequences repeat
    frames = (frames * (BUDGET_TRIAL_FRAMES + 1))[: BUDGET_TRIAL_FRAMES + 1]
    # The sequence's own rule: "first[:N]", an index or clouds
    refs = reference_frames(reference, loader)
    ref = None if refs is None else (refs[0] if len(refs) == 1 else refs)

    def run_trial(step: int) -> list[float]:
        stamps: list[float] = []
        t0 = method_clock()
        analyze_sequence(
            [f.decimate(step) for f in frames],
            rng=rng,
            per_frame_scale=per_frame_scale,
            reference=None
            if ref is None
            else [r.decimate(step) for r in ref]
            if isinstance(ref, list)
            else ref.decimate(step),
            on_frame=lambda *_: stamps.append(method_clock()),
            **options,
        )
        return list(np.diff([t0] + stamps)[1:])  # the first frame carries the one-off choices

    return choose_decimation(budget_ms, run_trial)


def _contact_block(summaries, contact) -> dict | None:
    if contact is None:
        return None
    from ..contact._sequence import sequence_stiffness

    return sequence_stiffness(summaries, contact)


def _frame_source(frames, **reading) -> FrameSource:
    if isinstance(frames, FrameSource):
        given = [k for k, v in reading.items() if v is not None]
        if given:
            raise ValueError(
                f"`{given[0]}` is how frames are read: give it to open_frames, not with a FrameSource"
            )
        return frames
    return open_frames(frames, **reading)


class _Loader:
    """The frames of ``source`` decimated; ``units`` those of the first frame read."""

    def __init__(self, source: FrameSource, decimate: int):
        self.source, self.decimate = source, decimate
        self.units: str | None = None

    def load(self, i: int) -> PointCloud:
        cloud = self.source.load(i).decimate(self.decimate)
        self.units = self.units or cloud.units
        return cloud


class _Run:
    """The frames of one sequence run in order: summaries, tracks, skipped frames."""

    def __init__(
        self, source, completed, skip_unreadable, on_frame, on_skip, keep_analyses, contact=None
    ):
        self.labels, self.step = list(source.labels), FrameStep(contact)
        self.n_frames = len(source)
        self.completed, self.skip_unreadable = completed, skip_unreadable
        self.on_frame, self.on_skip, self.keep_analyses = on_frame, on_skip, keep_analyses
        self.summaries: list[FrameSummary] = []
        self.analyses: list[Analysis] = []
        self.skipped: list[SkippedFrame] = []
        self.unreadable: dict[int, str] = {}
        self.interrupted = False
        self.first_acquisition: dict = {}

    def read(self, loader: _Loader, i: int):
        """The frame's cloud, or None when it cannot be read and unreadable frames are skipped."""
        try:
            return loader.load(i)
        except CloudFormatError as exc:
            if not self.skip_unreadable:
                raise
            self.unreadable[i] = str(exc)
            return None

    def results(self, loader, client, setup):
        """(i, cloud or None, result) for the frames not completed before, in order."""
        todo = [i for i in range(self.n_frames) if i not in self.completed]
        if client is None:
            for i in todo:
                cloud = self.read(loader, i)
                yield i, cloud, None if cloud is None else analyze(cloud, **setup.kwargs)
        else:
            from ._distributed import ordered_map

            # Sent once to every worker
            shared = None if setup.surface is None else {"reference": setup.surface}
            for i, args, result in ordered_map(
                client,
                analyze,
                todo,
                lambda i: None if (c := self.read(loader, i)) is None else (c,),
                shared=shared,
                rng=setup.rng,
                **setup.per_frame,
            ):
                yield i, None if args is None else args[0], result

    def frame(self, i: int, results) -> None:
        """Frame ``i``: taken from an earlier run, skipped, or the next of ``results``."""
        done = self.completed.get(i)
        if isinstance(done, SkippedFrame):
            self.skipped.append(done)
            return
        if done is not None:
            self.summaries.append(self.step.replay(done))
            return
        _, cloud, result = next(results)
        if cloud is None:
            skip = SkippedFrame(i, self.labels[i], self.unreadable.pop(i))
            if self.on_skip is not None:
                self.on_skip(skip)
            self.skipped.append(skip)
            return
        result, summary = self.step.step(i, self.labels[i], cloud, result)
        if not self.first_acquisition:
            self.first_acquisition = {
                k: v
                for k, v in (cloud.acquisition or {}).items()
                if k not in ("stamp", "stamp_ns", "bag_time", "message")
            }
        if self.on_frame is not None:  # before counting the frame: it is done once its outputs are
            self.on_frame(i, self.labels[i], result, summary, result.displacement)
        self.summaries.append(summary)
        if self.keep_analyses:
            self.analyses.append(result)


@dataclass(frozen=True)
class SweepPoint:
    """The analysis of one cloud at one neighbourhood radius (Fig. 5: detection depends on scale)."""

    radius: float
    n_deformations: int
    n_boundary: int
    max_depth: float
    total_area: float
    otsu: float
    seed: float


def radius_sweep(cloud, radii: Sequence[float], **options) -> list[SweepPoint]:
    """Analyse the same cloud at several radii.

    Parameters
    ----------
    cloud : PointCloud or array_like
    radii : sequence of float
        Neighbourhood radii, in the cloud's units.
    **options
        Passed to :func:`~curvskel.analyze` (not ``k``/``radius``/``window``).

    Returns
    -------
    list of SweepPoint
    """
    radii = [float(r) for r in radii]
    if not radii:
        raise ValueError("`radii` is empty; give at least one radius")
    for key in ("k", "radius", "window"):
        if key in options:
            raise ValueError(f"`{key}` cannot be combined with a radius sweep")
    c = as_cloud(cloud) if not isinstance(cloud, PointCloud) else cloud
    out = []
    for r in radii:
        with warnings.catch_warnings():
            # small radii measure the noise: showing that is what a sweep is for
            warnings.filterwarnings("ignore", message="at this neighbourhood size")
            res = analyze(c, radius=r, **options)
        out.append(
            SweepPoint(
                r,
                res.n_deformations,
                int(res.boundary.sum()),
                max((abs(d.description.depth) for d in res.deformations), default=0.0),
                float(sum(d.description.area for d in res.deformations)),
                res.thresholds.otsu,
                res.thresholds.seed,
            )
        )
    return out
