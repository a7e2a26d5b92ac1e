"""What :func:`~curvskel.core.pipeline.analyze` returns: an :class:`Analysis` of the whole
cloud and a :class:`Deformation` per region found (its footprint, skeleton and description)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..cloud import PointCloud
from .curvature import CurvatureField
from .describe import DeformationDescription
from .level_clusters import LevelClusters
from .paper import PaperDescription
from .reference import Plane
from .regions import Region
from .skeleton import Skeleton
from .threshold import CurvatureHistogram, Thresholds

if TYPE_CHECKING:
    from ..contact._estimate import ContactEstimate

__all__ = ["Analysis", "Deformation"]


#: A rejection reason (:class:`~curvskel.core.footprint.Rejection`) as the summary says it.
_REJECTED_WORDS = {
    "too_small": "smaller than min_points",
    "too_shallow": "shallower than the ring's noise allows",
    "merged": "the same deformation at another scale",
    "no_rim": "with no ring of surface around",
    "rim_not_one_surface": "whose ring spans two surfaces",
    "not_surrounded": "along a surface's edge, another surface in place of the ring",
    "degenerate": "with no finite depth",
}


@dataclass(frozen=True, eq=False)
class Deformation:
    """One deformation: its footprint, skeleton and descriptors.

    Attributes
    ----------
    id : int
        0 for the deformation with the highest-curvature seed, and so on.
    region : Region
        Footprint, boundary and critical point (see :class:`curvskel.core.regions.Region`).
    skeleton : Skeleton
        Minimum paths from the critical point to the boundary.
    description : DeformationDescription
        Depth, area, volume, ellipse, path statistics.
    paper : PaperDescription or None
        With ``method="paper"``: the gradient paths across the level curves,
        their profiles, curvature slopes and branches, and the same reading
        along the minimum paths (``paper.minimum``) (else None).
    surface : int
        The surface of the scene it lies on (``Analysis.surfaces``).
    contact : ContactEstimate or None
        Its contact mechanics, when asked for (:func:`curvskel.contact.with_contact`).
    critical_xyz : tuple of 3 float or None
        Coordinates of the critical point, in ``units``.
    critical_curvature : float or None
        Curvature at the critical point.
    units : str or None
        Length unit of every measure (the cloud's).

    The last three are filled by the :class:`Analysis` that holds the deformation (from its
    cloud and curvature), so that :meth:`to_dict` needs no argument; None in a deformation
    built by hand until it is put into an Analysis.
    """

    id: int
    region: Region
    skeleton: Skeleton
    description: DeformationDescription
    paper: PaperDescription | None = None
    surface: int = 0
    contact: ContactEstimate | None = None
    critical_xyz: tuple[float, float, float] | None = None
    critical_curvature: float | None = None
    units: str | None = None

    def __repr__(self) -> str:
        from ._display import deformation_repr

        return deformation_repr(self)

    def _repr_html_(self) -> str:
        from ._display import deformation_html

        return deformation_html(self)

    @property
    def critical_point(self) -> int:
        return self.region.critical

    def located(self, points, curvature, units: str) -> Deformation:
        """This deformation with the critical point's coordinates and curvature read off the
        cloud's ``points`` (N, 3) and ``curvature`` (N,) its indices refer to, and their ``units``."""
        k = self.region.critical
        return replace(
            self,
            critical_xyz=tuple(np.asarray(points)[k].tolist()),
            critical_curvature=float(np.asarray(curvature)[k]),
            units=units,
        )

    def to_dict(self) -> dict:
        """The deformation's entry of ``analysis.json`` (JSON-ready)."""
        if self.units is None:
            raise ValueError(
                f"deformation {self.id} does not know its cloud: it was not made by analyze(); "
                "call `deformation.located(points, curvature, units)` first"
            )
        d = self.description
        r = self.region
        units = self.units
        out = {
            "id": self.id,
            "surface": self.surface,
            "kind": d.kind,
            "n_points": int(r.indices.size),
            "critical_point": {
                "index": int(r.critical),
                "xyz": list(self.critical_xyz),  # type: ignore[arg-type]  # located() sets it with units
                "curvature": self.critical_curvature,
            },
            "seed_index": int(r.seed_index),
            "scale": {"value": r.radius, "unit": units},
            "significance": r.significance,
            "boundary_indices": r.boundary_indices.tolist(),
            "n_boundary": int(r.boundary_indices.size),
            "depth": {"value": d.depth, "unit": units},
            "area": {"value": d.area, "unit": f"{units}^2"},
            "volume": {"value": d.volume, "unit": f"{units}^3"},
            "centroid": {"value": d.centroid.tolist(), "unit": units},
            "ellipse": {
                "semi_axes": d.axes.tolist(),
                "unit": units,
                "directions": d.axis_directions.tolist(),
            },
            "reference_plane": r.plane.to_dict(),
            "noise": {"value": r.noise, "unit": units},
            "path_lengths": {"value": d.path_lengths.tolist(), "unit": units},
            "length_cv": d.length_cv,
            "homogeneous": d.homogeneous,
            "shape": "homogeneous" if d.homogeneous else "heterogeneous",
            "group_curvature": d.group_curvature,
            "dominant_paths": d.dominant_paths,
            "paths": [p.to_dict() for p in d.paths],
        }
        if self.paper is not None:
            out["paper"] = self.paper.to_dict()
        if self.contact is not None:
            out["contact"] = self.contact.to_dict()
        return out


@dataclass(frozen=True, eq=False)
class Analysis:
    """Everything :func:`analyze` computed, aligned with the input's point order.

    Attributes
    ----------
    cloud : PointCloud
        The input (organized clouds keep their pixel order, invalid pixels NaN).
    parameters : dict
        Every parameter actually used, automatic choices included, and the
        curvskel version: enough to repeat the run exactly.
    curvature : CurvatureField
        Per-point curvature, normals and eigenvalues.
    histogram : CurvatureHistogram
        The normalised curvature histogram (Eq. 7).
    thresholds : Thresholds
        ``otsu`` (:math:`\\varepsilon_{otsu}`), ``noise_floor``, ``seed`` and
        ``boundary`` (the hysteresis pair actually used) and ``levels`` (lower
        edges of the curvature levels); ``to_dict()`` is ``analysis.json``'s entry.
    levels : (N,) ndarray of int32
        Curvature level per point (0 = flat, -1 = undefined).
    region : (N,) ndarray of int32
        Deformation id per point, -1 = none.
    boundary : (N,) ndarray of bool
        Boundary points of the deformations.
    height : (N,) ndarray of float64
        Signed height above the global reference plane (NaN where invalid).
    plane : Plane
        The global reference plane.
    deformations : list of Deformation
    rejected : dict of str to int
        Curvature candidates rejected, by reason.
    timings : dict of str to float
        Seconds per stage, numba's compilation of the kernels left out (a first run's,
        :mod:`curvskel._kernels.compiling`).
    displacement : (N,) ndarray of float64 or None
        Signed displacement from the reference surface, when one was given.
    level_clusters : LevelClusters or None
        With ``method="paper"``: the level curves as connected clusters and
        their nesting (:func:`~curvskel.core.level_clusters.level_clusters`).
    surface : (N,) ndarray of int32 or None
        The scene's surface per point (:mod:`curvskel.core.surfaces`), -1 for
        invalid points and outliers; None where the cloud was analysed whole
        (the paper mode, a reference, a survey plan, ``surface="whole"``).
    surfaces : tuple of Surface
        The scene's surfaces, analysed and excluded (with why).
    n_outliers : int
        Valid points on no surface (isolated points and small clusters), left
        out of every statistic.
    compile_s : float
        Seconds this call spent compiling numba kernels (0 once they are in numba's
        cache: every run after an installation's first), apart from ``timings``.
    """

    cloud: PointCloud
    parameters: dict
    curvature: CurvatureField
    histogram: CurvatureHistogram
    thresholds: Thresholds
    levels: NDArray[np.int32]
    region: NDArray[np.int32]
    boundary: NDArray[np.bool_]
    height: NDArray[np.float64]
    plane: Plane
    deformations: list[Deformation] = field(default_factory=list)
    rejected: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)
    displacement: NDArray[np.float64] | None = None
    level_clusters: LevelClusters | None = None
    surface: NDArray[np.int32] | None = None
    surfaces: tuple = ()
    n_outliers: int = 0
    compile_s: float = 0.0

    def __post_init__(self):
        # each deformation carries where its critical point is in this analysis's cloud
        pts, c, units = self.cloud.points, self.curvature.curvature, self.cloud.units
        object.__setattr__(
            self, "deformations", [d.located(pts, c, units) for d in self.deformations]
        )

    @property
    def n_deformations(self) -> int:
        return len(self.deformations)

    def __repr__(self) -> str:
        from ._display import analysis_repr

        return analysis_repr(self)

    def _repr_html_(self) -> str:
        from ._display import analysis_html

        return analysis_html(self)

    def save(self, out, *, report: bool = False, las: bool | None = None) -> list:
        """Write the result folder ``out`` as ``curvskel analyze --out`` does (whole or not at all:
        :func:`curvskel.io._save.save_analysis`); ``report=True`` adds ``report.html``
        (``curvskel[report]``). Returns the files written."""
        from ..io._save import save_analysis

        return save_analysis(self, out, report=report, las=las)

    def summary(self) -> str:
        """A few human-readable lines."""
        u = self.cloud.units
        p = self.parameters
        lines = [
            f"{self.cloud.n_valid} valid points ({'organized ' + 'x'.join(map(str, self.cloud.shape)) if self.cloud.shape is not None else 'unstructured'}), "
            f"neighbourhood {p['neighborhood']['method']} {p['neighborhood']['value']:g}"
            f"{' ' + u if p['neighborhood']['method'] == 'radius' else ''}"
            f"{' (automatic)' if p['neighborhood']['automatic'] else ''}, "
            f"Otsu threshold {self.thresholds.otsu:.3g}, seed {self.thresholds.seed:.3g}"
        ]
        analysed = [s for s in self.surfaces if s.excluded is None]
        if len(self.surfaces) > 1 or self.n_outliers:
            lines.append(
                f"{len(analysed)} surface(s) analysed of {len(self.surfaces)} found"
                f"{f', {self.n_outliers} outlier points left out' if self.n_outliers else ''}"
            )
        if not self.deformations:
            lines.append("no deformation: " + self.why_nothing())
        for d in self.deformations:
            s = d.description
            lines.append(
                f"deformation {d.id}: {s.kind}, depth {s.depth * 1000:.2f} m{u}, area {s.area * 1e4:.2f} c{u}^2, "
                f"volume {s.volume * 1e6:.2f} c{u}^3, {d.region.indices.size} points, "
                f"{len(s.paths)} paths, {'homogeneous' if s.homogeneous else 'heterogeneous'} "
                f"(length CV {s.length_cv:.2f})"
                if u == "m"
                else f"deformation {d.id}: {s.kind}, depth {s.depth:.4g} {u}, area {s.area:.4g} {u}^2, "
                f"volume {s.volume:.4g} {u}^3, {d.region.indices.size} points, {len(s.paths)} paths, "
                f"{'homogeneous' if s.homogeneous else 'heterogeneous'} (length CV {s.length_cv:.2f})"
            )
        return "\n".join(lines)

    def why_nothing(self) -> str:
        """Why nothing was found: the largest curvature reached against the seed it needed,
        and the candidates by rejection reason (in words, the key in brackets)."""
        analysed = [s for s in self.surfaces if s.excluded is None and s.peak_curvature is not None]
        if len(analysed) > 1:
            peaks = [(s.peak_curvature, s.seed_threshold) for s in analysed]
            reached = ", ".join(
                f"surface {s.id} {s.peak_curvature:.3g} / {s.seed_threshold:.3g}"
                for s in analysed[:5]
            )
            reached = f"largest curvature against the seed threshold: {reached}"
        else:
            c = self.curvature.curvature
            peaks = [
                (
                    float(np.nanmax(c)) if np.isfinite(c).any() else float("nan"),
                    self.thresholds.seed,
                )
            ]
            reached = (
                f"largest curvature {peaks[0][0]:.3g} against a seed threshold of {peaks[0][1]:.3g}"
            )
        rejected = {k: v for k, v in self.rejected.items() if v and k != "split"}
        seeded = any(p >= t for p, t in peaks) or bool(rejected)
        text = (
            "candidates were found, none kept"
            if seeded
            else "nothing stands out of the surface noise"
        ) + f" ({reached}"
        if rejected:
            text += "; rejected: " + ", ".join(
                f"{v} {_REJECTED_WORDS.get(k, k)} ({k})" for k, v in sorted(rejected.items())
            )
        return text + ")"

    def to_dict(self) -> dict:
        """The ``analysis.json`` document (JSON-ready)."""
        out = {
            "curvskel_version": __version__,
            "input": self.cloud.describe(),
            "parameters": self.parameters,
            "thresholds": self.thresholds.to_dict(),
            "histogram": {
                "bins": self.histogram.bins,
                "edges": self.histogram.edges.tolist(),
                "density": self.histogram.density.tolist(),
                "n_points": self.histogram.n_points,
            },
            "reference_plane": self.plane.to_dict(),
            "n_degenerate": self.curvature.n_degenerate,
            "n_deformations": self.n_deformations,
            "rejected_candidates": self.rejected,
            "timings_s": self.timings,
            "compile_s": self.compile_s,
            "deformations": [d.to_dict() for d in self.deformations],
        }
        if self.surface is not None:
            out["surfaces"] = [s.to_dict(self.cloud.units) for s in self.surfaces]
            out["n_outliers"] = self.n_outliers
        if not self.deformations:
            out["why_nothing"] = self.why_nothing()
        if self.level_clusters is not None:
            out["level_clusters"] = self.level_clusters.to_dict()
        return out
