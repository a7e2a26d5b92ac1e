"""Writing an :class:`~curvskel.core.pipeline.Analysis` to a folder, whole or not at all.

A result is built in a staging folder inside the output folder and moved in
whole, replacing the whole earlier result (:class:`curvskel.io._atomic.StagedResult`).
The folder receives three files (the output contract, documented in the README):

``analysis.json``
    Version, input description, every parameter used, thresholds,
    histogram, and the list of deformations with their paths and descriptors.
``points.npz``
    Per-point arrays aligned with the input order (organized clouds:
    row-major pixel index, invalid pixels kept as NaN / -1).
``points.ply``
    The valid points with the same per-point fields as ``scalar_<name>``
    vertex properties (CloudCompare's scalar fields), ``scalar_index`` their
    row in ``points.npz``, and the input's own vertex properties.
"""

from __future__ import annotations

import errno
import json
import shutil
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ..errors import OutputError
from ._atomic import RESULT_NAMES, SPACE_ERRNOS, StagedResult, atomic_write, folder_bytes, hold
from ._tables import csv_text, unit_headers

__all__ = [
    "write_results",
    "write_result_files",
    "write_sequence_results",
    "write_text_atomic",
    "write_into",
    "csv_text",
    "point_fields",
    "ply_fields",
    "json_ready",
    "staged",
    "held",
    "output_errors",
    "space_message",
    "OUTPUT_FILES",
    "RESULT_NAMES",
    "PLY_PLAIN",
    "MEASURED_FIELDS",
    "LEAN_LENGTH_TOLERANCE",
    "unit_headers",
    "SEQUENCE_CSV_UNITS",
    "SEQUENCE_CSV_DTYPES",
]

OUTPUT_FILES = ("analysis.json", "points.npz", "points.ply")


def point_fields(analysis) -> dict[str, np.ndarray]:
    """The per-point arrays of ``points.npz`` / ``points.ply``."""
    f = analysis.curvature
    return {
        "valid": analysis.cloud.valid.copy(),
        "curvature": f.curvature,
        "normals": f.normals,
        "eigenvalues": f.eigenvalues,
        "level": analysis.levels,
        "region": analysis.region,
        "boundary": analysis.boundary,
        "height": analysis.height,
        **({} if analysis.displacement is None else {"displacement": analysis.displacement}),
        # the scene's surface per point (-1: outliers, borders between surfaces, invalid)
        **({} if getattr(analysis, "surface", None) is None else {"surface": analysis.surface}),
        # the paper mode's level-curve clusters (Analysis.level_clusters)
        **(
            {}
            if getattr(analysis, "level_clusters", None) is None
            else {"level_cluster": analysis.level_clusters.labels}
        ),
        # what a step before the analysis measured per point (M3C2, curvskel.nominal)
        **{k: analysis.cloud.fields[k] for k in MEASURED_FIELDS if k in analysis.cloud.fields},
    }


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def json_ready(obj):
    """``obj`` with every non-finite float replaced by None, through dicts, lists and tuples
    (tuples become lists), so that ``json.dumps(..., allow_nan=False)`` writes strict JSON."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    return obj


#: The name live/ imports (to become ``json_ready`` there).
_clean = json_ready


def analysis_json(analysis) -> str:
    """The text of ``analysis.json``."""
    return json.dumps(
        json_ready(analysis.to_dict()), default=_json_default, indent=1, allow_nan=False
    )


#: Colour properties keep their PLY names; every other per-point field is a
#: ``scalar_<name>`` property, the names CloudCompare (2.11 and later) loads
#: as scalar fields (it shows them as ``<name>``); ``nx ny nz`` are its normals.
PLY_PLAIN = ("red", "green", "blue", "alpha")
#: Per-point fields curvskel itself puts in a cloud before analysing it
#: (:func:`curvskel.nominal.analyze_against` with ``distance="m3c2"``): written
#: with curvskel's own fields, not as the input's.
MEASURED_FIELDS = ("m3c2_distance", "lod95", "significant")
#: Lean per-point arrays (sequence frames): a length array is stored as
#: float32 only when that moves no value by more than this fraction of the
#: neighbourhood radius (far below any noise a scanner or camera has).
LEAN_LENGTH_TOLERANCE = 1e-4
_LENGTHS = ("points", "height", "displacement")
_UNITLESS = ("curvature", "normals", "eigenvalues")  # float32 keeps 7 significant digits of each


def _lean(arrays: dict, reach: float) -> dict:
    out = dict(arrays)
    for name in _UNITLESS + _LENGTHS:
        a = out.get(name)
        if a is None or a.dtype != np.float64:
            continue
        single = a.astype(np.float32)
        if name in _LENGTHS:
            with np.errstate(invalid="ignore"):
                err = np.abs(single.astype(np.float64) - a)
            worst = float(np.nanmax(err)) if np.isfinite(err).any() else 0.0
            if not worst <= LEAN_LENGTH_TOLERANCE * reach:
                continue
        out[name] = single
    return out


def ply_fields(analysis, fields: dict) -> dict[str, np.ndarray]:
    """The vertex properties of ``points.ply``: curvskel's fields, then the input's own.

    Ours are ``scalar_<name>`` (``normals`` as ``nx ny nz``); the input's
    vertex properties (``label``, ``intensity`` ...) are kept, colour under
    its own name, others as ``scalar_<name>`` (``scalar_input_<name>`` when
    the name is one of ours).
    """
    out = {
        ("normals" if k == "normals" else f"scalar_{k}"): v
        for k, v in fields.items()
        if k not in ("eigenvalues", "valid")
    }
    taken = set(out) | {"nx", "ny", "nz"}
    for name, values in analysis.cloud.fields.items():
        if name in MEASURED_FIELDS:
            continue
        key = name if name in PLY_PLAIN else f"scalar_{name}"
        if key in taken or (name in ("nx", "ny", "nz")):
            key = f"scalar_input_{name}"
        out[key] = values
    return out


def write_result_files(
    analysis,
    folder,
    *,
    extra_fields: dict | None = None,
    ply: bool = True,
    lean: bool = False,
    las: bool = False,
    outlines: bool = False,
) -> list[Path]:
    """Write ``analysis.json``, ``points.npz``, (with ``ply``) ``points.ply`` and (with ``las``)
    ``points.las`` / ``points.laz`` and (with ``outlines``) ``deformations.geojson`` and
    ``outlines.csv`` (:mod:`curvskel.core.outline`) into an existing ``folder``.

    No staging: :func:`write_results` calls this inside a staging folder. With
    ``lean``, the per-point float arrays are float32 where that is exact to
    ``LEAN_LENGTH_TOLERANCE`` of the neighbourhood radius (unitless arrays
    always: their float32 rounding, 6e-8 relative, is below any threshold's
    resolution).
    """
    from . import write_ply

    folder = Path(folder)
    (folder / "analysis.json").write_text(analysis_json(analysis), encoding="utf-8")
    fields = point_fields(analysis)
    fields.update(extra_fields or {})
    arrays = {"points": analysis.cloud.points, **fields}
    if lean:
        arrays = _lean(arrays, float(analysis.parameters["neighborhood"]["reach"]))
    extra: dict = {}
    if analysis.cloud.shape is not None:
        extra["shape"] = np.array(analysis.cloud.shape)
    np.savez_compressed(folder / "points.npz", **arrays, **extra)
    written = [folder / "analysis.json", folder / "points.npz"]
    if ply:
        # invalid pixels (NaN) are not points: CloudCompare would put them at the origin.
        # scalar_index is each point's row in points.npz (the pixel, for organized clouds)
        cloud = analysis.cloud
        keep = cloud.valid & np.isfinite(cloud.points).all(axis=1)
        props = ply_fields(analysis, fields)
        if analysis.cloud.shape is not None or not keep.all():
            props = {
                "scalar_index": np.flatnonzero(keep).astype(np.int32),
                **{k: np.asarray(v)[keep] for k, v in props.items()},
            }
        write_ply(
            folder / "points.ply",
            cloud.points[keep],
            props,
            comments=(f"curvskel {analysis.parameters['curvskel_version']}",),
        )
        written.append(folder / "points.ply")
    if las:
        from ._lasout import write_las_result

        written.append(write_las_result(analysis, folder))
    if outlines:  # deformations.geojson and outlines.csv (curvskel.core.outline traces them)
        from ..core.outline import outlines as trace
        from ._outlines import outlines_csv, outlines_geojson

        found = trace(analysis)
        (folder / "deformations.geojson").write_text(
            outlines_geojson(analysis, found), encoding="utf-8"
        )
        (folder / "outlines.csv").write_text(outlines_csv(analysis, found), encoding="utf-8")
        written += [folder / "deformations.geojson", folder / "outlines.csv"]
    return written


def _check_folder(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise OutputError(f"--out {str(out)!r} is an existing file; give a folder path")


def staged(out, *, adopt=None) -> StagedResult:
    """A :class:`StagedResult` for ``out`` (taking over ``adopt``, a dead run's staging folder), with
    OutputError for a bad folder or one another writer holds."""
    out = Path(out)
    _check_folder(out)
    try:
        return StagedResult(out, adopt=adopt)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(
            f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}"
        ) from exc


def held(out):
    """The lock on result folder ``out`` (:func:`curvskel.io._atomic.hold`), with OutputError for a
    bad folder or one another writer holds."""
    out = Path(out)
    _check_folder(out)
    try:
        return hold(out)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError(
            f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}"
        ) from exc


def _mb(n: float) -> str:
    return f"{n / 1e9:.2f} GB" if n >= 1e9 else f"{n / 1e6:.1f} MB"


_SPACE_CAUSES: dict[int | None, str] = {
    errno.ENOSPC: "its file system is full",
    errno.EDQUOT: "the disk quota is used up",
    errno.EFBIG: "a file reached the file-size limit (ulimit -f) or the file system's largest file",
}


def space_message(exc: OSError, out, *, kept=None, needed: float | None = None) -> str:
    """One line for a full disk, quota or file-size limit: how much space there is, and what to do."""
    out = Path(out)
    try:
        free = f"{_mb(shutil.disk_usage(out if out.exists() else out.parent).free)} free there"
    except OSError:
        free = "free space unknown"
    cause = _SPACE_CAUSES.get(exc.errno, exc.strerror or str(exc))
    more = f", about {_mb(needed)} more needed to finish" if needed else ""
    head = f"cannot write results into {str(out)!r}: {exc.strerror or exc} ({cause}; {free}{more})"
    if kept is not None:
        return (
            f"{head}; the work done ({_mb(folder_bytes(kept))}) is kept in {str(kept)!r}: free some space "
            "and run the same command with --resume"
        )
    return f"{head}; nothing in it was changed: free some space and run again"


@contextmanager
def output_errors(out, *, keep: StagedResult | None = None, needed=None):
    """Turn an ``OSError`` while writing into ``out`` into an :class:`OutputError` naming the folder.

    A full disk, quota or file-size limit (``SPACE_ERRNOS``) says how much space there is; with
    ``keep`` (a resumable run's staging), that staging is kept for ``--resume`` and the message says
    so (``needed()``: the bytes the rest of the run needs, if known).
    """
    try:
        yield
    except OutputError:
        raise
    except OSError as exc:
        if exc.errno in SPACE_ERRNOS:
            if keep is not None:
                keep.keep = True
            err = OutputError(
                space_message(
                    exc,
                    out,
                    kept=None if keep is None else keep.path,
                    needed=needed() if needed is not None else None,
                )
            )
            err.errno = exc.errno
            raise err from exc
        raise OutputError(f"cannot write results into {str(out)!r}: {exc.strerror or exc}") from exc


def write_results(
    analysis, out_dir, *, extra_fields: dict | None = None, ply: bool = True, las: bool = False
) -> list[Path]:
    """Write ``analysis.json``, ``points.npz`` and ``points.ply`` into ``out_dir``, replacing any earlier result.

    Everything is first written to a staging folder ``out_dir/.curvskel-tmp-*``
    and moved in only when complete, so an error, Ctrl-C or a kill never
    leaves a half-written result; an earlier result in the folder (any of
    ``RESULT_NAMES``, ``report.html`` included) stays whole until the new one
    replaces it whole. The folder is locked while the result is staged and
    committed; a commit a killed run left half done is finished first, and
    the unfinished staging folders of killed runs are removed once the new
    result replaces what they would have given.

    Parameters
    ----------
    analysis : Analysis
    out_dir : str or os.PathLike
    extra_fields : dict of str to (N,) ndarray, optional
        More per-point arrays for ``points.npz`` and ``points.ply`` (e.g. the
        displacement from a sequence's reference frame).
    ply : bool, optional
        Write ``points.ply`` (default).
    las : bool, optional
        Also write ``points.las`` (``points.laz`` for a cloud read from LAZ),
        see :func:`curvskel.io._lasout.write_las_result` (needs ``curvskel[survey]``).

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    OutputError
        If ``out_dir`` is an existing file or cannot be created / written.
    """
    stage = staged(out_dir)
    with output_errors(out_dir), stage:
        names = [
            p.name
            for p in write_result_files(
                analysis, stage.path, extra_fields=extra_fields, ply=ply, las=las
            )
        ]
    return [Path(out_dir) / n for n in names]


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, lambda fh: fh.write(text), text=True)
    except OSError as exc:
        raise OutputError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from exc
    return path


def write_into(out, name: str, text: str) -> Path:
    """Add one file to result folder ``out`` (``evaluation.json``) atomically, with its lock held."""
    lock = held(out)
    try:
        return write_text_atomic(Path(out) / name, text)
    finally:
        lock.release()


#: The length dimension of sequence.csv's columns (1 length, 2 area, 3 volume).
SEQUENCE_CSV_UNITS = {
    "depth": 1,
    "area": 2,
    "volume": 3,
    "mean_path_length": 1,
    "centroid_x": 1,
    "centroid_y": 1,
    "centroid_z": 1,
    "displacement_min": 1,
    "displacement_max": 1,
    "displacement_rms": 1,
    "contact_area": 2,
    "contact_area_error": 2,
    "indentation": 1,
    "indentation_error": 1,
    "indenter_size": 1,
    "indenter_size_error": 1,
}
#: Integer columns of sequence.csv that are empty on rows of frames without a
#: deformation: read them with ``pandas.read_csv(..., dtype=SEQUENCE_CSV_DTYPES)``
#: (also in sequence.json as ``csv_dtypes``) to keep them integers.
SEQUENCE_CSV_DTYPES = {
    "frame": "Int64",
    "n_deformations": "Int64",
    "n_boundary_frame": "Int64",
    "track": "Int64",
    "deformation": "Int64",
    "n_points": "Int64",
    "n_boundary": "Int64",
    "homogeneous": "boolean",
}


def sequence_csv_headers(units: str) -> dict[str, str]:
    return {
        **unit_headers(SEQUENCE_CSV_UNITS, units),
        "stamp": "stamp_s",
        "force": "force_n",
        "force_error": "force_error_n",
        "modulus": "modulus_pa",
        "modulus_error": "modulus_error_pa",
    }


def write_sequence_results(sequence, out_dir) -> list[Path]:
    """Write ``sequence.json`` and the tidy ``sequence.csv`` (one row per frame and deformation)."""
    out = Path(out_dir)
    _check_folder(out)
    units = sequence.parameters.get("units") or "m"
    headers = sequence_csv_headers(units)
    doc = sequence.to_dict()
    doc["csv_dtypes"] = {headers.get(k, k): v for k, v in SEQUENCE_CSV_DTYPES.items()}
    text = json.dumps(json_ready(doc), default=_json_default, indent=1, allow_nan=False)
    return [
        write_text_atomic(out / "sequence.json", text),
        write_text_atomic(
            out / "sequence.csv", csv_text(json_ready(sequence.rows()), headers=headers)
        ),
    ]
