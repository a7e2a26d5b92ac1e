"""Rigid registration of a scan to its reference: trimmed point-to-plane ICP.

A dent is exactly what must not pull the fit, so the fit is robust: each
iteration keeps only the correspondences whose point-to-plane residual lies
within ``trim_sigmas`` robust standard deviations of the median (and none
beyond the reference's border), as the trimmed ICP of Chetverikov et al.
[1]_ but with the overlap found from the residuals' own spread rather than
given. The step is the linearised point-to-plane least squares of Chen and
Medioni [2]_, solved in coordinates scaled by the scan's extent and with the
directions the reference's shape does not fix (a plane's in-plane slide, a
cylinder's roll) left out, so they stay at the first guess instead of
drifting on noise.

Why not a library: Open3D's ``registration_icp`` (a 400 MB wheel) offers
robust kernels but no trimming and no report of unconstrained directions;
``trimesh.registration.icp`` is point-to-point and untrimmed, so a dent pulls
it. This module is numpy and a kd-tree, tested against known transforms and
the Cramer-Rao bound of the pose (``tests/test_nominal.py``).

References
----------
.. [1] D. Chetverikov, D. Svirko, D. Stepanov and P. Krsek, "The Trimmed
   Iterative Closest Point algorithm", Proc. 16th International Conference on
   Pattern Recognition, vol. 3, 545-548, 2002. https://doi.org/10.1109/ICPR.2002.1047997
.. [2] Y. Chen and G. Medioni, "Object modelling by registration of multiple
   range images", Image and Vision Computing 10(3), 145-155, 1992.
   https://doi.org/10.1016/0262-8856(92)90066-C
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .._kernels.stats import median
from .._validation import as_points, check_positive, check_positive_int
from ..core.reference import PLANE_TRIM_SIGMAS, ReferenceSurface
from ..errors import CurvskelWarning

__all__ = [
    "Registration",
    "register",
    "check_rigid",
    "transform_points",
    "REGISTRATION_SAMPLE",
    "UNCONSTRAINED_RATIO",
    "RIGID_TOLERANCE",
]

#: Scan points the final ICP runs on (a seeded sample of the valid points).
REGISTRATION_SAMPLE = 50_000
#: Points of the coarse runs that choose among the first guesses.
_COARSE_SAMPLE = 3_000
_COARSE_ITERATIONS = 12
#: The identity wins over a principal-axes guess unless that fits this many times better
#: (a part symmetric under a half turn fits both ways; a scan is usually roughly in place).
IDENTITY_PREFERENCE = 2.0
#: The identity's coarse fit keeping this share of the points means the scan was in place.
_IN_PLACE_FRACTION = 0.8
#: A direction of the 6-D motion whose curvature of the cost is below this
#: fraction of the largest is not fixed by the reference's shape and is left out
#: (a plane's slide, a cylinder's roll: exactly 0 on a mesh; the noise of a
#: cloud's normals makes it ~1e-4, and the least squares then find the slide
#: to within the noise / (sqrt(N) x the normals' tilt)).
UNCONSTRAINED_RATIO = 1e-6
#: A given ``init`` is rigid when its 3 x 3 part is orthonormal to this tolerance.
RIGID_TOLERANCE = 1e-6
#: Correspondences to a reference cloud farther sideways than this many of its
#: spacings are beyond its border.
OVERLAP_SPACINGS = 3.0
#: Neighbours the residuals are averaged over to find a deformation's faint tail.
SMOOTH_NEIGHBORS = 24
_MAD_TO_SIGMA = 1.4826


@dataclass(frozen=True, eq=False)
class Registration:
    """The rigid transform that brings a scan onto its reference.

    Attributes
    ----------
    matrix : (4, 4) ndarray of float64
        Homogeneous transform, reference-frame point = ``matrix @ [x, y, z, 1]``.
    rotation_deg : float
        Angle of its rotation, in degrees.
    translation : (3,) ndarray of float64
    residual : float
        Robust standard deviation (1.4826 MAD) of the point-to-plane residuals
        of the inliers at the end: the noise plus what the reference does not model.
    rms : float
        Root mean square of the inliers' residuals.
    inlier_fraction : float
        Share of the sampled points kept by the trimming at the end (the dent,
        points beyond the reference's border and outliers are left out).
    n_points : int
        Scan points the final fit used.
    iterations : int
    converged : bool
    init : str
        The first guess the result grew from: ``"identity"``, ``"principal axes"``
        or ``"given"``.
    unconstrained : int
        Directions of motion the reference's shape does not fix (0 for a part
        that holds the scan in place; 3 for a plane), left at the first guess.
    trim_sigmas : float
        The trimming band used, in robust standard deviations.
    """

    matrix: NDArray[np.float64]
    rotation_deg: float
    translation: NDArray[np.float64]
    residual: float
    rms: float
    inlier_fraction: float
    n_points: int
    iterations: int
    converged: bool
    init: str
    unconstrained: int
    trim_sigmas: float = PLANE_TRIM_SIGMAS

    def apply(self, points) -> NDArray[np.float64]:
        """``points`` moved into the reference's frame."""
        return transform_points(points, self.matrix)

    def to_dict(self) -> dict:
        return {
            "matrix": self.matrix.tolist(),
            "rotation_deg": self.rotation_deg,
            "translation": self.translation.tolist(),
            "residual": self.residual,
            "rms": self.rms,
            "inlier_fraction": self.inlier_fraction,
            "n_points": self.n_points,
            "iterations": self.iterations,
            "converged": self.converged,
            "init": self.init,
            "unconstrained_directions": self.unconstrained,
            "method": "trimmed point-to-plane ICP",
            "trim_sigmas": self.trim_sigmas,
            "smooth_neighbors": SMOOTH_NEIGHBORS,
        }


def transform_points(points, matrix) -> NDArray[np.float64]:
    """``R p + t`` for every row of ``points`` (NaN rows stay NaN)."""
    m = np.asarray(matrix, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ m[:3, :3].T + m[:3, 3]


def check_rigid(matrix, name: str = "init") -> NDArray[np.float64]:
    """``matrix`` as a (4, 4) rigid transform, or a ValueError saying what is wrong with it."""
    m = np.asarray(matrix, dtype=np.float64)
    if m.shape == (3, 4):
        m = np.vstack([m, [0.0, 0.0, 0.0, 1.0]])
    if m.shape != (4, 4):
        raise ValueError(
            f"`{name}` must be a 4 x 4 (or 3 x 4) transform matrix; got shape {m.shape}"
        )
    if not np.isfinite(m).all():
        raise ValueError(f"`{name}` has non-finite entries")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=RIGID_TOLERANCE):
        raise ValueError(
            f"`{name}` must have the last row 0 0 0 1 (no projective part); got {m[3].tolist()}"
        )
    r = m[:3, :3]
    err = float(np.abs(r.T @ r - np.eye(3)).max())
    if err > RIGID_TOLERANCE or np.linalg.det(r) < 0:
        raise ValueError(
            f"`{name}` is not rigid: its 3 x 3 part must be a rotation (orthonormal, det +1); "
            f"got det {np.linalg.det(r):.6g}, max |R^T R - I| {err:.3g} (a scale, shear or "
            f"mirror); give the rotation and translation only"
        )
    return m


def _rotation(omega) -> NDArray[np.float64]:
    """Rodrigues: the rotation by angle |omega| about omega."""
    theta = float(np.linalg.norm(omega))
    if theta < 1e-300:
        return np.eye(3)
    k = omega / theta
    kx = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(theta) * kx + (1.0 - np.cos(theta)) * kx @ kx


class _Target:
    """Nearest points, normals and residuals on a reference (mesh or cloud)."""

    def __init__(self, reference):
        self.mesh = getattr(reference, "query", None)
        if self.mesh is None:
            if not isinstance(reference, ReferenceSurface):
                raise TypeError(
                    f"`reference` must be a ReferenceSurface or a MeshReference; got "
                    f"{type(reference).__name__}"
                )
            from ..core.neighbors import point_spacing

            self.points, self.normals = reference.points, reference.normals
            self.tree = cKDTree(self.points)
            self.spacing = point_spacing(self.points)
            self.sample = self.points
        else:
            # area-weighted points of the surface, for its principal axes
            self.sample = self.mesh.centroids
            self.weights = self.mesh.face_areas

    def residuals(self, pts):
        """Point-to-plane residual, the plane's normal, and which points are beyond the border."""
        if self.mesh is not None:
            d, q, normal, outside = self.mesh.signed_distance(pts)
            return ((pts - q) * normal).sum(axis=1), normal, outside
        dist, j = self.tree.query(pts, k=1, workers=-1)
        normal = self.normals[j]
        r = ((pts - self.points[j]) * normal).sum(axis=1)
        sideways = np.sqrt(np.maximum(dist * dist - r * r, 0.0))
        return r, normal, sideways > OVERLAP_SPACINGS * self.spacing

    def axes(self):
        """Centroid and principal axes (rows, largest spread first) of the reference surface."""
        w = getattr(self, "weights", None)
        return _principal(self.sample, w)


def _principal(pts, weights=None):
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=np.float64)
    c = (w[:, None] * pts).sum(axis=0) / w.sum()
    d = pts - c
    _, vecs = np.linalg.eigh((w[:, None] * d).T @ d)
    return c, vecs[:, ::-1].T


def _first_guesses(scan, target):
    """Identity, and the four proper rotations that map the scan's principal axes onto the reference's."""
    guesses = [("identity", np.eye(4))]
    cs, axs = _principal(scan)
    cr, axr = target.axes()
    for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        a = axs * np.array([sx, sy, 1.0])[:, None]
        a[2] = np.cross(a[0], a[1])
        b = axr.copy()
        b[2] = np.cross(b[0], b[1])
        r = b.T @ a
        m = np.eye(4)
        m[:3, :3] = r
        m[:3, 3] = cr - r @ cs
        guesses.append(("principal axes", m))
    return guesses


def _icp(scan, target, matrix, *, trim_sigmas, iterations, tolerance):
    """Trimmed point-to-plane ICP from ``matrix``; returns the matrix, the final residuals and stats."""
    extent = float(np.ptp(scan, axis=0).max()) or 1.0
    m = matrix.copy()
    converged = False
    it = 0
    unconstrained = 0
    # the scan moves rigidly: its points' neighbours are found once
    _, nbrs = cKDTree(scan).query(scan, k=min(SMOOTH_NEIGHBORS, len(scan)), workers=-1)
    for it in range(1, iterations + 1):  # noqa: B007 - the count is reported
        p = transform_points(scan, m)
        r, n, outside = target.residuals(p)
        keep = _trimmed(r, outside, nbrs, trim_sigmas, 1e-12 * extent)
        if keep.sum() < 6:
            break
        pk, nk, rk = p[keep], n[keep], r[keep]
        pc = pk.mean(axis=0)
        a = np.hstack([np.cross(pk - pc, nk) / extent, nk])
        ata, atb = a.T @ a, -(a.T @ rk)
        vals, vecs = np.linalg.eigh(ata)
        fixed = vals > UNCONSTRAINED_RATIO * vals[-1]
        unconstrained = int((~fixed).sum())
        x = vecs[:, fixed] @ ((vecs[:, fixed].T @ atb) / vals[fixed])
        rot = _rotation(x[:3] / extent)
        step = np.eye(4)
        step[:3, :3] = rot
        step[:3, 3] = pc + x[3:] - rot @ pc
        m = step @ m
        if np.linalg.norm(x) < tolerance * extent:
            converged = True
            break
    p = transform_points(scan, m)
    r, _, outside = target.residuals(p)
    keep = _trimmed(r, outside, nbrs, trim_sigmas, 1e-12 * extent)
    if not keep.any():
        return m, np.inf, np.inf, 0.0, it, False, unconstrained
    sigma = _MAD_TO_SIGMA * median(np.abs(r[keep] - median(r[keep])))
    rms = float(np.sqrt(np.mean(r[keep] ** 2)))
    return m, float(sigma), rms, float(keep.mean()), it, converged, unconstrained


def _robust_band(values, among, trim_sigmas, floor):
    """Which ``values`` lie within ``trim_sigmas`` robust deviations (of those ``among``) of their median."""
    centre = median(values[among])
    sigma = _MAD_TO_SIGMA * median(np.abs(values[among] - centre))
    return np.abs(values - centre) <= max(trim_sigmas * sigma, floor)


def _trimmed(r, outside, nbrs, trim_sigmas, floor):
    """The correspondences a step uses: over the reference, within the band of the raw residuals
    (outliers) and of the residuals averaged over each point's neighbours (a deformation's faint
    tail, which the noise hides from the raw band but would tilt the fit)."""
    inside = ~outside
    if inside.sum() < 6:
        return inside
    keep = inside & _robust_band(r, inside, trim_sigmas, floor)
    good = inside[nbrs]
    count = good.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        smooth = np.where(good, r[nbrs], 0.0).sum(axis=1) / count
    ok = inside & (count > 0)
    if ok.sum() >= 6:
        keep &= ok & _robust_band(np.where(ok, smooth, 0.0), ok, trim_sigmas, floor)
    return keep


def _score(scan, target, m):
    """Median |residual| with points beyond the reference's border counted as infinitely far."""
    r, _, outside = target.residuals(transform_points(scan, m))
    return float(np.median(np.where(outside, np.inf, np.abs(r))))


def register(
    points,
    reference,
    *,
    init=None,
    trim_sigmas: float = PLANE_TRIM_SIGMAS,
    max_iterations: int = 60,
    sample: int = REGISTRATION_SAMPLE,
    tolerance: float = 1e-6,
    rng: int = 0,
) -> Registration:
    """Register a scan to its reference surface with a rigid transform (trimmed point-to-plane ICP).

    Parameters
    ----------
    points : (N, 3) array_like of float
        The scan's points (finite rows only are used).
    reference : MeshReference or ReferenceSurface
        The nominal surface (:func:`curvskel.nominal.mesh_reference`, or a
        reference cloud's :func:`curvskel.analysis.reference_surface`).
    init : (4, 4) array_like of float, optional
        First guess (scan -> reference). Default: the best of the identity and
        the principal-axes alignments (four axis signs), each refined briefly
        on ``_COARSE_SAMPLE`` points and scored by the median residual.
    trim_sigmas : float, optional
        Correspondences farther than this many robust standard deviations from
        the median residual are left out of each step.
    max_iterations : int, optional
    sample : int, optional
        Scan points the final fit runs on (drawn with ``rng``).
    tolerance : float, optional
        Stop when a step moves the scan by less than this fraction of its extent.
    rng : int, optional

    Returns
    -------
    Registration

    Raises
    ------
    ValueError
        If ``init`` is not a rigid transform, or fewer than 6 points overlap the reference.

    Notes
    -----
    Each step minimises :math:`\\sum_i ((R p_i + t - q_i) \\cdot n_i)^2` over the
    kept correspondences (:math:`q_i` the nearest reference point,
    :math:`n_i` its normal) linearised in the small rotation :math:`\\omega`,
    :math:`R \\approx I + [\\omega]_\\times`, Eq. (5) of [2]_; the step is then
    applied as the exact rotation by :math:`\\omega`. The translation found is
    the one of the surfaces, not of the points: where the reference's shape
    does not fix a direction (``Registration.unconstrained`` > 0; a plane, a
    cylinder, a sphere) the scan is not moved along it and a warning says so.
    """
    pts = as_points(points)
    pts = pts[np.isfinite(pts).all(axis=1)]
    trim_sigmas = check_positive(trim_sigmas, "trim_sigmas")
    max_iterations = check_positive_int(max_iterations, "max_iterations")
    sample = check_positive_int(sample, "sample", minimum=6)
    if len(pts) < 6:
        raise ValueError(f"registration needs at least 6 scan points; got {len(pts)}")
    target = _Target(reference)
    gen = np.random.default_rng(rng)
    scan = pts if len(pts) <= sample else pts[np.sort(gen.choice(len(pts), sample, replace=False))]
    if init is not None:
        name, start = "given", check_rigid(init)
    else:
        coarse = (
            scan
            if len(scan) <= _COARSE_SAMPLE
            else scan[gen.choice(len(scan), _COARSE_SAMPLE, replace=False)]
        )
        best = None
        for name_i, guess in _first_guesses(coarse, target):
            m, _, _, frac, *_ = _icp(
                coarse,
                target,
                guess,
                trim_sigmas=trim_sigmas,
                iterations=_COARSE_ITERATIONS,
                tolerance=tolerance,
            )
            s = _score(coarse, target, m)
            if name_i == "identity":
                s /= IDENTITY_PREFERENCE  # a symmetric part fits flipped too; the scan is likely in place
            if best is None or s < best[0]:
                best = (s, name_i, m)
            if name_i == "identity" and frac >= _IN_PLACE_FRACTION:
                break  # the scan was roughly in place: the principal axes need not be tried
        assert best is not None  # _first_guesses() gives the identity at least
        _, name, start = best
        if len(scan) > 4 * _COARSE_SAMPLE:  # most of the way on a quarter of the points
            part = scan[gen.choice(len(scan), len(scan) // 4, replace=False)]
            start = _icp(
                part,
                target,
                start,
                trim_sigmas=trim_sigmas,
                iterations=max_iterations,
                tolerance=10 * tolerance,
            )[0]
    m, sigma, rms, frac, it, converged, unconstrained = _icp(
        scan, target, start, trim_sigmas=trim_sigmas, iterations=max_iterations, tolerance=tolerance
    )
    if not np.isfinite(sigma) or frac == 0.0:
        raise ValueError(
            "the scan does not overlap the reference after registration; give a first guess "
            "(--init a 4 x 4 matrix file) that puts it roughly in place"
        )
    if unconstrained:
        warnings.warn(
            f"the reference's shape does not fix {unconstrained} of the 6 directions of the scan's "
            "motion (a plane or a surface of revolution slides along itself); those were left at "
            "the first guess",
            CurvskelWarning,
            stacklevel=2,
        )
    if not converged:
        warnings.warn(
            f"the registration did not converge in {it} iterations; the residual is {sigma:.3g}",
            CurvskelWarning,
            stacklevel=2,
        )
    angle = float(np.degrees(np.arccos(np.clip((np.trace(m[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))))
    return Registration(
        m,
        angle,
        m[:3, 3].copy(),
        sigma,
        rms,
        frac,
        len(scan),
        it,
        converged,
        name,
        unconstrained,
        trim_sigmas,
    )
