"""The options the ``curvskel`` commands share, and how a bad one is reported (click only).

Imported by :mod:`curvskel.cli` alone; like it, this module loads nothing
heavy at import (``curvskel --version`` stays fast).
"""

from __future__ import annotations

import json
import math
import sys
from contextlib import contextmanager
from pathlib import Path

import click

from .core.defaults import (
    FOOTPRINT_FRACTION,
    HISTOGRAM_BINS,
    METHODS,
    MIN_REGION_POINTS,
    N_LEVELS,
    N_PATHS,
)

#: Exit status for a bad input or argument (a message, no traceback).
EXIT_USAGE = 2


#: Exit status after a Ctrl-C (128 + SIGINT) and after SIGTERM (128 + 15).
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143

#: Peak bytes an analysis allocates per valid point (tracemalloc, 40 k and 160 k points of a
#: dented sheet, default options: 280 and 250 B, rounded up); the estimate a MemoryError's message gives.
BYTES_PER_POINT = 300


def memory_message(n_points: int | None) -> str:
    """The one line for a MemoryError: how many points, about how much memory, and what to do."""
    if n_points is None:
        return "not enough memory for this run; use --decimate N or, for a survey, --tile SIZE"
    need = n_points * BYTES_PER_POINT
    size = f"{need / 1e9:.1f} GB" if need >= 1e8 else f"{need / 1e6:.0f} MB"
    return f"not enough memory for {n_points:,} points (needs about {size}); use --decimate N or --tile SIZE"


@contextmanager
def _enough_memory(n_points: int):
    """A MemoryError inside becomes the one-line error of :func:`memory_message`."""
    from .errors import CurvskelError

    try:
        yield
    except MemoryError:
        raise CurvskelError(memory_message(n_points)) from None


def _last_resort(exc: Exception) -> int:
    """An error no earlier handler took: a Ctrl-C or SIGTERM a library wrapped (numba's callbacks),
    a MemoryError or an OSError (a path the system refuses: a name over its limit ...) as one line;
    anything else is a bug and keeps its traceback."""
    from ._terminal import interrupted_by
    from .errors import one_line

    if interrupted_by(exc) is not None:
        return _interrupted(exc)
    if isinstance(exc, MemoryError):
        click.echo(f"curvskel: error: {memory_message(None)}", err=True)
    elif isinstance(exc, OSError):
        where = f"{exc.filename!r}: " if exc.filename else ""
        click.echo(f"curvskel: error: {where}{one_line(exc.strerror or exc)}", err=True)
    else:
        raise exc
    return EXIT_USAGE


def _interrupted(exc) -> int:
    """The note and exit status of a Ctrl-C (130) or SIGTERM (143), found in ``exc``'s chain."""
    from ._terminal import Terminated, interrupted_by

    if isinstance(interrupted_by(exc), Terminated):
        click.echo("curvskel: terminated (SIGTERM); no partial output was written", err=True)
        return EXIT_TERMINATED
    click.echo("curvskel: interrupted; no partial output was written", err=True)
    return EXIT_INTERRUPTED


def _fail(message: str) -> None:
    click.echo(f"curvskel: error: {message}", err=True)
    sys.exit(EXIT_USAGE)


def _check_out(out, inputs) -> None:
    """Refuse an --out whose result would replace one of the inputs."""
    from .io import replaced_inputs

    clash = replaced_inputs(out, inputs) if out is not None else None
    if clash:
        _fail(
            f"--out {str(out)!r} would replace the input {clash[0]!r} (a new result replaces the "
            f"earlier one's {clash[1]}); choose another output folder"
        )


class _WindowType(click.ParamType):
    name = "N|auto"

    def convert(self, value, param, ctx):
        if isinstance(value, int) or value == "auto":
            return value
        try:
            return int(value)
        except ValueError:
            self.fail(f"expected an odd number of pixels or 'auto'; got {value!r}", param, ctx)


_WINDOW = _WindowType()


class _VectorType(click.ParamType):
    """``X,Y,Z``: three comma-separated numbers."""

    name = "X,Y,Z"

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        try:
            v = tuple(float(t) for t in str(value).split(","))
        except ValueError:
            v = ()
        if len(v) != 3 or not all(math.isfinite(t) for t in v):
            self.fail(f"expected three comma-separated numbers X,Y,Z; got {value!r}", param, ctx)
        return v


class _SurfaceType(click.ParamType):
    """--surface: a choice kept as the API's string, or ``mask:FILE`` read as a boolean array."""

    name = "SURFACE"

    def convert(self, value, param, ctx):
        if not isinstance(value, str) or not value.lower().startswith("mask:"):
            return value
        import numpy as np

        path = value[5:]
        try:
            mask = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            self.fail(
                f"mask:FILE must be a .npy file of booleans, one per point; {path!r}: {exc}",
                param,
                ctx,
            )
        if mask.dtype != bool:
            self.fail(
                f"mask:FILE must hold booleans (one per point); {path!r} holds {mask.dtype}",
                param,
                ctx,
            )
        return mask.reshape(-1)


_method_option = click.option(
    "--method",
    type=click.Choice(METHODS),
    default="default",
    show_default=True,
    help="'default': ours; 'paper': the paper's algorithm as written (Otsu regions, boundary "
    "where c = epsilon, gradient paths, curvature slope, boundary-growth onset).",
)


def _analysis_options(f):
    opts = [
        _method_option,
        click.option(
            "--k",
            "k",
            type=int,
            default=None,
            help="k nearest neighbours (the point itself counts).",
        ),
        click.option(
            "--radius",
            type=float,
            default=None,
            help="Fixed neighbourhood radius, in the cloud's units.",
        ),
        click.option(
            "--window",
            type=_WINDOW,
            default=None,
            help="Odd pixel window, or 'auto' for the window spanning the automatic radius "
            "(organized clouds only; the fast path for depth frames).",
        ),
        click.option(
            "--seed-threshold",
            type=float,
            default=None,
            help="Curvature a critical point must reach (default: max of Otsu and the noise rule).",
        ),
        click.option(
            "--boundary-threshold",
            type=float,
            default=None,
            help="Curvature down to which regions grow (default: the noise floor).",
        ),
        click.option(
            "--bins", type=int, default=HISTOGRAM_BINS, show_default=True, help="Histogram bins."
        ),
        click.option(
            "--levels",
            "n_levels",
            type=int,
            default=N_LEVELS,
            show_default=True,
            help="Curvature levels, the flat one included.",
        ),
        click.option(
            "--n-paths",
            type=int,
            default=N_PATHS,
            show_default=True,
            help="Skeleton paths per deformation.",
        ),
        click.option(
            "--min-points",
            type=int,
            default=MIN_REGION_POINTS,
            show_default=True,
            help="Smallest deformation, in points.",
        ),
        click.option(
            "--min-depth",
            type=float,
            default=None,
            help="Smallest deformation depth, in the cloud's units (default: 3 x noise).",
        ),
        click.option(
            "--footprint-fraction",
            type=float,
            default=FOOTPRINT_FRACTION,
            show_default=True,
            help="Footprint = where the surface moved by at least this fraction of the depth.",
        ),
        click.option(
            "--leaf",
            type=float,
            default=None,
            help="Octree leaf size (default: 1.25 x mean point spacing, grown until the surface "
            "is one piece).",
        ),
        click.option(
            "--surface",
            type=_SurfaceType(),
            default="all",
            show_default=True,
            help="Which surfaces of the scene to analyse: all (each large enough to hold a deformation, "
            "with its own scale and thresholds), largest, at:X,Y,Z, pixel:U,V (column, row), "
            "box:X0,Y0,Z0,X1,Y1,Z1 or mask:FILE.npy (exactly those points), whole (the cloud as one "
            "surface).",
        ),
        click.option(
            "--up",
            type=_VectorType(),
            default=None,
            help="The side of the surface that is up (dents go the other way), e.g. 0,0,1; overrides "
            "the sensor and every other orientation rule.",
        ),
        click.option(
            "--viewpoint",
            type=_VectorType(),
            default=None,
            help="The sensor position the surface was seen from (normals face it), e.g. 0,0,0.",
        ),
        click.option(
            "--octaves",
            type=int,
            default=None,
            help="Coarser curvature scales searched above the first, each twice the radius "
            "(default: 4 with the automatic scale and no reference, else 0; 0 = the paper's "
            "single scale).",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def _depth_intrinsics(intrinsics, fx, fy, cx, cy):
    """The camera of depth images from --intrinsics FILE or --fx --fy --cx --cy (None without)."""
    from .io import read_intrinsics

    pinhole = {"fx": fx, "fy": fy, "cx": cx, "cy": cy}
    if intrinsics is not None:
        if any(v is not None for v in pinhole.values()):
            _fail("give either --intrinsics FILE or --fx --fy --cx --cy, not both")
        return read_intrinsics(intrinsics)
    if any(v is not None for v in pinhole.values()):
        missing = [k for k, v in pinhole.items() if v is None]
        if missing:
            _fail(
                f"give all of --fx --fy --cx --cy for a depth image; missing {', '.join('--' + m for m in missing)}"
            )
        return pinhole
    return None


def _frame_bound(value: str | None, name: str):
    """--start/--end: a frame index ("10") or seconds after the first message ("2.5s")."""
    if value is None:
        return None, None
    text = value.strip().lower()
    try:
        if text.endswith("s"):
            return None, float(text[:-1])
        return int(text), None
    except ValueError:
        _fail(
            f"--{name} must be a frame index (e.g. 10) or seconds after the first message (e.g. 2.5s); "
            f"got {value!r}"
        )


def _quiet_option(help_text="Print nothing but errors (no notes, warnings or progress)."):
    from ._terminal import set_quiet

    return click.option("--quiet", is_flag=True, callback=set_quiet, help=help_text)


def _verbose_option(f):
    from ._terminal import set_verbose

    return click.option(
        "--verbose",
        is_flag=True,
        expose_value=False,
        callback=set_verbose,
        is_eager=True,
        help="Log each step with its timing (Python logging, logger 'curvskel').",
    )(f)


def _camera_options(f):
    opts = [
        click.option(
            "--decimate",
            type=click.IntRange(min=1),
            default=1,
            show_default=True,
            help="Organized clouds: analyse every Nth pixel of every Nth row (2: about 3 times "
            "faster, 3: about 5 times; per-point outputs are on the decimated grid).",
        ),
        click.option(
            "--intrinsics",
            type=click.Path(path_type=Path),
            default=None,
            help="Depth images: JSON or PCL XML file with fx, fy, cx, cy (and depth scale).",
        ),
        click.option("--fx", type=float, default=None),
        click.option("--fy", type=float, default=None),
        click.option("--cx", type=float, default=None),
        click.option("--cy", type=float, default=None),
        click.option(
            "--depth-scale",
            type=float,
            default=None,
            help="Raw depth units per metre, as Open3D's depth_scale: 1000 for millimetres (the "
            "default for 16-bit depth), 5000 for TUM RGB-D, 1 for metres.",
        ),
        click.option(
            "--max-depth",
            type=float,
            default=None,
            help="Range cut: points farther than this along the optical axis (metres) are dropped.",
        ),
        click.option(
            "--max-points",
            type=click.IntRange(min=1),
            default=None,
            help="Refuse a file whose header announces more points (vertices, rows, pixels) "
            "than this, before reading it [default: 200000000].",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def _nominal_options(f):
    """analyze's options against a nominal surface (curvskel.nominal)."""
    opts = [
        click.option(
            "--reference",
            "reference",
            type=click.Path(path_type=Path),
            default=None,
            help="The nominal surface: a mesh (STL, OBJ, OFF, PLY with faces; needs curvskel[nominal]) or an "
            "undeformed cloud (any readable format); the signed distance to it is the displacement.",
        ),
        click.option(
            "--align",
            is_flag=True,
            help="Register the scan to --reference first (trimmed point-to-plane ICP); results are in the "
            "reference's frame, the transform and its residual in analysis.json.",
        ),
        click.option(
            "--init",
            "init",
            type=click.Path(path_type=Path),
            default=None,
            help="First guess of the scan-to-reference transform: a 4 x 4 matrix file (text, .npy, JSON); "
            "without --align it is applied as given.",
        ),
        click.option(
            "--distance",
            type=click.Choice(["nearest", "m3c2"]),
            default="nearest",
            show_default=True,
            help="With --reference: the distance to its surface, or M3C2 between the two clouds with its "
            "95 % level of detection per point (needs curvskel[m3c2]).",
        ),
        click.option(
            "--registration-error",
            type=float,
            default=0.0,
            show_default=True,
            help="--distance m3c2: the registration error added to every LoD95, in the cloud's units.",
        ),
        click.option(
            "--reference-radius",
            type=float,
            default=None,
            help="A reference cloud's neighbourhood radius for its local surface (default: the scan's); "
            "2-3 point spacings on curved parts.",
        ),
    ]
    for opt in reversed(opts):
        f = opt(f)
    return f


def _nominal(
    reference,
    align,
    init,
    units,
    max_points,
    distance="nearest",
    registration_error=0.0,
    camera=None,
    decimate=1,
):
    """The reference (read), --align, --init and --distance of analyze, or None without --reference.
    A depth-image reference is read with the scan's camera options (``camera``, ``decimate``)."""
    if reference is None:
        if align or init is not None or distance != "nearest":
            what = "--align" if align else "--init" if init is not None else "--distance m3c2"
            _fail(f"{what} needs --reference REF (the mesh or scan to measure against)")
        return None
    from .nominal import read_reference, read_transform

    return {
        "reference": read_reference(
            reference, units=units, max_points=max_points, decimate=decimate, **(camera or {})
        ),
        "align": align,
        "init": None if init is None else read_transform(init),
        "distance": distance,
        "registration_error": registration_error,
    }


def _brief(result) -> dict:
    """The ``--json`` summary: the analysis without per-point index lists."""
    from .io.output import analysis_json

    doc = json.loads(analysis_json(result))
    doc.pop("histogram", None)
    for d in doc["deformations"]:
        d.pop("boundary_indices", None)
        # The pressure cells
        ((d.get("contact") or {}).get("pressure") or {}).pop("per_modulus", None)
        for p in d["paths"]:
            for key in ("indices", "distance", "curvature", "height"):
                p.pop(key, None)
    return doc
