"""A survey cut into square XY cells on disk, streamed by chunks, and the windows read back from them.

:func:`cut_survey` cuts any input (a LAS/LAZ file by chunks, anything else read whole);
:func:`survey_identity` says what a cut is of, so that a resumed run keeps it only for the same input.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import check_positive
from ..io._atomic import atomic_write

__all__ = [
    "TileGrid",
    "cut_survey",
    "survey_identity",
    "cut_cloud",
    "cut_las",
    "read_window",
    "MAX_TILES",
    "CUT_CHUNK_POINTS",
]

#: More tiles than this is a tile size that does not fit the survey (each tile is a task).
MAX_TILES = 1_000_000
#: Points read at a time while cutting a LAS/LAZ file (laspy's chunk iterator).
CUT_CHUNK_POINTS = 1_000_000
#: One point of a cell file: its coordinates (float64, as read_las computes them) and its
#: position in the survey (the order every analysis sees its points in).
CELL_DTYPE = np.dtype([("xyz", "<f8", (3,)), ("gid", "<i8")])


@dataclass(frozen=True)
class TileGrid:
    """Square XY tiles of side ``size`` from ``origin`` (``nx`` by ``ny`` of them) over
    a survey whose points lie in ``[lo, hi]``.

    Tile ``(i, j)`` owns the points with ``floor((x - origin_x) / size) == i`` and
    ``floor((y - origin_y) / size) == j``.
    """

    size: float
    origin: tuple  # (x, y) of the grid
    nx: int
    ny: int
    lo: tuple  # (3,) the survey's lowest corner (the plan's grid anchor)
    hi: tuple  # (3,) its highest corner
    n_points: int

    @classmethod
    def over(cls, lo, hi, size: float, n_points: int) -> TileGrid:
        size = check_positive(size, "tile")
        lo = np.asarray(lo, dtype=np.float64)
        hi = np.asarray(hi, dtype=np.float64)
        span = hi[:2] - lo[:2]
        nx, ny = (int(np.floor(s / size)) + 1 for s in span)
        if float(nx) * float(ny) > MAX_TILES:
            raise ValueError(
                f"`tile` = {size:g} cuts the survey ({span[0]:.4g} x {span[1]:.4g}) into "
                f"{nx} x {ny} tiles, more than {MAX_TILES}; give a tile at least "
                f"{float(np.sqrt(span[0] * span[1] / MAX_TILES)):.3g} wide"
            )
        return cls(
            float(size),
            (float(lo[0]), float(lo[1])),
            nx,
            ny,
            tuple(map(float, lo)),
            tuple(map(float, hi)),
            int(n_points),
        )

    def cells(self, xy) -> tuple[np.ndarray, np.ndarray]:
        """The tile ``(i, j)`` of each ``(x, y)``."""
        xy = np.asarray(xy, dtype=np.float64)
        i = np.floor((xy[:, 0] - self.origin[0]) / self.size).astype(np.int64)
        j = np.floor((xy[:, 1] - self.origin[1]) / self.size).astype(np.int64)
        return np.clip(i, 0, self.nx - 1), np.clip(j, 0, self.ny - 1)

    def core(self, i: int, j: int) -> tuple[float, float, float, float]:
        """``(x0, y0, x1, y1)`` of tile ``(i, j)``'s own square."""
        x0 = self.origin[0] + i * self.size
        y0 = self.origin[1] + j * self.size
        return x0, y0, x0 + self.size, y0 + self.size

    def to_dict(self) -> dict:
        return {
            "size": self.size,
            "origin": list(self.origin),
            "nx": self.nx,
            "ny": self.ny,
            "lo": list(self.lo),
            "hi": list(self.hi),
            "n_points": self.n_points,
        }

    @classmethod
    def from_dict(cls, d: dict) -> TileGrid:
        return cls(
            float(d["size"]),
            tuple(d["origin"]),
            int(d["nx"]),
            int(d["ny"]),
            tuple(d["lo"]),
            tuple(d["hi"]),
            int(d["n_points"]),
        )


def _cell_path(folder: Path, i: int, j: int) -> Path:
    return folder / f"cell_{i}_{j}.bin"


def _append(folder: Path, grid: TileGrid, xyz, gid) -> None:
    """Append points to their cells' files (one sort by cell, one write per cell)."""
    i, j = grid.cells(xyz[:, :2])
    key = i * grid.ny + j
    order = np.argsort(key, kind="stable")
    key = key[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    stops = np.r_[starts[1:], len(key)]
    rec = np.empty(len(order), dtype=CELL_DTYPE)
    rec["xyz"] = xyz[order]
    rec["gid"] = gid[order]
    for s, e in zip(starts, stops, strict=True):
        ci, cj = divmod(int(key[s]), grid.ny)
        with open(_cell_path(folder, ci, cj), "ab") as fh:
            rec[s:e].tofile(fh)


def _finish(folder: Path, grid: TileGrid, identity: dict) -> TileGrid:
    counts = {}
    for p in folder.glob("cell_*.bin"):
        _, i, j = p.stem.split("_")
        counts[f"{i}_{j}"] = p.stat().st_size // CELL_DTYPE.itemsize
    atomic_write(
        folder / "cut.json",
        lambda fh: fh.write(
            json.dumps({"grid": grid.to_dict(), "input": identity, "cells": counts}, indent=1)
        ),
        text=True,
    )
    return grid


def _fresh(folder: Path) -> None:
    folder.mkdir(parents=True, exist_ok=True)
    for p in folder.glob("cell_*.bin"):
        p.unlink()
    if (folder / "cut.json").exists():
        (folder / "cut.json").unlink()


def read_cut(folder, identity: dict) -> tuple[TileGrid, dict] | None:
    """The grid and cell counts of a finished cut of the same input in ``folder``, or None."""
    p = Path(folder) / "cut.json"
    if not p.exists():
        return None
    d = json.loads(p.read_text(encoding="utf-8"))
    if d.get("input") != identity:
        return None
    return TileGrid.from_dict(d["grid"]), d["cells"]


def cut_cloud(
    points, folder, size: float, identity: dict, *, grid: TileGrid | None = None
) -> TileGrid:
    """Cut an in-memory ``(N, 3)`` cloud (finite points) into the cells of tiles of ``size``
    (or of ``grid``: another survey's tiles, a second epoch bucketed into the first's)."""
    pts = np.asarray(points, dtype=np.float64)
    folder = Path(folder)
    _fresh(folder)
    grid = (
        TileGrid.over(pts.min(axis=0), pts.max(axis=0), size, len(pts))
        if grid is None
        else dataclasses.replace(grid, n_points=len(pts))
    )
    for s in range(0, len(pts), CUT_CHUNK_POINTS):
        block = pts[s : s + CUT_CHUNK_POINTS]
        _append(folder, grid, block, np.arange(s, s + len(block), dtype=np.int64))
    return _finish(folder, grid, identity)


def cut_las(path, folder, size: float, identity: dict, *, grid: TileGrid | None = None) -> TileGrid:
    """Cut a LAS/LAZ file into the cells of tiles of ``size``, reading ``CUT_CHUNK_POINTS``
    at a time (laspy's chunk iterator): memory holds one chunk, whatever the survey's size.

    Two passes: the first finds the points' true lowest and highest corners (the
    header's bounds are rounded by some writers), the second writes the cells.
    Coordinates are ``X * scale + offset`` in float64, as :func:`curvskel.read_cloud`
    computes them. With ``grid`` (another survey's tiles: a second epoch bucketed into the
    first's), one pass; points outside it go to its border cells.
    """
    import laspy

    folder = Path(folder)
    _fresh(folder)

    def chunks():
        with laspy.open(os.fspath(path)) as reader:
            scale = np.asarray(reader.header.scales, dtype=np.float64)
            offset = np.asarray(reader.header.offsets, dtype=np.float64)
            start = 0
            for chunk in reader.chunk_iterator(CUT_CHUNK_POINTS):
                xyz = np.empty((len(chunk), 3), dtype=np.float64)
                for axis, raw in enumerate((chunk.X, chunk.Y, chunk.Z)):
                    xyz[:, axis] = np.asarray(raw, dtype=np.float64) * scale[axis] + offset[axis]
                yield start, xyz
                start += len(chunk)

    if grid is not None:
        n = 0
        for start, xyz in chunks():
            _append(folder, grid, xyz, np.arange(start, start + len(xyz), dtype=np.int64))
            n = start + len(xyz)
        if n == 0:
            raise ValueError(f"{os.fspath(path)!r} holds no points")
        return _finish(folder, dataclasses.replace(grid, n_points=n), identity)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    n = 0
    for start, xyz in chunks():
        lo = np.minimum(lo, xyz.min(axis=0))
        hi = np.maximum(hi, xyz.max(axis=0))
        n = start + len(xyz)
    if n == 0:
        raise ValueError(f"{os.fspath(path)!r} holds no points")
    grid = TileGrid.over(lo, hi, size, n)
    for start, xyz in chunks():
        _append(folder, grid, xyz, np.arange(start, start + len(xyz), dtype=np.int64))
    return _finish(folder, grid, identity)


def read_window(folder, grid: TileGrid, rect) -> tuple[np.ndarray, np.ndarray]:
    """The points of the survey in ``rect = (x0, y0, x1, y1)`` (half-open), in survey order:
    ``(points, gid)``; only the cells the rectangle touches are read."""
    folder = Path(folder)
    x0, y0, x1, y1 = rect
    i0, j0 = (
        int(np.floor((v - o) / grid.size)) for v, o in ((x0, grid.origin[0]), (y0, grid.origin[1]))
    )
    i1, j1 = (
        int(np.floor((v - o) / grid.size)) for v, o in ((x1, grid.origin[0]), (y1, grid.origin[1]))
    )
    parts = []
    for i in range(max(i0, 0), min(i1, grid.nx - 1) + 1):
        for j in range(max(j0, 0), min(j1, grid.ny - 1) + 1):
            p = _cell_path(folder, i, j)
            if p.exists():
                rec = np.fromfile(p, dtype=CELL_DTYPE)
                xy = rec["xyz"]
                keep = (xy[:, 0] >= x0) & (xy[:, 0] < x1) & (xy[:, 1] >= y0) & (xy[:, 1] < y1)
                parts.append(rec[keep])
    if not parts:
        return np.empty((0, 3)), np.empty(0, dtype=np.int64)
    rec = np.concatenate(parts)
    rec = rec[np.argsort(rec["gid"], kind="stable")]
    return np.ascontiguousarray(rec["xyz"]), np.ascontiguousarray(rec["gid"])


def survey_identity(data, tile: float) -> dict:
    """What a cut is of: a file (its path, size and time) or an array (a hash of its points),
    and the tile side; a resumed run keeps the cut only when this is the same."""
    if isinstance(data, (str, os.PathLike)):
        p = Path(data)
        st = p.stat()
        return {
            "source": str(p.resolve()),
            "bytes": st.st_size,
            "mtime_ns": st.st_mtime_ns,
            "tile": tile,
        }
    pts = np.ascontiguousarray(
        data.points if hasattr(data, "points") else np.asarray(data, dtype=np.float64)
    )
    return {
        "source": "array",
        "sha256": hashlib.sha256(pts.tobytes()).hexdigest()[:16],
        "tile": tile,
    }


def cut_survey(
    data, cells: Path, tile: float, identity: dict, grid: TileGrid | None = None
) -> TileGrid:
    """The survey cut into cells: a LAS/LAZ file streamed by chunks; anything else read whole
    (into ``grid``'s cells when given: a second epoch into the first's tiles)."""
    from ..io import as_cloud, read_cloud

    if isinstance(data, (str, os.PathLike)):
        if Path(data).suffix.lower() in (".las", ".laz"):
            return cut_las(data, cells, tile, identity, grid=grid)
        cloud = read_cloud(data)
    else:
        cloud = as_cloud(data)
    if cloud.organized:
        raise ValueError(
            "tiles are for unstructured surveys; analyse an organized frame with analyze"
        )
    return cut_cloud(cloud.points[cloud.valid], cells, tile, identity, grid=grid)
