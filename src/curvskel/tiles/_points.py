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

__all__ = ["POINT_DTYPE", "ASSEMBLE_CHUNK_POINTS", "POINTS_DIR", "write_tile_points", "tile_points_path",
           "assemble_points", "NPZ_MEMBERS"]

#: The folder of the tiles' per-point files, inside the tiled run's work folder.
POINTS_DIR = "points"
#: Points of the survey's order filled and written at a time while assembling.
ASSEMBLE_CHUNK_POINTS = 1_000_000
#: Points of the LAS/LAZ input read at a time while assembling (laspy's chunk iterator).
READ_CHUNK_POINTS = 1_000_000
#: One row of a tile's per-point file.
POINT_DTYPE = np.dtype([("gid", "<i8"), ("xyz", "<f8", (3,)), ("curvature", "<f8"), ("normals", "<f8", (3,)),
                        ("eigenvalues", "<f8", (3,)), ("height", "<f8")])
#: The measurements against a reference a tile's rows may carry (``curvskel.tiles._epochs``), as
#: ``points.npz`` arrays (the untiled run's names and dtypes) and LAS extra-bytes dimensions.
MEASURED = {"displacement": "<f8", "m3c2_distance": "<f8", "lod95": "<f8", "significant": "|b1"}
#: The arrays of a tiled run's ``points.npz`` and their dtypes and widths (those of the untiled one).
NPZ_MEMBERS = {"points": ("<f8", 3), "valid": ("|b1", 0), "curvature": ("<f8", 0), "normals": ("<f8", 3),
               "eigenvalues": ("<f8", 3), "level": ("<i4", 0), "region": ("<i4", 0), "boundary": ("|b1", 0),
               "height": ("<f8", 0)}
#: Bytes copied at a time from a member's raw file into the zip archive.
_COPY_BYTES = 1 << 24


def tile_points_path(folder, i: int, j: int) -> Path:
    return Path(folder) / f"points_{i}_{j}.npy"


def point_dtype(measured=()) -> np.dtype:
    """The rows of a tile's per-point file, with the ``measured`` fields of ``MEASURED``."""
    return np.dtype(POINT_DTYPE.descr + [(name, MEASURED[name]) for name in measured])


def write_tile_points(folder, i: int, j: int, pts, gid, core, analysis=None, plane=None, measured=None) -> float:
    """Write tile ``(i, j)``'s core points (``core``: a mask of the window's points) with their results
    from ``analysis`` (NaN curvature, normal and eigenvalues when the window could not be analysed,
    the height over ``plane`` then) and ``measured`` (the window's per-point measurements against a
    reference, by name: ``MEASURED``; names without values are NaN / False); returns the largest
    defined curvature among them (NaN if none)."""
    idx = np.flatnonzero(core)
    measured = dict(measured or {})
    rec = np.empty(len(idx), dtype=point_dtype(list(measured)))
    for name, values in measured.items():
        rec[name] = (np.asarray(values)[idx] if values is not None else
                     (False if MEASURED[name] == "|b1" else np.nan))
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


def _deal(tile_files, folder: Path, n: int, chunk: int) -> None:
    """Deal every tile file's rows into one bucket file per ``chunk`` of the survey's order."""
    for p in tile_files:
        rec = np.load(p, mmap_mode="r")
        if len(rec) == 0:
            continue
        k = np.asarray(rec["gid"]) // chunk
        if k.min() < 0 or k.max() * chunk >= n:
            raise ValueError(f"{str(p)!r} holds a point outside the survey's {n} points; run again without --resume")
        order = np.argsort(k, kind="stable")
        k = k[order]
        starts = np.flatnonzero(np.r_[True, k[1:] != k[:-1]])
        stops = np.r_[starts[1:], len(k)]
        rows = np.asarray(rec)[order]
        for s, e in zip(starts, stops, strict=True):
            with open(_bucket(folder, int(k[s])), "ab") as fh:
                rows[s:e].tofile(fh)


class _Labels:
    """Per-point ids of a set of index lists (later lists win, as ``region[indices] = id``)."""

    def __init__(self, lists, ids):
        lists = [np.asarray(v, dtype=np.int64) for v in lists]
        self.gid = np.concatenate(lists) if lists else np.empty(0, dtype=np.int64)
        self.id = (np.concatenate([np.full(len(v), i, dtype=np.int32) for v, i in zip(lists, ids, strict=True)])
                   if lists else np.empty(0, dtype=np.int32))
        order = np.argsort(self.gid, kind="stable")  # equal gids keep their list order: the last wins
        self.gid, self.id = self.gid[order], self.id[order]

    def fill(self, out: np.ndarray, s: int) -> None:
        a, b = np.searchsorted(self.gid, [s, s + len(out)])
        out[self.gid[a:b] - s] = self.id[a:b]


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
        raise ValueError(f"the tiles' per-point files hold {len(rec)} rows for the survey's points {s}..{e - 1} "
                         f"({missing} missing); run again without --resume")
    return out


def assemble_points(files, work, stage, records, deformations, *, n_points: int, boundary_threshold: float,
                    n_levels: int, las_source=None, npz: bool = True, bins: int | None = None,
                    view_points: int | None = None) -> dict:
    """Assemble the tiles' per-point ``files`` into ``stage`` (the result being staged):
    ``points.npz`` (with ``npz``) and, for ``las_source`` (the LAS/LAZ input), ``points.las`` or
    ``points.laz`` with every dimension and VLR of the input and the result dimensions of
    :data:`curvskel.io._lasout.LAS_RESULT_DIMENSIONS`.

    ``records`` are the tiles' records (their ``max_curvature``); ``deformations`` the
    survey's, with their ``id``, ``footprint`` and ``boundary_indices``.

    Returns ``{"written": [paths], "seconds": {"deal", "chunks", "npz"}, "histogram": (counts, edges, n_defined)}`` (with ``bins``:
    the survey's curvature histogram, as :func:`curvskel.core.threshold.curvature_histogram`
    on the whole cloud) and with ``view_points`` ``"sample"``: the per-point arrays (and
    ``gid``) of every ``ceil(n / view_points)``-th point and of every point a deformation
    names (footprint, boundary, paths, critical point), for the survey's report.
    """
    from ..core.levels import level_edges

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
        _deal(files, buckets, n_points, chunk)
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
        step = max(1, -(-n_points // int(view_points))) if view_points else None
        keep = _named(deformations) if view_points else None
        parts = []
        raw = {name: open(buckets / f"{name}.raw", "wb") for name in members} if npz else {}
        las = _LasAssembly(las_source, stage, measured) if las_source is not None else None
        done = False
        try:
            for k, s in enumerate(range(0, n_points, chunk)):
                e = min(n_points, s + chunk)
                rec = _chunk(buckets, k, s, e, dtype)
                lab = np.full(e - s, -1, dtype=np.int32)
                region.fill(lab, s)
                bnd = np.zeros(e - s, dtype=np.int32)
                boundary.fill(bnd, s)
                c = rec["curvature"]
                level = np.searchsorted(edges, c, side="right").astype(np.int32)
                level[~np.isfinite(c)] = -1
                arrays = {"points": rec["xyz"], "valid": np.ones(e - s, dtype=bool), "curvature": c,
                          "normals": rec["normals"], "eigenvalues": rec["eigenvalues"], "level": level,
                          "region": lab, "boundary": bnd.astype(bool), "height": rec["height"],
                          **{name: rec[name] for name in measured}}
                for name, fh in raw.items():
                    np.ascontiguousarray(arrays[name], dtype=members[name][0]).tofile(fh)
                if hist is not None:
                    defined = c[np.isfinite(c)]
                    n_defined += len(defined)
                    hist += np.histogram(defined, bins=len(hist), range=(0.0, top if top > 0 else 1e-12))[0]
                if step is not None:
                    gid = np.arange(s, e, dtype=np.int64)
                    a, b = np.searchsorted(keep, [s, e])
                    pick = np.zeros(e - s, dtype=bool)
                    pick[(-s) % step::step] = True
                    pick[keep[a:b] - s] = True
                    parts.append({"gid": gid[pick], **{k: v[pick] for k, v in arrays.items()}})
                if las is not None:
                    las.write(s, e, arrays)
                _bucket(buckets, k).unlink(missing_ok=True)
            done = True
        finally:
            for fh in raw.values():
                fh.close()
            if las is not None:
                las.close(commit=done)
        seconds["chunks"] = time.perf_counter() - clock
        clock = time.perf_counter()
        if las is not None:
            written.append(las.path)
        if npz:
            written.append(_zip_npz(stage / "points.npz", buckets, n_points, members))
        seconds["npz"] = time.perf_counter() - clock
    finally:
        shutil.rmtree(buckets, ignore_errors=True)
    out = {"written": written, "seconds": seconds}
    if hist is not None:
        out["histogram"] = (hist, np.linspace(0.0, top if top > 0 else 1e-12, len(hist) + 1), n_defined)
    if step is not None:
        out["sample"] = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else {}
    return out


def _named(deformations) -> np.ndarray:
    """Every point a deformation names (footprint, boundary, paths, critical point), sorted."""
    lists = [np.empty(0, dtype=np.int64)]
    for d in deformations:
        lists += [np.asarray(d.get("footprint", []), dtype=np.int64),
                  np.asarray(d.get("boundary_indices", []), dtype=np.int64),
                  np.asarray([d["critical_point"]["index"]], dtype=np.int64)]
        lists += [np.asarray(p["indices"], dtype=np.int64) for p in d.get("paths", [])]
    return np.unique(np.concatenate(lists))


def _dtype(files) -> np.dtype:
    """The rows' dtype of the tiles' files (all alike: one run's)."""
    for p in files:
        return np.load(p, mmap_mode="r").dtype
    return POINT_DTYPE


def _zip_npz(path: Path, folder: Path, n: int, members: dict) -> Path:
    """``points.npz`` (as ``numpy.savez_compressed`` writes it) from the members' raw files, copied in
    ``_COPY_BYTES`` at a time."""
    def write(fh):
        with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_DEFLATED, allowZip64=True) as zf:
            for name, (descr, width) in members.items():
                shape = (n, width) if width else (n,)
                with zf.open(f"{name}.npy", "w", force_zip64=True) as out, open(folder / f"{name}.raw", "rb") as src:
                    np.lib.format.write_array_header_1_0(out, {"descr": descr, "fortran_order": False,
                                                               "shape": shape})
                    while True:
                        b = src.read(_COPY_BYTES)
                        if not b:
                            break
                        out.write(b)
                os.unlink(folder / f"{name}.raw")
    return atomic_write(path, write)


class _LasAssembly:
    """``points.las`` / ``points.laz`` written chunk by chunk beside the input read chunk by chunk."""

    def __init__(self, source, stage: Path, measured=()):
        import copy

        import laspy

        from ..io._lasout import LAS_RESULT_DIMENSIONS

        self._laspy = laspy
        self.reader = laspy.open(os.fspath(source))
        compressed = bool(self.reader.header.are_points_compressed)
        self.path = stage / ("points.laz" if compressed else "points.las")
        header = copy.deepcopy(self.reader.header)
        have = set(header.point_format.dimension_names)
        dtypes = {"deformation": np.int32, "curvature": np.float64, "boundary": np.uint8, "height": np.float64,
                  **{name: (np.uint8 if MEASURED[name] == "|b1" else np.float64) for name in measured}}
        self.measured = list(measured)
        taken = [name for name in dtypes if name in have]
        if taken:
            raise ValueError(f"the input already has the dimension(s) {', '.join(taken)} that the result is "
                             "written in; rename them first (e.g. with PDAL's ferry filter)")
        header.add_extra_dims([laspy.ExtraBytesParams(name=name, type=dtypes[name],
                                                      description=LAS_RESULT_DIMENSIONS.get(name, name)[:31])
                               for name in dtypes])
        self.header = header
        self.names = list(self.reader.header.point_format.dimension_names)
        self.chunks = self.reader.chunk_iterator(READ_CHUNK_POINTS)
        self.pending = None  # input points read but not yet written
        self.tmp = stage / f".{self.path.name}.part"
        self.writer = laspy.open(os.fspath(self.tmp), mode="w", header=header, do_compress=compressed)

    def _take(self, m: int):
        parts, have = [], 0
        while have < m:
            if self.pending is None:
                self.pending = next(self.chunks)
            need = m - have
            part, rest = self.pending[:need], self.pending[need:]
            self.pending = rest if len(rest) else None
            parts.append(part)
            have += len(part)
        return parts

    def write(self, s: int, e: int, arrays: dict) -> None:
        at = 0
        for part in self._take(e - s):
            m = len(part)
            rec = self._laspy.ScaleAwarePointRecord.zeros(m, header=self.header)
            for name in self.names:
                rec[name] = part[name]
            rec["deformation"] = arrays["region"][at:at + m]
            rec["curvature"] = arrays["curvature"][at:at + m]
            rec["boundary"] = arrays["boundary"][at:at + m].astype(np.uint8)
            rec["height"] = arrays["height"][at:at + m]
            for name in self.measured:
                rec[name] = arrays[name][at:at + m].astype(rec[name].dtype)
            self.writer.write_points(rec)
            at += m

    def close(self, commit: bool) -> None:
        ok = commit and self.pending is None
        try:
            self.writer.close()
        finally:
            self.reader.close()
        if ok:
            os.replace(self.tmp, self.path)
        elif self.tmp.exists():
            os.unlink(self.tmp)
