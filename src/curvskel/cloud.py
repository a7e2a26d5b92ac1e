"""The point-cloud container shared by every stage."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ._validation import as_points, check_positive_int, finite_rows

__all__ = ["PointCloud"]


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A point cloud, unstructured or organized (a sensor's pixel grid).

    Attributes
    ----------
    points : (N, 3) ndarray of float64
        Coordinates, in the cloud's ``units``. For an organized cloud
        ``N = H * W`` in row-major pixel order and invalid pixels hold NaN.
    valid : (N,) ndarray of bool
        True where the point has finite coordinates and takes part in the
        analysis. Unstructured clouds are all valid.
    shape : tuple of int or None
        ``(H, W)`` for an organized cloud, ``None`` for an unstructured one.
    fields : dict of str to (N, ...) ndarray
        Extra per-point properties read from the file (colour, intensity,
        labels ...), aligned with ``points``; carried through to outputs.
    units : str
        Length unit of the coordinates (``"m"`` unless the file or the user
        says otherwise). Every length curvskel reports is in this unit.
    source : str or None
        Where the cloud came from (a path, or a short description).
    viewpoint : (3,) ndarray of float64 or None
        Sensor position used to orient normals; the camera origin for clouds
        read from a depth camera, ``None`` when unknown.
    decimation : int
        Pixel step this organized cloud was taken from its sensor grid with
        (:meth:`decimate`; 1 for the full grid). Recorded in every result.
    acquisition : dict or None
        How a camera frame was turned into points, recorded in every result:
        the ``depth_scale`` used (raw units per metre) and where it came from,
        the intrinsics, ``max_depth``; for a frame from a ROS bag also the
        ``recording``, ``topic``, ``stamp`` (seconds) and ``encoding``.
        For a survey file, its ``format`` (``"las"``, ``"laz"``, ``"e57"``)
        and how its coordinates are stored (LAS: version, point format,
        ``scale``, ``offset``; E57: scans and their point counts).
        ``None`` for clouds read as points from other files.
    up : (3,) ndarray of float64 or None
        The side of the surface that is up, where the source states it and no
        sensor position is known (curvskel's simulated sheets: +z); ``None``
        otherwise (see :func:`curvskel.core.orientation.orientation`).
    """

    points: NDArray[np.float64]
    valid: NDArray[np.bool_]
    shape: tuple[int, int] | None = None
    fields: dict[str, np.ndarray] = field(default_factory=dict)
    units: str = "m"
    source: str | None = None
    viewpoint: NDArray[np.float64] | None = None
    decimation: int = 1
    acquisition: dict | None = None
    up: NDArray[np.float64] | None = None

    @property
    def organized(self) -> bool:
        """True when the cloud is an ``H x W`` sensor grid."""
        return self.shape is not None

    @property
    def n_points(self) -> int:
        """Number of points, valid or not (``H * W`` for organized clouds)."""
        return int(self.points.shape[0])

    @property
    def n_valid(self) -> int:
        """Number of valid points."""
        return int(np.count_nonzero(self.valid))

    @property
    def grid(self) -> NDArray[np.float64]:
        """The ``(H, W, 3)`` view of an organized cloud's points."""
        if self.shape is None:
            raise ValueError(
                "`grid` is only defined for organized clouds; this cloud is unstructured"
            )
        return self.points.reshape(self.shape[0], self.shape[1], 3)

    def describe(self) -> dict:
        """A JSON-ready description of the input (recorded in every result)."""
        return {
            "source": self.source,
            "n_points": self.n_points,
            "n_valid": self.n_valid,
            "organized": self.organized,
            "shape": list(self.shape) if self.shape else None,
            "units": self.units,
            "fields": sorted(self.fields),
            "viewpoint": None if self.viewpoint is None else [float(v) for v in self.viewpoint],
            "decimation": self.decimation,
            "up": None if self.up is None else [float(v) for v in self.up],
            **({} if self.acquisition is None else {"acquisition": self.acquisition}),
        }

    def decimate(self, step: int) -> PointCloud:
        """Every ``step``-th pixel of every ``step``-th row of an organized cloud.

        The way to trade resolution for frame rate on depth frames: the
        analysis costs about the number of pixels, so on the 640 x 480 pressing
        sequence of ``benchmarks/speed/bench_frames.md`` ``step=2`` runs 2.6-3 times faster,
        ``step=3`` about 5 times (30-39 frames/s on its 2-core machine) and
        ``step=4`` 7-10 times, the depth staying within about 0.1 mm of the
        simulated truth; accuracy falls once a deformation covers only a few
        hundred of the kept pixels. Pixels are kept, not averaged: an average
        across a depth edge would invent points between the foreground and the
        background, and the kept pixels keep the sensor's noise, which the
        automatic scale and thresholds are measured on. Pixel ``(r, c)`` of
        the result is pixel ``(step r, step c)`` of this cloud, so a result
        index ``i`` maps back to ``step * (i // W') * W + step * (i % W')``
        (``W'``: the decimated width).

        Parameters
        ----------
        step : int
            Pixel step, at least 1 (1 returns the cloud itself, organized or not).

        Returns
        -------
        PointCloud
            Organized, ``(ceil(H / step), ceil(W / step))``, with the fields
            taken at the same pixels and ``decimation`` multiplied by ``step``.
        """
        step = check_positive_int(step, "step")
        if step == 1:
            return self
        if self.shape is None:
            raise ValueError(
                "only an organized (pixel-grid) cloud can be decimated; this cloud is unstructured "
                "(thin an unstructured cloud with a voxel filter before loading it)"
            )
        h, w = self.shape
        if step >= min(h, w):
            raise ValueError(
                f"`step` = {step} leaves less than 2 pixels along a side of the {h} x {w} grid; "
                f"use a step below {min(h, w)}"
            )

        def take(values):
            grid = values.reshape((h, w) + values.shape[1:])[::step, ::step]
            return np.ascontiguousarray(grid).reshape((-1,) + values.shape[1:])

        rows, cols = -(-h // step), -(-w // step)
        return PointCloud(
            points=take(self.points),
            valid=take(self.valid),
            shape=(rows, cols),
            fields={name: take(v) for name, v in self.fields.items()},
            units=self.units,
            source=self.source,
            viewpoint=self.viewpoint,
            decimation=self.decimation * step,
            acquisition=self.acquisition,
            up=self.up,
        )

    @classmethod
    def from_points(
        cls,
        points,
        *,
        units: str = "m",
        source: str | None = None,
        fields: dict | None = None,
        viewpoint=None,
        up=None,
    ) -> PointCloud:
        """An unstructured cloud from an ``(N, 3)`` array; non-finite points are an error."""
        pts = as_points(points)
        if pts is points:
            pts = pts.copy()  # never alias (and so never let later code mutate) the caller's array
        return cls(
            points=pts,
            valid=np.ones(len(pts), dtype=bool),
            shape=None,
            fields=_check_fields(fields, len(pts)),
            units=units,
            source=source,
            viewpoint=None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64),
            up=None if up is None else np.asarray(up, dtype=np.float64),
        )

    @classmethod
    def from_grid(
        cls,
        grid,
        *,
        units: str = "m",
        source: str | None = None,
        fields: dict | None = None,
        viewpoint=(0.0, 0.0, 0.0),
        up=None,
    ) -> PointCloud:
        """An organized cloud from an ``(H, W, 3)`` array; non-finite pixels become invalid."""
        arr = np.asarray(grid, dtype=np.float64)
        if arr.ndim != 3 or arr.shape[2] != 3:
            raise ValueError(f"`grid` must have shape (H, W, 3); got {arr.shape}")
        h, w = arr.shape[:2]
        pts = np.array(arr.reshape(h * w, 3), dtype=np.float64, copy=True)
        valid = finite_rows(pts)
        pts[~valid] = np.nan
        return cls(
            points=pts,
            valid=valid,
            shape=(h, w),
            fields=_check_fields(fields, h * w),
            units=units,
            source=source,
            viewpoint=None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64),
            up=None if up is None else np.asarray(up, dtype=np.float64),
        )


def _check_fields(fields, n: int) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for name, values in (fields or {}).items():
        arr = np.asarray(values)
        if arr.shape[:1] != (n,):
            raise ValueError(
                f"field {name!r} must have {n} rows, one per point; got shape {arr.shape}"
            )
        out[str(name)] = arr
    return out
