"""One read-only view of a result, from an :class:`~curvskel.Analysis` or a result folder.

The figures and the report draw from this view only, so that a report can be
built later from what :func:`curvskel.io.output.write_results` wrote
(``analysis.json`` + ``points.npz``) without running the analysis again, and
both sources are drawn by the same code.
"""

from __future__ import annotations

import json
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import CloudFormatError

__all__ = ["PathView", "DeformationView", "ResultView", "as_view", "RESULT_FILES"]

#: What a result folder must hold for a report (``points.ply`` is not needed).
RESULT_FILES = ("analysis.json", "points.npz")
#: A plane normal within this angle of a coordinate axis is drawn in that
#: axis' plane (real x/y coordinates); otherwise in the plane's own (u, v).
AXIS_VIEW_DEGREES = 30.0


@dataclass(frozen=True, eq=False)
class PathView:
    """One skeleton path (see :class:`curvskel.core.describe.PathProfile`)."""

    indices: NDArray[np.int64]
    distance: NDArray[np.float64]
    curvature: NDArray[np.float64]
    height: NDArray[np.float64]
    length: float
    group: int
    dominant: bool
    slope_class: str


@dataclass(frozen=True, eq=False)
class DeformationView:
    """One deformation: footprint, boundary, critical point, descriptors and paths."""

    id: int
    kind: str
    indices: NDArray[np.int64]
    boundary_indices: NDArray[np.int64]
    critical: int
    depth: float
    area: float
    volume: float
    homogeneous: bool
    length_cv: float
    dominant_paths: list[int]
    group_curvature: list[float]
    paths: list[PathView]
    paper: dict | None = None  # the paper mode's description (analysis.json's "paper")


@dataclass(frozen=True, eq=False)
class ResultView:
    """Per-point arrays and the ``analysis.json`` document of one result.

    Attributes
    ----------
    points : (N, 3) ndarray of float64
        In the input order; invalid pixels of organized clouds are NaN.
    valid, curvature, levels, region, boundary, height : (N,) ndarray
        As in :class:`curvskel.Analysis`.
    shape : tuple of int or None
        ``(H, W)`` of an organized cloud.
    units : str
    document : dict
        The ``analysis.json`` content (``Analysis.to_dict()``).
    deformations : list of DeformationView
    origin : str
        Where the result came from (a folder path or "analysis in memory").
    measured : dict of str to (N,) ndarray
        The optional per-point results of a run against a reference that
        ``points.npz`` holds (``MEASURED_LAYERS``): ``displacement``, and with
        M3C2 ``lod95`` and ``significant``.
    level_cluster : (N,) ndarray of int32 or None
        The paper mode's level-curve cluster of each point (None otherwise).
    """

    points: NDArray[np.float64]
    valid: NDArray[np.bool_]
    curvature: NDArray[np.float64]
    levels: NDArray[np.int32]
    region: NDArray[np.int32]
    boundary: NDArray[np.bool_]
    height: NDArray[np.float64]
    shape: tuple[int, int] | None
    units: str
    document: dict
    deformations: list[DeformationView] = field(default_factory=list)
    origin: str = ""
    measured: dict = field(default_factory=dict)
    level_cluster: NDArray[np.int32] | None = None

    @property
    def thresholds(self) -> dict:
        return self.document["thresholds"]

    @property
    def parameters(self) -> dict:
        return self.document["parameters"]

    @property
    def input(self) -> dict:
        return self.document["input"]

    @property
    def edges(self) -> NDArray[np.float64]:
        return np.asarray(self.document["histogram"]["edges"], dtype=np.float64)

    @property
    def density(self) -> NDArray[np.float64]:
        return _floats(self.document["histogram"]["density"])

    @property
    def n_levels(self) -> int:
        return int(self.parameters.get("n_levels", len(self.thresholds["levels"]) + 1))

    @property
    def level_edges(self) -> NDArray[np.float64]:
        return _floats(self.thresholds["levels"])

    @property
    def spacing(self) -> float:
        s = self.parameters.get("spacing")
        return float(s) if s is not None and np.isfinite(s) and s > 0 else 0.0

    @property
    def plane(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Origin and unit normal of the global reference plane."""
        p = self.document["reference_plane"]
        return np.asarray(p["origin"], dtype=np.float64), np.asarray(p["normal"], dtype=np.float64)

    @property
    def label(self) -> str:
        src = self.input.get("source")
        return str(src) if src else self.origin

    def plan(self) -> tuple[NDArray[np.float64], tuple[str, str], bool]:
        """Coordinates of the points seen from above the reference plane.

        Returns ``(xy, (xlabel, ylabel), flip_y)``: the plan coordinates
        ``(N, 2)``, axis labels with units, and whether the vertical axis must
        be inverted so that the surface is seen from the side its normal
        points to (a depth camera's image orientation: y down).
        """
        origin, normal = self.plane
        u = self.units
        k = int(np.argmax(np.abs(normal)))
        if abs(normal[k]) >= np.cos(np.radians(AXIS_VIEW_DEGREES)):
            a, b = [(1, 2), (2, 0), (0, 1)][k]
            names = "xyz"
            return (
                self.points[:, [a, b]],
                (f"{names[a]} [{u}]", f"{names[b]} [{u}]"),
                bool(normal[k] < 0),
            )
        helper = np.eye(3)[int(np.argmin(np.abs(normal)))]
        ax_u = np.cross(normal, helper)
        ax_u /= np.linalg.norm(ax_u)
        ax_v = np.cross(normal, ax_u)
        rel = self.points - origin
        return (
            np.column_stack([rel @ ax_u, rel @ ax_v]),
            (f"u [{u}] (in the reference plane)", f"v [{u}] (in the reference plane)"),
            False,
        )


def _floats(values) -> NDArray[np.float64]:
    """A float array from a JSON list where ``None`` stands for NaN."""
    return np.array([np.nan if v is None else v for v in values], dtype=np.float64)


def _deformations(doc: dict, region: NDArray[np.int32]) -> list[DeformationView]:
    out = []
    for d in doc.get("deformations", []):
        paths = [
            PathView(
                np.asarray(p["indices"], dtype=np.int64),
                _floats(p["distance"]),
                _floats(p["curvature"]),
                _floats(p["height"]),
                float(p["length"]),
                int(p.get("group", 0)),
                bool(p.get("dominant", False)),
                str(p.get("slope_class", "")),
            )
            for p in d.get("paths", [])
        ]
        did = int(d["id"])
        out.append(
            DeformationView(
                id=did,
                kind=str(d["kind"]),
                indices=np.flatnonzero(region == did).astype(np.int64),
                boundary_indices=np.asarray(d["boundary_indices"], dtype=np.int64),
                critical=int(d["critical_point"]["index"]),
                depth=float(d["depth"]["value"]),
                area=float(d["area"]["value"]),
                volume=float(d["volume"]["value"]),
                homogeneous=bool(d["homogeneous"]),
                length_cv=float(d["length_cv"]) if d.get("length_cv") is not None else float("nan"),
                dominant_paths=list(d.get("dominant_paths", [])),
                group_curvature=[
                    np.nan if g is None else float(g) for g in d.get("group_curvature", [])
                ],
                paths=paths,
                paper=d.get("paper"),
            )
        )
    return out


#: Per-point results of a run against a reference, shown when a result has them.
MEASURED_LAYERS = ("displacement", "lod95", "significant")


def _build(doc: dict, arrays, origin: str) -> ResultView:
    points = np.asarray(arrays["points"], dtype=np.float64)
    n = len(points)
    shape = arrays.get("shape")
    if shape is None and doc["input"].get("shape"):
        shape = doc["input"]["shape"]
    shape = tuple(int(s) for s in shape) if shape is not None else None
    region = np.asarray(arrays["region"], dtype=np.int32)
    fields = {
        "valid": bool,
        "curvature": np.float64,
        "level": np.int32,
        "boundary": bool,
        "height": np.float64,
    }
    got = {k: np.asarray(arrays[k], dtype=t) for k, t in fields.items()}
    measured = {k: np.asarray(arrays[k], dtype=np.float64) for k in MEASURED_LAYERS if k in arrays}
    extra = (
        {"level_cluster": np.asarray(arrays["level_cluster"], dtype=np.int32)}
        if "level_cluster" in arrays
        else {}
    )
    for k, v in dict(got, region=region, **measured, **extra).items():
        if v.shape != (n,):
            raise CloudFormatError(
                f"{origin}: per-point array `{k}` has shape {v.shape}; "
                f"expected ({n},) like `points`"
            )
    return ResultView(
        points,
        got["valid"],
        got["curvature"],
        got["level"],
        region,
        got["boundary"],
        got["height"],
        shape,
        str(doc["input"].get("units") or "m"),
        doc,
        _deformations(doc, region),
        origin,
        measured,
        extra.get("level_cluster"),
    )


def _from_analysis(analysis) -> ResultView:
    from ..io.output import point_fields

    arrays = dict(point_fields(analysis), points=analysis.cloud.points)
    if analysis.cloud.shape is not None:
        arrays["shape"] = analysis.cloud.shape
    return _build(analysis.to_dict(), arrays, "analysis in memory")


def _from_folder(path: Path) -> ResultView:
    folder = path.parent if path.is_file() and path.name in RESULT_FILES else path
    if not folder.is_dir():
        raise FileNotFoundError(
            f"result folder {str(folder)!r} does not exist; give a folder written "
            "by curvskel.io.output.write_results (curvskel analyze --out)"
        )
    missing = [name for name in RESULT_FILES if not (folder / name).is_file()]
    if missing:
        raise FileNotFoundError(
            f"result folder {str(folder)!r} has no {' or '.join(missing)}; "
            "it must hold what curvskel.io.output.write_results wrote"
        )
    try:
        doc = json.loads((folder / "analysis.json").read_text(encoding="utf-8"))
        with np.load(folder / "points.npz", allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError) as exc:
        raise CloudFormatError(f"cannot read the result in {str(folder)!r}: {exc}") from exc
    needed = ("points", "valid", "curvature", "level", "region", "boundary", "height")
    absent = [k for k in needed if k not in arrays]
    if absent:
        raise CloudFormatError(
            f"{str(folder / 'points.npz')!r} lacks the array(s) {', '.join(absent)}"
        )
    for key in ("input", "parameters", "thresholds", "histogram", "reference_plane"):
        if key not in doc:
            raise CloudFormatError(
                f"{str(folder / 'analysis.json')!r} has no {key!r} entry; "
                "is it an analysis.json written by curvskel?"
            )
    return _build(doc, arrays, str(folder))


def _deformation(v: ResultView, deformation) -> DeformationView:
    """The deformation of ``v`` with id ``deformation`` (a clear error otherwise)."""
    if isinstance(deformation, bool) or not isinstance(deformation, numbers.Integral):
        raise TypeError(f"`deformation` must be an int (a deformation id); got {deformation!r}")
    if not v.deformations:
        raise ValueError("the analysis found no deformation; there are no paths to plot")
    ids = [d.id for d in v.deformations]
    if int(deformation) not in ids:
        raise ValueError(f"`deformation` must be one of {ids}; got {deformation}")
    return v.deformations[ids.index(int(deformation))]


def as_view(source) -> ResultView:
    """A :class:`ResultView` of an Analysis, a result folder (or its analysis.json), or a view."""
    if isinstance(source, ResultView):
        return source
    if isinstance(source, (str, os.PathLike)):
        return _from_folder(Path(source))
    # an Analysis by what it holds: viz imports no core module, so that Analysis.save can
    # write a report without an import circle
    if all(hasattr(source, a) for a in ("cloud", "curvature", "deformations", "to_dict")):
        return _from_analysis(source)
    raise TypeError(
        "expected a curvskel Analysis or the path of a result folder written by "
        f"write_results; got {type(source).__name__}"
    )
