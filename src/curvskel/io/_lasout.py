"""The result of an analysis as a LAS / LAZ file, for survey tools (CloudCompare, PDAL, QGIS ...).

Written beside ``analysis.json`` / ``points.npz`` / ``points.ply`` by
``curvskel analyze --las`` (the default for LAS, LAZ and E57 input), by
``curvskel batch`` and by a tiled run (:mod:`curvskel.tiles`). The file is an
addition to the output contract: the three other files are the same with or
without it.

A cloud read from a LAS/LAZ file gets a **copy of that file** with the result
added (:func:`copy_las`): the input's header deep-copied (LAS version, point
format, scales, offsets, every VLR and EVLR, the CRS among them), every input
dimension as the file holds it (point source, scan angle, user data, the
input's own extra bytes ...), and the result in extra-bytes dimensions. The
input is read chunk by chunk beside the output, so the copy holds one chunk.
Any other cloud gets a new LAS 1.4 file (:func:`curvskel.io._survey.write_las`).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ._atomic import atomic_write

__all__ = [
    "LAS_RESULT_DIMENSIONS",
    "LAS_RESULT_TYPES",
    "LAS_MEASURED_TYPES",
    "las_result_name",
    "wants_las",
    "write_las_result",
    "copy_las",
    "las_source",
    "READ_CHUNK_POINTS",
]

#: Extra-bytes dimensions of the result file: name -> what it holds.
LAS_RESULT_DIMENSIONS = {
    "deformation": "deformation id per point (int32, -1 = none), as `region` in points.npz",
    "curvature": "surface variation (float64, NaN = undefined)",
    "boundary": "1 on the boundary points of a deformation (uint8)",
    "height": "signed height above the global reference plane (float64)",
}
#: Their LAS types.
LAS_RESULT_TYPES = {
    "deformation": np.int32,
    "curvature": np.float64,
    "boundary": np.uint8,
    "height": np.float64,
}
#: What a comparison against a reference adds, when it was measured (as ``points.npz`` names them).
LAS_MEASURED_TYPES = {
    "displacement": np.float64,
    "m3c2_distance": np.float64,
    "lod95": np.float64,
    "significant": np.uint8,
}
#: Points of the LAS/LAZ input read (and of the copy written) at a time.
READ_CHUNK_POINTS = 1_000_000
_INTEGER_LAS_FIELDS = ("intensity", "classification", "return_number", "number_of_returns")


def wants_las(cloud, las: bool | None) -> bool:
    """``las`` if given, else True for a cloud read from a LAS, LAZ or E57 file."""
    if las is not None:
        return bool(las)
    return (cloud.acquisition or {}).get("format") in ("las", "laz", "e57")


def las_result_name(cloud) -> str:
    """``points.laz`` for a cloud read from LAZ, else ``points.las``."""
    return "points.laz" if (cloud.acquisition or {}).get("format") == "laz" else "points.las"


class NotTheInput(ValueError):
    """The LAS/LAZ file no longer holds the points being written (changed since it was read)."""


def las_source(cloud) -> Path | None:
    """The LAS/LAZ file ``cloud`` was read from, when it is still there with the cloud's point count
    (the points themselves are compared while copying), else None."""
    if (
        (cloud.acquisition or {}).get("format") not in ("las", "laz")
        or not cloud.source
        or cloud.organized
    ):
        return None
    p = Path(cloud.source)
    if not p.is_file():
        return None
    import laspy

    try:
        with laspy.open(os.fspath(p)) as reader:
            n = int(reader.header.point_count)
    except Exception:  # noqa: BLE001 - not readable any more: a new file is written instead
        return None
    return p if n == len(cloud.points) else None


def copy_las(
    source,
    path,
    dims: dict,
    chunks: Iterable[dict],
    *,
    points=None,
    chunk_points: int | None = None,
) -> Path:
    """Write ``path`` as a copy of the LAS/LAZ file ``source`` with the extra-bytes dimensions ``dims``
    (name -> numpy type) added, their values taken from ``chunks``.

    ``chunks`` yields dicts of the ``dims``' values for the next points in the file's order (any
    chunk lengths). The output keeps the input's header (version, point format, scales, offsets,
    every VLR and EVLR) and every dimension as read; an input dimension named as one of ``dims``
    (a result analysed again) is replaced by the new values. LAZ for a compressed input, LAS
    otherwise (the caller names ``path``). With ``points`` (the ``(N, 3)`` coordinates of the file's
    points as :func:`curvskel.io.read_las` computes them), every chunk is checked against them
    first: :class:`NotTheInput` if the file changed. Written atomically; the input is read
    ``chunk_points`` at a time.

    Returns
    -------
    pathlib.Path
    """
    import laspy
    from laspy.vlrs.vlrlist import VLRList

    step = int(chunk_points or READ_CHUNK_POINTS)

    def write(fh):
        with laspy.open(os.fspath(source)) as reader:
            header = copy.deepcopy(reader.header)
            have = set(header.point_format.extra_dimension_names)
            again = [name for name in dims if name in have]
            if again:
                header.remove_extra_dims(again)
            header.add_extra_dims(
                [
                    laspy.ExtraBytesParams(name=name, type=dims[name], description=_describe(name))
                    for name in dims
                ]
            )
            evlrs = list(header.evlrs or [])
            header.evlrs = VLRList()
            names = [n for n in reader.header.point_format.dimension_names if n not in again]
            scale = np.asarray(reader.header.scales, dtype=np.float64)
            offset = np.asarray(reader.header.offsets, dtype=np.float64)
            n = int(reader.header.point_count)
            values = _Stream(chunks)
            with laspy.open(
                fh,
                mode="w",
                header=header,
                do_compress=bool(reader.header.are_points_compressed),
                closefd=False,
            ) as writer:
                at = 0
                for part in reader.chunk_iterator(step):
                    m = len(part)
                    if points is not None:
                        _check(part, points[at : at + m], scale, offset, source)
                    got = values.take(m)
                    rec = laspy.ScaleAwarePointRecord.zeros(m, header=header)
                    for name in names:
                        rec[name] = part[name]
                    for name in dims:
                        rec[name] = np.asarray(got[name]).astype(rec[name].dtype, copy=False)
                    writer.write_points(rec)
                    at += m
                if at != n or not values.done():
                    raise NotTheInput(
                        f"{os.fspath(source)!r} no longer holds the {n} points analysed"
                    )
                if evlrs and header.version.minor >= 4:
                    writer.write_evlrs(VLRList(evlrs))

    return atomic_write(Path(path), write)


def _describe(name: str) -> str:
    text = LAS_RESULT_DIMENSIONS.get(name, name)
    return text[:31]  # the Extra Bytes record's description holds 32 bytes


def _check(part, expected, scale, offset, source) -> None:
    for axis, raw in enumerate((part.X, part.Y, part.Z)):
        coord = np.asarray(raw, dtype=np.float64) * scale[axis] + offset[axis]
        if len(coord) != len(expected) or not np.array_equal(coord, expected[:, axis]):
            raise NotTheInput(f"{os.fspath(source)!r} no longer holds the points analysed")


class _Stream:
    """The values of ``chunks`` (dicts of equal-length arrays) taken ``m`` points at a time."""

    def __init__(self, chunks):
        self.it = iter(chunks)
        self.pending: dict | None = None

    def _next(self) -> bool:
        for part in self.it:
            if len(next(iter(part.values()))):
                self.pending = part
                return True
        return False

    def take(self, m: int) -> dict:
        parts, have = [], 0
        while have < m:
            if self.pending is None and not self._next():
                raise NotTheInput(
                    f"the result holds fewer points than the LAS/LAZ file ({have} of a chunk of {m})"
                )
            assert self.pending is not None  # _next() found a part
            need = m - have
            n = len(next(iter(self.pending.values())))
            head = {k: np.asarray(v)[:need] for k, v in self.pending.items()}
            self.pending = (
                {k: np.asarray(v)[need:] for k, v in self.pending.items()} if n > need else None
            )
            parts.append(head)
            have += min(n, need)
        if len(parts) == 1:
            return parts[0]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    def done(self) -> bool:
        return self.pending is None and not self._next()


def result_values(analysis) -> dict:
    """The result's LAS dimensions of ``analysis`` (``LAS_RESULT_TYPES`` and the measured
    ``LAS_MEASURED_TYPES`` it has), name -> per-point array."""
    values = {
        "deformation": analysis.region,
        "curvature": analysis.curvature.curvature,
        "boundary": analysis.boundary,
        "height": analysis.height,
    }
    if analysis.displacement is not None:
        values["displacement"] = analysis.displacement
    fields = analysis.cloud.fields
    values.update(
        {name: fields[name] for name in ("m3c2_distance", "lod95", "significant") if name in fields}
    )
    return values


def write_las_result(analysis, out_dir) -> Path:
    """Write the analysed cloud with its result dimensions as ``out_dir/points.las`` (or ``.laz``).

    A cloud read from a LAS/LAZ file that still holds its points gets a
    copy of that file (:func:`copy_las`): its header, VLRs (the CRS),
    point format and every dimension kept as read. Any other cloud gets
    LAS 1.4 (point format 7 with colour, else 6): coordinates in 0.1 mm
    steps (:func:`curvskel.io._survey.las_scale_offset`), its intensity,
    classification, returns, GPS time and RGB carried over, invalid pixels of
    an organized cloud (LAS has no invalid point) left out. The result is
    in the extra-bytes dimensions of ``LAS_RESULT_DIMENSIONS`` (and, against
    a reference, ``displacement`` and the M3C2 fields). Written atomically.

    Returns
    -------
    pathlib.Path
    """
    from ._survey import las_scale_offset, write_las

    cloud = analysis.cloud
    values = result_values(analysis)
    types = {**LAS_RESULT_TYPES, **LAS_MEASURED_TYPES}
    path = Path(out_dir) / las_result_name(cloud)
    source = las_source(cloud)
    if source is not None:
        try:
            return copy_las(
                source, path, {name: types[name] for name in values}, [values], points=cloud.points
            )
        except NotTheInput:
            pass  # the file changed since it was read: a new file of what the cloud holds
    scale, offset = las_scale_offset(cloud.points, cloud.acquisition)
    fields = {}
    extra: dict[str, np.ndarray] = {}
    for name, v in cloud.fields.items():
        v = np.asarray(v)
        if v.ndim != 1 or name in values:
            continue
        if name in ("red", "green", "blue") or (
            name in _INTEGER_LAS_FIELDS and v.dtype.kind in "ui"
        ):
            fields[name] = v
        elif name == "gps_time":
            fields[name] = v.astype(np.float64)
        elif name == "intensity":  # E57's float intensity does not fit LAS's uint16
            extra["scan_intensity"] = v.astype(np.float64)
    extra.update({name: np.asarray(v).astype(types[name]) for name, v in values.items()})
    return write_las(path, cloud.points, fields, scale=scale, offset=offset, extra=extra)
