"""``curvskel sequence SOURCE``: a sequence of frames (a folder, a glob, a ROS / RealSense bag)
into a result folder, resumable, on Dask with ``--workers`` / ``--scheduler``.

Click only; :mod:`curvskel.sequence` is imported when the command runs.
"""

from __future__ import annotations

import json
import os
from contextlib import nullcontext
from pathlib import Path

import click

from ._cli_contact import _contact_options
from ._cli_options import (
    _analysis_options,
    _camera_options,
    _check_out,
    _depth_intrinsics,
    _fail,
    _frame_bound,
    _quiet_option,
    _verbose_option,
)
from ._cli_reference import _events_line, _sequence_reference
from ._cli_report import _stage_report
from ._cli_watch import _gate_option, _rerun_option, rerun_observer

__all__ = ["sequence_command", "_run_sequence"]


@click.command("sequence")
@click.argument("source")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    required=True,
    help="Folder for sequence.json, sequence.csv and frames/NNNN/ results.",
)
@click.option(
    "--topic",
    default=None,
    help="ROS bags: the depth image (16UC1 mm, 32FC1 m; raw or compressedDepth) or "
    "PointCloud2 topic to analyse.",
)
@click.option(
    "--info-topic",
    default=None,
    help="ROS bags: the CameraInfo topic of a depth image topic (default: the camera_info beside it).",
)
@click.option(
    "--start",
    default=None,
    help="First frame: an index (10) or seconds after the first message (2.5s).",
)
@click.option("--end", default=None, help="Stop before this frame: an index or seconds (e.g. 8s).")
@click.option(
    "--every",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Keep every Nth frame.",
)
@click.option(
    "--reference",
    default=None,
    help="Reference (undeformed) frame: 'first' or a frame index; adds per-point displacement.",
)
@click.option("--per-frame-scale", is_flag=True, help="Choose the automatic radius on every frame.")
@click.option("--no-frames", is_flag=True, help="Do not write the per-frame result folders.")
@click.option(
    "--ply",
    is_flag=True,
    help="Also write each frame's points.ply (off by default: the frames' "
    "points.npz hold the same fields).",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Continue the interrupted run in --out (Ctrl-C or killed) with the same options.",
)
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option(
    "--format",
    "fmt",
    default=None,
    help="File format of the frames when the extension does not say (ply, pcd, xyz, npy, depth).",
)
@click.option("--json", "as_json", is_flag=True, help="Print sequence.json's summary on stdout.")
@_quiet_option("No progress display, notes, warnings or summary.")
@_verbose_option
@click.option(
    "--report",
    "with_report",
    is_flag=True,
    help="Also write sequence_report.html (needs curvskel[report]).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=None,
    help="Analyse the frames as tasks on this many local Dask worker processes, once the reference "
    "and the scale are fixed (needs curvskel[dask]); the results are the serial run's.",
)
@click.option(
    "--scheduler", default=None, help="The same on a running Dask scheduler (tcp://host:8786)."
)
@click.option(
    "--budget-ms",
    type=float,
    default=None,
    help="Time budget per frame (ms): the finest --decimate whose frames take at most this, timed "
    "on the first frames, is used (organized frames); recorded in sequence.json.",
)
@_rerun_option
@_gate_option
@_camera_options
@_analysis_options
@_contact_options
def sequence_command(
    source,
    out,
    topic,
    info_topic,
    start,
    end,
    every,
    reference,
    per_frame_scale,
    no_frames,
    ply,
    resume,
    units,
    fmt,
    as_json,
    quiet,
    with_report,
    workers,
    scheduler,
    budget_ms,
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
    """Analyse a sequence of frames: a folder, a glob such as 'frames/*.pcd', or a ROS / RealSense bag.

    A bag is a ROS 1 or RealSense .bag file, a ROS 2 .db3 or .mcap file (with
    or without metadata.yaml, as the RealSense SDK writes them) or a ROS 2 bag
    folder; name the depth image or PointCloud2 topic with --topic (the error
    lists them without it). The result is moved into --out only when every
    frame is done; a frame that cannot be read is skipped and listed in
    sequence.json with its error.
    """
    from .io import DEFAULT_MAX_POINTS, point_budget
    from .io.frames import open_frames

    first, start_time = _frame_bound(start, "start")
    stop, end_time = _frame_bound(end, "end")
    _check_out(out, [_glob_root(source)])
    intr = _depth_intrinsics(intrinsics, fx, fy, cx, cy)
    frames = open_frames(
        source,
        topic=topic,
        info_topic=info_topic,
        intrinsics=intr,
        depth_scale=depth_scale,
        max_depth=max_depth,
        start=first,
        end=stop,
        every=every,
        start_time=start_time,
        end_time=end_time,
        units=units,
        format=fmt,
    )
    options["decimate"], rerun_file = decimate, options.pop("rerun_file")
    if budget_ms is not None:
        if decimate != 1:
            _fail("give --budget-ms (the decimation is then chosen) or --decimate, not both")
        if resume:
            _fail(
                "--budget-ms cannot resume a run: the frames are timed anew and could pick another "
                "decimation; run again without --resume"
            )
        options["budget_ms"] = budget_ms
    reference = _sequence_reference(reference)
    # what a --resume must match: everything that changes a frame's result or which frames there are
    record = {
        "source": str(Path(source).resolve()) if Path(source).exists() else source,
        "topic": topic,
        "info_topic": info_topic,
        "start": start,
        "end": end,
        "every": every,
        "reference": reference,
        "per_frame_scale": per_frame_scale,
        "no_frames": no_frames,
        "ply": ply,
        "units": units,
        "format": fmt,
        "intrinsics": intr,
        "depth_scale": depth_scale,
        "max_depth": max_depth,
        "max_points": max_points,
        "options": options,
    }
    if workers is not None and scheduler is not None:
        _fail("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
    from .sequence import dask_client

    # the frames are read as they are analysed
    with (
        frames,
        point_budget(max_points or DEFAULT_MAX_POINTS),
        rerun_observer(rerun_file, resume) as observer,
    ):
        parallel = workers is not None or scheduler is not None
        with (
            dask_client(None, scheduler, workers, len(frames))
            if parallel
            else nullcontext() as client
        ):
            seq = _run_sequence(
                frames,
                out,
                reference=reference,
                per_frame_scale=per_frame_scale,
                no_frames=no_frames,
                quiet=quiet or as_json,
                options={**options, "client": client} if parallel else options,
                ply=ply,
                resume=resume,
                record=record,
                with_report=with_report,
                observer=observer,
            )
    if as_json:
        doc = seq.to_dict()
        for f in doc["frames"]:
            f.pop("deformations")
        from .io.output import json_ready

        click.echo(json.dumps(json_ready(doc), indent=1, default=str))


def _glob_root(source: str) -> str:
    """The folder a frames glob starts in (the source itself without a wildcard)."""
    text = str(source)
    cut = min((i for i, ch in enumerate(text) if ch in "*?["), default=None)
    if cut is None:
        return text
    head = text[:cut]
    return head if head.endswith(("/", os.sep)) or not head else str(Path(head).parent)


def _run_sequence(frames, out, *, quiet=False, with_report=False, **options):
    """:func:`curvskel.sequence.run_sequence`, then its summary on stdout unless ``quiet``."""
    from .sequence import run_sequence

    seq, report = run_sequence(
        frames, out, stage_report=_stage_report if with_report else None, **options
    )
    if not quiet:
        click.echo(
            f"{len(seq.frames)} of {len(frames)} frames analysed"
            + (f" ({len(seq.skipped)} unreadable, skipped)" if seq.skipped else "")
            + f"; {_events_line(seq)}; {len(seq.tracks)} tracked deformation(s)"
        )
        budget = seq.parameters.get("budget")
        if budget:
            click.echo(
                f"frame budget {budget['budget_ms']:g} ms: decimation {budget['decimate']} "
                f"(median {budget['median_ms'][str(budget['decimate'])]:g} ms a frame on the first frames"
                f"{'' if budget['met'] else ', over the budget'})"
            )
        for name in ("sequence.json", "sequence.csv") + (
            (report.name,) if report is not None else ()
        ):
            click.echo(f"wrote {out / name}")
    return seq
