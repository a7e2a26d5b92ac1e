"""Per-point results of a tiled run: each tile's core points written as it finishes, assembled in survey order.

Each tile task writes the results of the points it owns (its core square)
to ``tiles/points/points_I_J.npy`` (:data:`POINT_DTYPE`: the point's
position in the survey, its coordinates, curvature, normal, eigenvalues
and height) when it finishes. Once every tile is done the client assembles
``points.npz`` (and ``points.las`` / ``points.laz`` for LAS/LAZ input) in
the survey's point order, ``ASSEMBLE_CHUNK_POINTS`` points at a time, in
two passes over the tiles' files: the first deals each tile's rows into
one bucket file per chunk of the survey's order, the second reads one
bucket at a time (and, for LAS/LAZ, the same chunk of the input), fills
the chunk and writes it. No process holds more than a tile's rows or a
chunk, whatever the survey's size.

The deformation and boundary of each point come from the deformations'
footprints and boundaries (each reported whole by the tile owning it), the
level from the plan's boundary threshold and the survey's largest
curvature (the largest of the tiles'), as :func:`curvskel.core.levels.curvature_levels`
computes them on the whole cloud.
"""

from __future__ import annotations

import os
import shutil
import time
import zipfile
from pathlib import Path

import numpy as np

from ..io._atomic import atomic_write

__all__ = [
    "POINT_DTYPE",
    "ASSEMBLE_CHUNK_POINTS",
    "POINTS_DIR",
    "write_tile_points",
    "tile_points_path",
    "assemble_points",
    "NPZ_MEMBERS",
]

#: The folder of the tiles' per-point files, inside the tiled run's work folder.
POINTS_DIR = "points"
#: Points of the survey's order filled and written at a time while assembling.
ASSEMBLE_CHUNK_POINTS = 1_000_000
#: Points of the LAS/LAZ input read at a time while assembling (laspy's chunk iterator).
READ_CHUNK_POINTS = 1_000_000
#: One row of a tile's per-point file.
POINT_DTYPE = np.dtype(
    [
        ("gid", "<i8"),
        ("xyz", "<f8", (3,)),
        ("curvature", "<f8"),
        ("normals", "<f8", (3,)),
        ("eigenvalues", "<f8", (3,)),
        ("height", "<f8"),
    ]
)
#: The measurements against a reference a tile's rows may carry (``curvskel.tiles._epochs``), as
#: ``points.npz`` arrays (the untiled run's names and dtypes) and LAS extra-bytes dimensions.
MEASURED = {"displacement": "<f8", "m3c2_distance": "<f8", "lod95": "<f8", "significant": "|b1"}
#: The arrays of a tiled run's ``points.npz`` and their dtypes and widths (those of the untiled one).
NPZ_MEMBERS = {
    "points": ("<f8", 3),
    "valid": ("|b1", 0),
    "curvature": ("<f8", 0),
    "normals": ("<f8", 3),
    "eigenvalues": ("<f8", 3),
    "level": ("<i4", 0),
    "region": ("<i4", 0),
    "boundary": ("|b1", 0),
    "height": ("<f8", 0),
}
#: Bytes copied at a time from a member's raw file into the zip archive.
_COPY_BYTES = 1 << 24


def tile_points_path(folder, i: int, j: int) -> Path:
    return Path(folder) / f"points_{i}_{j}.npy"


def point_dtype(measured=()) -> np.dtype:
    """The rows of a tile's per-point file, with the ``measured`` fields of ``MEASURED``."""
    return np.dtype(POINT_DTYPE.descr + [(name, MEASURED[name]) for name in measured])


def write_tile_points(
    folder, i: int, j: int, pts, gid, core, analysis=None, plane=None, measured=None
) -> float:
    """Write tile ``(i, j)``'s core points (``core``: a mask of the window's points) with their results
    from ``analysis`` (NaN curvature, normal and eigenvalues when the window could not be analysed,
    the height over ``plane`` then) and ``measured`` (the window's per-point measurements against a
    reference, by name: ``MEASURED``; names without values are NaN / False); returns the largest
    defined curvature among them (NaN if none)."""
    idx = np.flatnonzero(core)
    measured = dict(measured or {})
    rec = np.empty(len(idx), dtype=point_dtype(list(measured)))
    for name, values in measured.items():
        rec[name] = (
            np.asarray(values)[idx]
            if values is not None
            else (False if MEASURED[name] == "|b1" else np.nan)
        )
    rec["gid"] = gid[idx]
    rec["xyz"] = pts[idx]
    if analysis is not None:
        f = analysis.curvature
        rec["curvature"] = f.curvature[idx]
        rec["normals"] = f.normals[idx]
        rec["eigenvalues"] = f.eigenvalues[idx]
        rec["height"] = analysis.height[idx]
    else:
        for name in ("curvature", "normals", "eigenvalues"):
            rec[name] = np.nan
        rec["height"] = plane.height(pts[idx]) if plane is not None and len(idx) else np.nan
    Path(folder).mkdir(parents=True, exist_ok=True)
    atomic_write(tile_points_path(folder, i, j), lambda fh: np.save(fh, rec))
    c = rec["curvature"]
    return float(np.nanmax(c)) if np.isfinite(c).any() else float("nan")


def _bucket(folder: Path, k: int) -> Path:
    return folder / f"bucket_{k}.bin"


#: The file of the report's display sample (full rows), beside the buckets.
_SAMPLE = "sample.bin"


def _deal(tile_files, folder: Path, n: int, chunk: int, fields=None, step=None, keep=None) -> None:
    """Deal every tile file's rows into one bucket file per ``chunk`` of the survey's order (only the
    ``fields`` named, all when None) and, with ``step``, the whole rows of every ``step``-th point
    and of the points in ``keep`` (sorted) into the sample file."""
    for p in tile_files:
        rec = np.load(p, mmap_mode="r")
        if len(rec) == 0:
            continue
        gid = np.asarray(rec["gid"])
        k = gid // chunk
        if k.min() < 0 or k.max() * chunk >= n:
            raise ValueError(
                f"{str(p)!r} holds a point outside the survey's {n} points; run again without --resume"
            )
        order = np.argsort(k, kind="stable")
        k = k[order]
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        stops = np.r_[starts[1:], len(k)]
        whole = np.asarray(rec)
        rows = (whole if fields is None else _fields(whole, fields))[order]
        for s, e in zip(starts, stops, strict=True):
            with open(_bucket(folder, int(k[s])), "ab") as fh:
                rows[s:e].tofile(fh)
        if step is not None:
            pick = (gid % step == 0) | _member(gid, keep)
            with open(folder / _SAMPLE, "ab") as fh:
                whole[pick].tofile(fh)


def _fields(rec: np.ndarray, names) -> np.ndarray:
    out = np.empty(len(rec), dtype=[(name, rec.dtype[name]) for name in names])
    for name in names:
        out[name] = rec[name]
    return out


def _member(values: np.ndarray, sorted_set: np.ndarray) -> np.ndarray:
    pos = np.minimum(np.searchsorted(sorted_set, values), max(len(sorted_set) - 1, 0))
    return sorted_set[pos] == values if len(sorted_set) else np.zeros(len(values), dtype=bool)


class _Labels:
    """Per-point ids of a set of index lists (later lists win, as ``region[indices] = id``)."""

    def __init__(self, lists, ids):
        lists = [np.asarray(v, dtype=np.int64) for v in lists]
        self.gid = np.concatenate(lists) if lists else np.empty(0, dtype=np.int64)
        self.id = (
            np.concatenate(
                [np.full(len(v), i, dtype=np.int32) for v, i in zip(lists, ids, strict=True)]
            )
            if lists
            else np.empty(0, dtype=np.int32)
        )
        # Equal gids keep their list order: the last wins
        order = np.argsort(self.gid, kind="stable")
        self.gid, self.id = self.gid[order], self.id[order]

    def fill(self, out: np.ndarray, s: int) -> None:
        a, b = np.searchsorted(self.gid, [s, s + len(out)])
        out[self.gid[a:b] - s] = self.id[a:b]

    def at(self, gid: np.ndarray, default: int) -> np.ndarray:
        """The id of each of ``gid`` (``default`` for none): the last list's, as ``fill``."""
        pos = np.searchsorted(self.gid, gid, side="right") - 1
        out = np.full(len(gid), default, dtype=np.int32)
        ok = pos >= 0
        ok[ok] = self.gid[pos[ok]] == gid[ok]
        out[ok] = self.id[pos[ok]]
        return out


def _chunk(folder: Path, k: int, s: int, e: int, dtype) -> np.ndarray:
    """The survey's rows ``s .. e`` in order, from bucket ``k``."""
    p = _bucket(folder, k)
    rec = np.fromfile(p, dtype=dtype) if p.exists() else np.empty(0, dtype=dtype)
    out = np.empty(e - s, dtype=dtype)
    seen = np.zeros(e - s, dtype=bool)
    pos = rec["gid"] - s
    out[pos] = rec
    seen[pos] = True
    if len(rec) != e - s or not seen.all():
        missing = int(np.count_nonzero(~seen))
        raise ValueError(
            f"the tiles' per-point files hold {len(rec)} rows for the survey's points {s}..{e - 1} "
            f"({missing} missing); run again without --resume"
        )
    return out


def _levels(c: np.ndarray, edges: np.ndarray) -> np.ndarray:
    level = np.searchsorted(edges, c, side="right").astype(np.int32)
    level[~np.isfinite(c)] = -1
    return level


def _arrays(rec: np.ndarray, region: np.ndarray, boundary: np.ndarray, edges, measured) -> dict:
    """The ``points.npz`` arrays of the whole rows ``rec`` with their labels."""
    c = rec["curvature"]
    return {
        "points": rec["xyz"],
        "valid": np.ones(len(rec), dtype=bool),
        "curvature": c,
        "normals": rec["normals"],
        "eigenvalues": rec["eigenvalues"],
        "level": _levels(c, edges),
        "region": region,
        "boundary": boundary.astype(bool),
        "height": rec["height"],
        **{name: rec[name] for name in measured},
    }


def las_copy_name(source) -> str:
    """``points.laz`` for a compressed LAS input, else ``points.las``."""
    import laspy

    with laspy.open(os.fspath(source)) as reader:
        return "points.laz" if reader.header.are_points_compressed else "points.las"


def assemble_points(
    files,
    work,
    stage,
    records,
    deformations,
    *,
    n_points: int,
    boundary_threshold: float,
    n_levels: int,
    las_source=None,
    npz: bool = True,
    bins: int | None = None,
    view_points: int | None = None,
) -> dict:
    """Assemble the tiles' per-point ``files`` into ``stage`` (the result being staged):
    ``points.npz`` (with ``npz``; stored, as ``numpy.savez`` writes it) and, for ``las_source``
    (the LAS/LAZ input), ``points.las`` or ``points.laz``: a copy of the input (every dimension and
    VLR, :func:`curvskel.io._lasout.copy_las`) with the result dimensions of
    :data:`curvskel.io._lasout.LAS_RESULT_DIMENSIONS`.

    ``records`` are the tiles' records (their ``max_curvature``); ``deformations`` the
    survey's, with their ``id``, ``footprint`` and ``boundary_indices``. Without ``npz`` the
    buckets hold only what the LAS file and the histogram need (the point's position, curvature,
    height and measurements: 24 of the 96 bytes a point).

    Returns ``{"written": [paths], "seconds": {"deal", "chunks", "npz"}, "histogram": (counts, edges, n_defined)}`` (with ``bins``:
    the survey's curvature histogram, as :func:`curvskel.core.threshold.curvature_histogram`
    on the whole cloud) and with ``view_points`` ``"sample"``: the per-point arrays (and
    ``gid``) of every ``ceil(n / view_points)``-th point and of every point a deformation
    names (footprint, boundary, paths, critical point), for the survey's report.
    """
    from ..core.levels import level_edges
    from ..io._lasout import LAS_MEASURED_TYPES, LAS_RESULT_TYPES, copy_las

    work, stage = Path(work), Path(stage)
    chunk = int(ASSEMBLE_CHUNK_POINTS)
    buckets = work / "assemble"
    shutil.rmtree(buckets, ignore_errors=True)
    buckets.mkdir(parents=True)
    written: list[Path] = []
    try:
        clock = time.perf_counter()
        seconds = {}
        dtype = _dtype(files)
        measured = [name for name in MEASURED if name in (dtype.names or ())]
        members = {**NPZ_MEMBERS, **{name: (MEASURED[name], 0) for name in measured}}
        slim = None if npz else ["gid", "curvature", "height", *measured]
        step = max(1, -(-n_points // int(view_points))) if view_points else None
        keep = _named(deformations) if view_points else None
        _deal(files, buckets, n_points, chunk, slim, step, keep)
        bucket_dtype = dtype if slim is None else np.dtype([(name, dtype[name]) for name in slim])
        seconds["deal"] = time.perf_counter() - clock
        clock = time.perf_counter()
        tops = [r.get("max_curvature") for r in records]
        tops = [t for t in tops if t is not None and np.isfinite(t)]
        edges = level_edges(np.array(tops or [np.nan]), boundary_threshold, n_levels)
        region = _Labels([d["footprint"] for d in deformations], [d["id"] for d in deformations])
        boundary = _Labels([d["boundary_indices"] for d in deformations], [1] * len(deformations))
        top = max(tops) if tops else float("nan")
        hist = np.zeros(int(bins), dtype=np.int64) if bins else None
        n_defined = 0

        def chunks():  # the LAS dimensions chunk by chunk; the npz members and the histogram on the way
            nonlocal n_defined, hist
            for k, s in enumerate(range(0, n_points, chunk)):
                e = min(n_points, s + chunk)
                rec = _chunk(buckets, k, s, e, bucket_dtype)
                lab = np.full(e - s, -1, dtype=np.int32)
                region.fill(lab, s)
                bnd = np.zeros(e - s, dtype=np.int32)
                boundary.fill(bnd, s)
                c = rec["curvature"]
                if npz:
                    arrays = _arrays(rec, lab, bnd, edges, measured)
                    for name in members:
                        with open(buckets / f"{name}.raw", "ab") as fh:
                            np.ascontiguousarray(arrays[name], dtype=members[name][0]).tofile(fh)
                if hist is not None:
                    defined = c[np.isfinite(c)]
                    n_defined += len(defined)
                    hist += np.histogram(
                        defined, bins=len(hist), range=(0.0, top if top > 0 else 1e-12)
                    )[0]
                _bucket(buckets, k).unlink(missing_ok=True)
                yield {
                    "deformation": lab,
                    "curvature": c,
                    "boundary": bnd.astype(np.uint8),
                    "height": rec["height"],
                    **{name: rec[name] for name in measured},
                }

        if las_source is not None:
            types = {**LAS_RESULT_TYPES, **{name: LAS_MEASURED_TYPES[name] for name in measured}}
            written.append(
                copy_las(
                    las_source,
                    stage / las_copy_name(las_source),
                    types,
                    chunks(),
                    chunk_points=READ_CHUNK_POINTS,
                )
            )
        else:
            for _ in chunks():
                pass
        seconds["chunks"] = time.perf_counter() - clock
        clock = time.perf_counter()
        if npz:
            written.append(_zip_npz(stage / "points.npz", buckets, n_points, members))
        seconds["npz"] = time.perf_counter() - clock
        sample = (
            _sample(buckets, dtype, region, boundary, edges, measured) if step is not None else None
        )
    finally:
        shutil.rmtree(buckets, ignore_errors=True)
    out = {"written": written, "seconds": seconds}
    if hist is not None:
        out["histogram"] = (
            hist,
            np.linspace(0.0, top if top > 0 else 1e-12, len(hist) + 1),
            n_defined,
        )
    if sample is not None:
        out["sample"] = sample
    return out


def _sample(folder: Path, dtype, region: _Labels, boundary: _Labels, edges, measured) -> dict:
    """The report's display sample dealt into ``folder``, in survey order, with its labels."""
    p = folder / _SAMPLE
    rec = np.fromfile(p, dtype=dtype) if p.exists() else np.empty(0, dtype=dtype)
    if not len(rec):
        return {}
    rec = rec[np.argsort(rec["gid"], kind="stable")]
    gid = np.asarray(rec["gid"])
    arrays = _arrays(rec, region.at(gid, -1), boundary.at(gid, 0), edges, measured)
    return {"gid": gid, **arrays}


def _named(deformations) -> np.ndarray:
    """Every point a deformation names (footprint, boundary, paths, critical point), sorted."""
    lists = [np.empty(0, dtype=np.int64)]
    for d in deformations:
        lists += [
            np.asarray(d.get("footprint", []), dtype=np.int64),
            np.asarray(d.get("boundary_indices", []), dtype=np.int64),
            np.asarray([d["critical_point"]["index"]], dtype=np.int64),
        ]
        lists += [np.asarray(p["indices"], dtype=np.int64) for p in d.get("paths", [])]
    return np.unique(np.concatenate(lists))


def _dtype(files) -> np.dtype:
    """The rows' dtype of the tiles' files (all alike: one run's)."""
    for p in files:
        return np.load(p, mmap_mode="r").dtype
    return POINT_DTYPE


def _zip_npz(path: Path, folder: Path, n: int, members: dict) -> Path:
    """``points.npz`` (as ``numpy.savez`` writes it: stored, not deflated) from the members' raw files,
    copied ``_COPY_BYTES`` at a time. Deflate gains little on float64 results (about 29 % on the
    corridor) and costs most of the assembly (``benchmarks/speed/survey_tiles.md``)."""

    def write(fh):
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
            for name, (descr, width) in members.items():
                shape = (n, width) if width else (n,)
                with (
                    zf.open(f"{name}.npy", "w", force_zip64=True) as out,
                    open(folder / f"{name}.raw", "rb") as src,
                ):
                    np.lib.format.write_array_header_1_0(
                        out, {"descr": descr, "fortran_order": False, "shape": shape}
                    )
                    while True:
                        b = src.read(_COPY_BYTES)
                        if not b:
                            break
                        out.write(b)
                os.unlink(folder / f"{name}.raw")

    return atomic_write(path, write)
