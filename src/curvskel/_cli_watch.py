"""``curvskel watch SOURCE``: a live source through :class:`~curvskel.live.Monitor`, one line per
contact event, a lean recording (``--out``), a Rerun recording (``--rerun``), a ROS 2 bag of
results (``--ros-out``)."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import click

from ._cli_options import (
    _analysis_options,
    _camera_options,
    _depth_intrinsics,
    _fail,
    _quiet_option,
)
from ._cli_reference import _events_line, _sequence_reference

__all__ = ["watch_command", "_rerun_option", "rerun_observer"]

_RERUN_HELP = (
    "Also write a Rerun recording (.rrd): the cloud coloured by displacement and curvature, outlines, "
    "skeleton paths, depth / area / boundary-point series (needs curvskel[rerun])."
)


def _rerun_option(f):
    return click.option(
        "--rerun", "rerun_file", type=click.Path(path_type=Path), default=None, help=_RERUN_HELP
    )(f)


def _gate_option(f):
    return click.option(
        "--no-gate",
        "gate",
        flag_value=False,
        default=True,
        help="With a reference: analyse every frame whole, not only where it changed beyond the "
        "noise (the change gate; the same deformations, slower).",
    )(f)


@contextmanager
def rerun_observer(path, resume=False):
    """``observer(index, label, analysis, summary)`` logging a sequence's frames to the Rerun
    recording ``path`` (None: no observer); the file is moved in when the run ends well."""
    if path is None:
        yield None
        return
    if resume:
        _fail(
            "--rerun records the frames analysed in this run; a resumed run analyses only the rest: run "
            "without --resume (or without --rerun)"
        )
    from .live import RerunSink

    sink = RerunSink(path)
    try:
        yield lambda i, label, result, summary: sink.log(i, result, summary)
    except BaseException:
        sink.abandon()
        raise
    sink.close()


@click.command("watch")
@click.argument("source")
@click.option("--topic", default=None, help="Bags: the depth image or PointCloud2 topic.")
@click.option(
    "--info-topic", default=None, help="Bags: the CameraInfo topic of a depth image topic."
)
@click.option(
    "--reference",
    default=None,
    help="The undeformed frames: 'first' or 'first:N' (the first N frames watched), as sequence "
    "--reference; without one no contact events are reported.",
)
@click.option(
    "--realtime",
    is_flag=True,
    help="Bags: replay at the recorded rate (default: as fast as analysed).",
)
@click.option(
    "--idle-exit",
    type=click.FloatRange(min=0),
    default=None,
    help="Folders: stop once no new frame has landed for this many seconds (default: until Ctrl-C).",
)
@click.option(
    "--frames",
    "max_frames",
    type=click.IntRange(min=1),
    default=None,
    help="Stop after this many frames.",
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=None,
    help="Record into this new folder: frames.jsonl (every frame's summary), sequence.json and "
    "sequence.csv (checkpointed), frames/NNNN/ for the frames with a deformation.",
)
@click.option(
    "--full",
    is_flag=True,
    help="With --out: every frame's per-point results, not only those with a deformation.",
)
@click.option(
    "--checkpoint",
    "checkpoint_s",
    type=click.FloatRange(min=0),
    default=None,
    help="With --out: seconds between rewrites of sequence.json and sequence.csv [default: 5].",
)
@_rerun_option
@_gate_option
@click.option(
    "--ros-out",
    type=click.Path(path_type=Path),
    default=None,
    help="Also write a ROS 2 bag of results: MarkerArray outlines and paths, String JSON per frame, "
    "with the input's stamps (needs curvskel[ros]).",
)
@_quiet_option("No notes or event lines (errors only).")
@_camera_options
@_analysis_options
def watch_command(
    source,
    topic,
    info_topic,
    reference,
    realtime,
    idle_exit,
    max_frames,
    out,
    full,
    checkpoint_s,
    rerun_file,
    ros_out,
    quiet,
    decimate,
    intrinsics,
    fx,
    fy,
    cx,
    cy,
    depth_scale,
    max_depth,
    max_points,
    **options,
):
    """Watch a live source: a folder being filled with frames (each new one as it lands) or a ROS /
    RealSense bag replayed; one line per contact event as it is decided.

    Ctrl-C ends it cleanly: what was recorded is complete.
    """
    from .io import DEFAULT_MAX_POINTS, is_recording, point_budget
    from .io.frames import open_frames
    from .live import Monitor, bag_frames, folder_frames

    bag = is_recording(source)
    if bag and idle_exit is not None:
        _fail("--idle-exit applies to a folder being filled; a bag ends with its last frame")
    if not bag and (realtime or topic or info_topic):
        _fail(
            f"--realtime, --topic and --info-topic apply to bags; {source!r} is not one (a .bag, .db3 or "
            ".mcap file, or a ROS 2 bag folder)"
        )
    if not bag and not Path(source).is_dir():
        _fail(
            f"{source!r} is not a folder or a bag; watch a folder being filled with frames, or a ROS / "
            "RealSense bag (.bag, .db3, .mcap or a ROS 2 bag folder)"
        )
    if (full or checkpoint_s is not None) and out is None:
        _fail("--full and --checkpoint apply to a recording: give --out FOLDER")
    intr = _depth_intrinsics(intrinsics, fx, fy, cx, cy)
    reading = (
        {} if bag else {"intrinsics": intr, "depth_scale": depth_scale, "max_depth": max_depth}
    )
    monitor = Monitor(
        reference=_sequence_reference(reference), decimate=decimate, **reading, **options
    )
    bag_source = (
        open_frames(
            source, topic=topic, info_topic=info_topic, depth_scale=depth_scale, max_depth=max_depth
        )
        if bag
        else None
    )
    try:
        sinks = _sinks(out, full, checkpoint_s, rerun_file, ros_out)
    except BaseException:
        if bag_source is not None:
            bag_source.close()
        raise
    try:
        frames = (
            bag_frames(bag_source, realtime=realtime, max_frames=max_frames)
            if bag
            else folder_frames(source, idle_exit=idle_exit, max_frames=max_frames)
        )
        with point_budget(max_points or DEFAULT_MAX_POINTS):
            latencies, stopped = _loop(monitor, frames, sinks, quiet)
    finally:  # what was recorded is closed whole, whatever ended the watch
        if bag_source is not None:
            bag_source.close()
        seq = monitor.summary()
        for sink in sinks:
            sink.close(seq)
    if not quiet:
        med = (
            f"; median update {sorted(latencies)[len(latencies) // 2]:.0f} ms" if latencies else ""
        )
        click.echo(
            f"{len(seq.frames)} frame(s) watched{' (stopped)' if stopped else ''}; {_events_line(seq)}{med}"
        )
        for sink in sinks:
            click.echo(sink.wrote())


def _sinks(out, full, checkpoint_s, rerun_file, ros_out) -> list:
    """The sinks asked for (:class:`~curvskel.live.Recorder`, :class:`~curvskel.live.RerunSink`,
    :class:`~curvskel.live.RosBagSink`); those made before one that fails are abandoned."""
    sinks: list = []
    try:
        if out is not None:
            from .live import Recorder

            sinks.append(
                Recorder(
                    out,
                    full=full,
                    **({} if checkpoint_s is None else {"checkpoint_s": checkpoint_s}),
                )
            )
        if rerun_file is not None:
            from .live import RerunSink

            sinks.append(RerunSink(rerun_file))
        if ros_out is not None:
            from .live import RosBagSink

            sinks.append(RosBagSink(ros_out))
    except BaseException:
        for sink in sinks:
            sink.abandon()
        raise
    return sinks


def _loop(monitor, frames, sinks, quiet):
    """Every frame of ``frames`` through the monitor and the sinks; (latencies, stopped by Ctrl-C)."""
    from .errors import CloudFormatError

    latencies = []
    try:
        for label, frame in frames:
            try:
                update = monitor.update(frame, label=label)
            except CloudFormatError as exc:  # a torn or corrupt file: said, and the watch goes on
                if not quiet:
                    click.echo(f"curvskel: warning: frame {label} skipped: {exc}", err=True)
                continue
            latencies.append(update.latency_ms)
            for sink in sinks:
                sink.frame(update, monitor)
            if not quiet:
                for event in update.events:
                    click.echo(_event_line(event, monitor, update))
    except (
        KeyboardInterrupt
    ):  # Ctrl-C (or SIGTERM) is how a watch ends: everything recorded is closed whole
        return latencies, True
    return latencies, False


def _event_line(event, monitor, update) -> str:
    f = monitor.frames[event.frame]
    stamp = "" if f.stamp is None else f", t={f.stamp:.3f} s"
    what = ""
    if event.kind == "onset":
        what = (
            f": {f.n_deformations} deformation(s), deepest {1e3 * f.max_depth:.1f} mm"
            if (monitor.parameters.get("units") or "m") == "m"
            else f": {f.n_deformations} deformation(s)"
        )
    later = event.decided_at - event.frame
    return (
        f"frame {event.frame} ({f.label}{stamp}): contact {event.kind}{what} (decided {later} frame(s) later, "
        f"update {update.latency_ms:.0f} ms)"
    )
