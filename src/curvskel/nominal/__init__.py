"""Inspection against the nominal: a reference scan or the CAD mesh, optionally aligned first.

:func:`analyze_against` is ``curvskel analyze SCAN --reference REF [--align]``:
the reference is read (:func:`read_reference`: a triangle mesh, or any cloud
:func:`curvskel.io.read_cloud` reads), the scan is registered to it when asked
(:func:`curvskel.nominal.registration.register`), and :func:`curvskel.analyze` runs
with the signed distance to the reference as the displacement, exactly as
``curvskel sequence --reference`` uses its reference frame.

A mesh is queried **exactly**, not sampled: the distance of every point is
that to its nearest point on the triangles (:mod:`curvskel._kernels.meshdist`), so the
only error against the designed surface is the tessellation's own (at most
the sagitta :math:`R (1 - \\cos(\\Delta\\theta / 2))` of a facet spanning
:math:`\\Delta\\theta` of a radius-:math:`R` curve).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._kernels.meshdist import MeshQuery
from .._validation import finite_rows
from ..cloud import PointCloud
from ..core.reference import ReferenceSurface, fit_plane
from ..errors import CurvskelWarning
from ..io import as_cloud

__all__ = [
    "MeshReference",
    "mesh_reference",
    "read_reference",
    "read_transform",
    "analyze_against",
    "transform_cloud",
]

#: Scan points that must lie over the reference (not beyond its border).
MIN_OVERLAP = 0.5
#: A median distance to the reference larger than this fraction of the scan's
#: extent means the two are not in the same frame (or not in the same units).
MAX_OFFSET_FRACTION = 0.05
#: Points an M3C2 cylinder is sized to hold (at the scan's mean spacing).
M3C2_POINTS = 30


@dataclass(frozen=True, eq=False)
class MeshReference(ReferenceSurface):
    """A triangle mesh (the CAD model, a reconstructed scan) to measure displacement from.

    Build it with :func:`mesh_reference` or :func:`read_reference`.

    Attributes
    ----------
    points : (F, 3) ndarray of float64
        The triangles' centroids (what a cloud reference's points are).
    normals : (F, 3) ndarray of float64
        Their unit face normals (outward for a closed mesh).
    source : str or None
    query : MeshQuery
        The exact nearest-point search over the triangles.
    watertight : bool
        Whether the mesh is closed: its normals then point out of the part
        (:func:`curvskel.io._mesh.clean_mesh`); an open surface's sign is its
        winding's.
    """

    query: MeshQuery = None  # type: ignore[assignment]  # a default only to follow `source`; always given
    watertight: bool = False

    def displacement(self, points, valid=None) -> NDArray[np.float64]:
        """Signed distance of each point to the mesh: positive outside (along the outward
        normals), negative inside; NaN for invalid points and for points beyond the
        mesh's open border (see :meth:`curvskel._kernels.meshdist.MeshQuery.signed_distance`)."""
        pts = np.asarray(points, dtype=np.float64)
        ok = finite_rows(pts) if valid is None else np.asarray(valid, dtype=bool)
        out = np.full(len(pts), np.nan)
        idx = np.flatnonzero(ok)
        d, _, _, outside = self.query.signed_distance(pts[idx])
        out[idx] = np.where(outside, np.nan, d)
        return out

    def to_dict(self) -> dict:
        return {
            "kind": "mesh",
            "source": self.source,
            "n_faces": int(len(self.query.faces)),
            "n_vertices": int(len(self.query.vertices)),
            "watertight": self.watertight,
            "distance": "exact point-to-triangle",
            "sign": "outward normals" if self.watertight else "face winding (open surface)",
        }


def mesh_reference(mesh, *, source: str | None = None) -> MeshReference:
    """The :class:`MeshReference` of a ``trimesh.Trimesh`` or a ``(vertices, faces)`` pair.

    Examples
    --------
    >>> import numpy as np
    >>> ref = mesh_reference((np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]]), np.array([[0, 1, 2]])))
    >>> ref.displacement(np.array([[0.2, 0.2, 0.5], [0.2, 0.2, -0.1], [3.0, 0.2, 0.0]])).round(3).tolist()
    [0.5, -0.1, nan]
    """
    from ..io._mesh import clean_mesh

    if isinstance(mesh, tuple) and len(mesh) == 2:
        vertices, faces = (np.asarray(a) for a in mesh)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"`faces` must have shape (F, 3) with F >= 1; got {faces.shape}")
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"`vertices` must have shape (V, 3); got {vertices.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError(
                f"`faces` index vertices 0..{len(vertices) - 1}; got {faces.min()}..{faces.max()}"
            )
        try:
            import trimesh
        except ImportError:  # the arrays as they are: no cleaning, winding as given
            q = MeshQuery(vertices, faces)
            return MeshReference(q.centroids, q.face_normals, source, q, False)
        mesh = trimesh.Trimesh(vertices, faces, process=True)
    if not hasattr(mesh, "faces") or not hasattr(mesh, "vertices"):
        raise TypeError(
            f"`mesh` must be a trimesh.Trimesh or a (vertices, faces) pair; got {type(mesh).__name__}"
        )
    if len(mesh.faces) == 0:
        raise ValueError(
            "the mesh has no faces; a point cloud is a cloud reference (pass it as points)"
        )
    mesh = clean_mesh(mesh, name=source or "the mesh")
    q = MeshQuery(mesh.vertices, mesh.faces)
    return MeshReference(q.centroids, q.face_normals, source, q, bool(mesh.is_watertight))


def read_reference(
    path, *, units: str | None = None, max_points: int | None = None, decimate: int = 1, **camera
):
    """A reference read from a file: a :class:`MeshReference` for a mesh (STL, OBJ, OFF, glTF, PLY
    with faces; needs ``curvskel[nominal]``), else the :class:`~curvskel.cloud.PointCloud` (any
    format :func:`curvskel.io.read_cloud` reads; a depth image with the scan's ``camera`` options,
    ``intrinsics``, ``depth_scale``, ``max_depth``, and decimated as it is)."""
    from ..io import read_cloud
    from ..io._common import check_file
    from ..io._mesh import is_mesh_file, read_mesh

    check_file(path)
    if is_mesh_file(path):
        return mesh_reference(read_mesh(path), source=str(path))
    cloud = read_cloud(
        path,
        units=units,
        max_points=max_points,
        **{k: v for k, v in camera.items() if v is not None},
    )
    return cloud.decimate(decimate) if cloud.organized else cloud


def read_transform(path) -> NDArray[np.float64]:
    """A 4 x 4 (or 3 x 4) rigid transform from a text file (whitespace or commas), ``.npy`` or JSON.

    Raises
    ------
    ValueError
        If the file does not hold a rigid transform (see :func:`curvskel.nominal.registration.check_rigid`).
    """
    import json

    from ..errors import CloudFormatError
    from ..io._common import check_file
    from .registration import check_rigid

    p = check_file(path)
    try:
        if p.suffix.lower() == ".npy":
            m = np.load(p, allow_pickle=False)
        elif p.suffix.lower() == ".json":
            doc = json.loads(p.read_text(encoding="utf-8"))
            m = np.asarray(
                doc.get("matrix", doc) if isinstance(doc, dict) else doc, dtype=np.float64
            )
        else:
            text = p.read_text(encoding="utf-8").replace(",", " ")
            m = np.array(
                [
                    [float(v) for v in line.split()]
                    for line in text.splitlines()
                    if line.strip() and not line.lstrip().startswith("#")
                ]
            )
    except (ValueError, OSError, TypeError) as exc:
        raise CloudFormatError(
            f"{str(path)!r}: cannot read a 4 x 4 matrix from it ({exc})"
        ) from None
    return check_rigid(m, name=f"--init {p.name}")


def transform_cloud(cloud: PointCloud, matrix) -> PointCloud:
    """``cloud`` moved by the rigid ``matrix`` (its viewpoint and normal fields too)."""
    from .registration import transform_points

    m = np.asarray(matrix, dtype=np.float64)
    fields = dict(cloud.fields)
    if all(k in fields for k in ("nx", "ny", "nz")):
        n = (
            np.column_stack([fields["nx"], fields["ny"], fields["nz"]]).astype(np.float64)
            @ m[:3, :3].T
        )
        fields.update(nx=n[:, 0], ny=n[:, 1], nz=n[:, 2])
    vp = None if cloud.viewpoint is None else transform_points(cloud.viewpoint[None], m)[0]
    return dataclasses.replace(
        cloud, points=transform_points(cloud.points, m), fields=fields, viewpoint=vp
    )


def _coverage(cloud: PointCloud, reference, up) -> tuple[float, float]:
    """Share of the scan's valid points over the reference, and their median distance to it."""
    pts = cloud.points[cloud.valid]
    if isinstance(reference, MeshReference):
        d = reference.displacement(pts)
        over = np.isfinite(d)
        return float(over.mean()), float(np.median(np.abs(d[over]))) if over.any() else np.inf
    from scipy.spatial import cKDTree

    from ..core.neighbors import point_spacing

    ref_pts = reference.points[reference.valid]
    dist, j = cKDTree(ref_pts).query(pts, k=1, workers=-1)
    along = (pts - ref_pts[j]) @ up
    sideways = np.sqrt(np.maximum(dist * dist - along * along, 0.0))
    from .registration import OVERLAP_SPACINGS

    over = sideways <= OVERLAP_SPACINGS * point_spacing(ref_pts)
    return float(over.mean()), float(np.median(np.abs(along[over]))) if over.any() else np.inf


def _check_facing(reference: MeshReference, points, viewpoint) -> None:
    """Warn when an open mesh's faces point away from the sensor that saw the scan."""
    import warnings

    pts = points[:: max(1, len(points) // 5_000)]
    _, q, normal, outside = reference.query.signed_distance(pts)
    facing = ((viewpoint - q) * normal).sum(axis=1)[~outside]
    if facing.size and np.median(facing) < 0:
        warnings.warn(
            "the mesh's faces point away from the sensor that took the scan (an open surface keeps "
            "its winding's sign), so dents would read as bulges; export the mesh with its faces "
            "wound towards the outside of the part",
            CurvskelWarning,
            stacklevel=3,
        )


def _is_mesh_pair(reference) -> bool:
    """Whether ``reference`` is a ``(vertices, faces)`` pair: two arrays, the second of
    integer vertex indices (a cloud of two points would hold floats, and is too small)."""
    if not (isinstance(reference, tuple) and len(reference) == 2):
        return False
    faces = np.asarray(reference[1])
    return faces.ndim == 2 and faces.dtype.kind in "iu"


def analyze_against(
    data,
    reference,
    *,
    align: bool = False,
    init=None,
    distance: str = "nearest",
    registration_error: float = 0.0,
    reference_radius: float | None = None,
    rng: int = 0,
    **options,
):
    """Analyse a scan against its nominal: a reference scan or the CAD mesh, aligned first if asked.

    Parameters
    ----------
    data : PointCloud or array_like
        The scan (anything :func:`curvskel.analyze` takes).
    reference : MeshReference, PointCloud, array_like, trimesh.Trimesh, (vertices, faces), str or os.PathLike
        The nominal surface: a mesh (queried exactly, sign from its outward
        normals) or an undeformed cloud (its local surface: neighbourhood
        centroids and PCA normals, as ``sequence --reference``); a path is
        read with :func:`read_reference`.
    align : bool, optional
        Register the scan to the reference first (trimmed point-to-plane
        ICP, :func:`curvskel.nominal.registration.register`); the analysis and its
        outputs are then in the reference's frame.
    init : (4, 4) array_like of float, optional
        The scan -> reference transform: with ``align`` the first guess the
        registration refines, without it applied as given.
    distance : {"nearest", "m3c2"}, optional
        ``"nearest"``: the distance to the reference surface as above.
        ``"m3c2"``: M3C2 distances between the two clouds with their 95 % level
        of detection (py4dgeo, ``curvskel[m3c2]``; cloud references only):
        normals at the neighbourhood radius (given or automatic), cylinders
        holding about ``M3C2_POINTS`` points; the distance is the
        displacement, and the per-point ``m3c2_distance``, ``lod95`` and
        ``significant`` (``|distance| > lod95``) are added to the cloud's
        fields (written to ``points.npz`` and ``points.ply``).
    registration_error : float, optional
        Added to every LoD95 (M3C2's registration term), in the cloud's units.
    reference_radius : float, optional
        A reference cloud's local surface is its neighbourhood centroids and
        normals, by default at the scan's neighbourhoods (as ``sequence
        --reference``). On a curved part a centroid lies inside the surface by
        about :math:`r^2 / (4 R)` (radius :math:`R`); a smaller radius (two or
        three of the reference's point spacings) trades that bias for a little
        noise.
    rng : int, optional
    **options
        Passed to :func:`curvskel.analyze` (``k``, ``radius``, ``min_depth`` ...).

    Returns
    -------
    Analysis
        With ``displacement`` the signed distance to the reference, and in
        ``parameters``: ``nominal`` (the reference: kind, source, how it is
        queried) and ``alignment`` (the transform, its residual, or None).

    Raises
    ------
    ValueError
        If fewer than ``MIN_OVERLAP`` of the scan's points lie over the
        reference, or their median distance to it exceeds
        ``MAX_OFFSET_FRACTION`` of the scan's extent (not the same frame or
        units: align them), or ``init`` is not rigid.
    """
    from ..core.pipeline import analyze, reference_surface
    from .registration import check_rigid, register

    cloud = as_cloud(data)
    if isinstance(reference, (str, Path)):
        reference = read_reference(reference, units=cloud.units)
    elif (hasattr(reference, "faces") and hasattr(reference, "vertices")) or _is_mesh_pair(
        reference
    ):
        reference = mesh_reference(reference)
    elif not isinstance(reference, ReferenceSurface):
        reference = as_cloud(reference, units=cloud.units)
    if isinstance(reference, PointCloud) and reference.units != cloud.units:
        raise ValueError(
            f"the reference is in {reference.units} and the scan in {cloud.units}; "
            "give both in the same units (--units)"
        )
    alignment = None
    if init is not None:
        init = check_rigid(init)
    if align:
        if isinstance(reference, PointCloud):
            nb = (
                {"radius": reference_radius}
                if reference_radius is not None
                else {
                    k: options[k] for k in ("k", "radius", "window") if options.get(k) is not None
                }
            )
            target = reference_surface(reference, rng=rng, **nb)
        else:
            target = reference
        reg = register(cloud.points[cloud.valid], target, init=init, rng=rng)
        cloud = transform_cloud(cloud, reg.matrix)
        alignment = reg.to_dict()
    elif init is not None:
        cloud = transform_cloud(cloud, init)
        alignment = {
            "matrix": init.tolist(),
            "init": "given",
            "method": "given transform, not refined",
        }
    if (
        alignment is not None
        and isinstance(reference, PointCloud)
        and reference.organized
        and reference_radius is None
        and distance == "nearest"
    ):
        # a moved frame no longer sees along the reference's rays: measured to its nearest points,
        # the reference's surface as a fixed camera's (the pixel itself where curved or quantized)
        from ..core.change import pixel_reference
        from ..core.scale import choose_radius

        nb = {k: options[k] for k in ("k", "radius", "window") if options.get(k) is not None}
        if not nb:
            nb = {
                "radius": choose_radius(
                    reference.points, valid=reference.valid, rng=rng, shape=reference.shape
                ).radius
            }
        reference = pixel_reference(reference).nearest_surface(nb, rng)
    sample = cloud.points[cloud.valid]
    up = None if cloud.viewpoint is None else cloud.viewpoint - sample.mean(axis=0)
    normal = fit_plane(sample[:: max(1, len(sample) // 20_000)], up=up).normal
    if not isinstance(reference, MeshReference) and isinstance(reference, ReferenceSurface):
        covered, offset = 1.0, 0.0  # a surface built by the caller: trusted as given
    else:
        covered, offset = _coverage(cloud, reference, normal)
    extent = float(np.ptp(sample, axis=0).max())
    if (
        isinstance(reference, MeshReference)
        and not reference.watertight
        and cloud.viewpoint is not None
    ):
        _check_facing(reference, sample, cloud.viewpoint)
    hint = (
        "align them with --align (align=True)"
        if not align
        else "give a first guess that puts the scan roughly in place (--init FILE, init=)"
    )
    if covered < MIN_OVERLAP:
        raise ValueError(
            f"the reference does not overlap the scan: only {covered:.0%} of the scan's points lie "
            f"over it (at least {MIN_OVERLAP:.0%} must); are they the same part in the same frame? "
            f"{hint}"
        )
    if offset > MAX_OFFSET_FRACTION * extent:
        raise ValueError(
            f"the scan lies a median {offset:.4g} {cloud.units} from the reference, "
            f"{offset / extent:.0%} of its extent: not the same frame or not the same units; {hint}"
        )
    m3c2 = None
    if reference_radius is not None and distance == "nearest":
        if not isinstance(reference, PointCloud):
            raise ValueError(
                "`reference_radius` (--reference-radius) applies to a reference cloud; a mesh is "
                "queried exactly"
            )
        from .._validation import check_positive

        reference = reference_surface(
            reference,
            radius=check_positive(reference_radius, "reference_radius"),
            direction=normal,
            viewpoint=cloud.viewpoint,
            units=cloud.units,
        )
    if distance == "m3c2":
        cloud, reference, m3c2 = _m3c2_reference(
            cloud, reference, normal, extent, registration_error, rng, options
        )
    elif distance != "nearest":
        raise ValueError(f"`distance` must be 'nearest' or 'm3c2'; got {distance!r}")
    source = getattr(reference, "source", None)
    result = analyze(cloud, reference=reference, rng=rng, **options)
    nominal = (
        reference.to_dict()
        if isinstance(reference, MeshReference)
        else {
            "kind": "cloud",
            "source": source,
            "distance": "point-to-plane to the nearest neighbourhood centroid of the reference",
        }
    )
    if m3c2 is not None:
        nominal.update(m3c2)
    nominal.update(covered_fraction=covered, median_distance=offset)
    params = {**result.parameters, "nominal": nominal, "alignment": alignment}
    return dataclasses.replace(result, parameters=params)


def _m3c2_reference(cloud, reference, normal, extent, registration_error, rng, options):
    """The scan with its M3C2 fields, the displacement (significant changes only) as a
    reference, and what to record of it."""
    from .._validation import check_positive
    from ..core.scale import choose_radius
    from ._m3c2 import FixedDisplacement, m3c2_distances

    if not isinstance(reference, PointCloud):
        raise ValueError(
            "--distance m3c2 compares two clouds, and the reference is a mesh; measure against a "
            "mesh with the default distance (exact to its triangles), or give a reference scan"
        )
    registration_error = (
        check_positive(registration_error, "registration_error") if registration_error else 0.0
    )
    choice = choose_radius(cloud.points, valid=cloud.valid, rng=rng, shape=cloud.shape)
    radius = options.get("radius") or choice.radius
    # the cylinder holds about M3C2_POINTS points (Lague et al.: 30 for a stable mean and spread)
    cyl = float(min(radius, choice.spacing * np.sqrt(M3C2_POINTS / np.pi)))
    pts = cloud.points[cloud.valid]
    d, lod = m3c2_distances(
        pts,
        reference.points[reference.valid],
        cyl_radius=cyl,
        normal_radius=radius,
        max_distance=0.25 * extent,
        orientation=normal,
        registration_error=registration_error,
    )
    full_d, full_lod = np.full(cloud.n_points, np.nan), np.full(cloud.n_points, np.nan)
    full_d[cloud.valid], full_lod[cloud.valid] = d, lod
    with np.errstate(invalid="ignore"):
        significant = np.abs(full_d) > full_lod
    fields = {
        **cloud.fields,
        "m3c2_distance": full_d,
        "lod95": full_lod,
        "significant": significant,
    }
    cloud = dataclasses.replace(cloud, fields=fields)
    fixed = FixedDisplacement(pts[:1], normal[None], reference.source, full_d)
    ok = np.isfinite(lod)
    record = {
        "distance": "M3C2 (py4dgeo)",
        "m3c2": {
            "cyl_radius": cyl,
            "normal_radius": float(radius),
            "max_distance": 0.25 * extent,
            "registration_error": registration_error,
            "median_lod95": float(np.median(lod[ok])) if ok.any() else None,
            "significant_fraction": float(significant[cloud.valid].mean()),
            "undefined_fraction": float(1.0 - ok.mean()),
        },
    }
    return cloud, fixed, record
