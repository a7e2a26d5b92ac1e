"""``curvskel batch INPUTS --out DIR``: many clouds, sequence folders and bags, each as its own
task on Dask, a failed one recorded with its error.

Click only; :mod:`curvskel.sequence.batch` is imported when the command runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ._cli_options import (
    EXIT_INTERRUPTED,
    _analysis_options,
    _camera_options,
    _depth_intrinsics,
    _fail,
    _quiet_option,
    _verbose_option,
)
from ._cli_reference import _sequence_reference

__all__ = ["batch_command"]

#: Exit status of a batch in which some inputs failed (each recorded with its error).
EXIT_PARTIAL = 1


@click.command("batch")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    required=True,
    help="Folder for NAME/ per input, batch.csv, batch.json and tasks/.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=0),
    default=None,
    help="Local Dask worker processes [default: the CPUs, at most the inputs]; 0 = one after the "
    "other in this process, without Dask.",
)
@click.option(
    "--scheduler",
    default=None,
    help="Address of a running Dask scheduler (tcp://host:8786) instead of a local cluster; the "
    "workers must see the inputs and --out at the same paths.",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Skip inputs already done in --out with the same parameters (failed ones are retried).",
)
@click.option(
    "--las/--no-las",
    "las",
    default=None,
    help="points.las per cloud, as analyze --las [default: for LAS, LAZ and E57 input].",
)
@click.option("--format", "fmt", default=None, help="File format when the extension does not say.")
@click.option("--units", default=None, help="Length unit of the coordinates (default m).")
@click.option(
    "--reference",
    default=None,
    help="Sequence inputs: 'first', 'first:N' or a frame index, as sequence --reference.",
)
@click.option("--topic", default=None, help="Bag inputs: the depth image or PointCloud2 topic.")
@click.option("--info-topic", default=None, help="Bag inputs: the CameraInfo topic.")
@click.option(
    "--per-frame-scale",
    is_flag=True,
    help="Sequence inputs: choose the automatic radius on every frame.",
)
@_quiet_option("No progress line or summary.")
@_verbose_option
@_camera_options
@_analysis_options
def batch_command(
    inputs,
    out,
    workers,
    scheduler,
    resume,
    las,
    fmt,
    units,
    reference,
    topic,
    info_topic,
    per_frame_scale,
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
    """Analyse many inputs, each as its own task on Dask (a local cluster, or --scheduler ADDRESS).

    INPUTS are point-cloud files, sequence folders and bags; each gets
    OUT/NAME/ with the files `curvskel analyze --out` (`sequence --out`)
    writes. A failed input is recorded in batch.json and batch.csv with its
    error and does not stop the others.
    """
    from .sequence.batch import analyze_files

    if workers is not None and scheduler is not None:
        _fail("give either --workers N (a local cluster) or --scheduler ADDRESS, not both")
    reference = _sequence_reference(reference)
    read = {
        "format": fmt,
        "units": units,
        "intrinsics": _depth_intrinsics(intrinsics, fx, fy, cx, cy),
        "depth_scale": depth_scale,
        "max_depth": max_depth,
        "max_points": max_points,
        "decimate": decimate if decimate != 1 else None,
        "reference": reference,
        "topic": topic,
        "info_topic": info_topic,
        "per_frame_scale": per_frame_scale or None,
    }
    options.update({k: v for k, v in read.items() if v is not None})

    def on_done(n_done, n_total, record):
        if quiet:
            return
        what = (
            f"failed: {record['error']}"
            if record["status"] == "failed"
            else f"{record['status']}, {len(record['rows'])} deformation row(s)"
        )
        click.echo(f"batch: {n_done}/{n_total} done - {record['name']}: {what}", err=True)

    result = analyze_files(
        inputs,
        out,
        workers=workers,
        scheduler=scheduler,
        resume=resume,
        las=las,
        on_done=on_done,
        **options,
    )
    if not quiet:
        n_skip = sum(r["status"] == "skipped" for r in result.records)
        click.echo(
            f"{len(result.records)} input(s): {len(result.records) - result.n_failed - n_skip} analysed, "
            f"{n_skip} skipped (done before), {result.n_failed} failed"
        )
        for path in result.files:
            click.echo(f"wrote {path}")
    if result.interrupted:
        click.echo(
            "curvskel: interrupted; the inputs already done were kept (--resume goes on)", err=True
        )
        sys.exit(EXIT_INTERRUPTED)
    if result.n_failed:
        sys.exit(EXIT_PARTIAL)
