"""A zoo of seeded synthetic scenes with ground truth: does ``analyze`` see what a person sees?

GitHub issue "Any cloud, any dent". Each :class:`ZooSpec` describes one scene
along one *axis* of variation (the sampling of the surface, the shape of the
deformation, its scale, the base surface, the length unit, or no deformation
at all); :func:`build` turns it into a cloud with its ground truth and
:func:`score` compares an :class:`~curvskel.core.pipeline.Analysis` of that cloud
with the truth. ``benchmarks/accuracy/robustness.py`` runs the whole zoo with
:func:`~curvskel.analyze`'s default settings.

The zoo is a measuring instrument, not a test the code was tuned on: its
parameters are deliberately not those of ``tests/core/test_pipeline.py`` (2 mm grid
jittered by 0.25 spacing, sigma 15 mm, 0.5 mm noise).

Conventions
-----------
Every length of a :class:`ZooSpec` is in metres; a scene with ``units="mm"``
is the same scene with its coordinates, displacements, depths and noise
multiplied by 1000 at the very end. The surface is sampled in its own 2-D
parameter domain ``(u, v)``, a ``size[0] x size[1]`` rectangle centred on 0,
mapped so that the sampling density on the surface is the sampler's:

* ``"flat"``: ``(u, v, 0)``, normal +z;
* ``"cylinder"``: axis along y, convex side up, ``u`` the arc length around it;
* ``"sphere"``: a cap seen from above, Lambert's azimuthal *equal-area* map
  (areas exact; lengths within 0.7 % on a 0.3 m cap of radius 1 m);
* ``"wavy"``: the height field ``a sin(2 pi u / L) sin(2 pi v / L)`` over
  ``(u, v)`` (its area exceeds the rectangle's by under 0.2 % for a = 1 mm,
  L >= 100 mm, so the density is the sampler's to that).

Then ``tilt``/``azimuth`` rotate the whole scene and ``offset`` translates
it (survey coordinates). A point is ``base(u, v) + (d(u, v) + e) n(u, v)``
with ``n`` the base's outward unit normal, ``d`` the sum of the deformations'
own displacements (negative = dent) and ``e`` Gaussian noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ._camera import sample_poisson, sample_uniform
from ._zoo_shapes import (
    _LINE_ACROSS_JITTER,
    _LINE_ALONG_JITTER,
    _LINE_WOBBLE,
    _MAX_TRIES,
    AXES,
    FOOTPRINT_FRACTION,
    FOOTPRINT_SIGMAS,
    MARGIN_SPACINGS,
    MATCH_IOU,
    PASS_DEPTH_ERROR,
    PASS_IOU,
    Cap,
    Compact,
    Gaussian,
    Punch,
    ZooSpec,
)
from ._zoo_specs import zoo_specs

__all__ = [
    "AXES",
    "Gaussian",
    "Compact",
    "Cap",
    "Punch",
    "ZooSpec",
    "ZooScene",
    "build",
    "zoo_specs",
    "score",
    "footprint_labels",
]


@dataclass(frozen=True, eq=False)
class ZooScene:
    """A built scene and its ground truth (lengths in the cloud's units).

    Attributes
    ----------
    spec : ZooSpec
    cloud : PointCloud
        Unstructured, ``units`` ``"m"`` or ``"mm"``, points in random order.
    displacement : (N,) ndarray of float64
        True signed displacement of each point from the undeformed base along
        its outward normal, noise excluded (negative = dent).
    labels : (N,) ndarray of int32
        Index of the deformation whose footprint holds the point, -1 none
        (:func:`footprint_labels`).
    depths : tuple of float
        Signed true depth of each deformation: the extreme of its own
        displacement (the analytic value at its centre).
    noise : float
        Standard deviation of the noise along the normal.
    parameters : dict
        JSON-ready: the spec, the drawn centres and holes, N, the unit scale.
    """

    spec: ZooSpec
    cloud: PointCloud
    displacement: NDArray[np.float64]
    labels: NDArray[np.int32]
    depths: tuple[float, ...]
    noise: float
    parameters: dict = field(default_factory=dict)


def footprint_labels(own, depths, noise) -> NDArray[np.int32]:
    """Which deformation's footprint holds each point (-1: none).

    Parameters
    ----------
    own : (K, N) array_like
        Each deformation's own displacement at each point.
    depths : (K,) array_like
        Their signed depths.
    noise : float or (N,) array_like
        Noise standard deviation, one for all points or each point's own.

    Returns
    -------
    (N,) ndarray of int32

    Notes
    -----
    Point :math:`p` is in footprint :math:`i` when :math:`|d_i(p)| \\ge
    \\max(0.1\\,|D_i|,\\ 2\\sigma)`, the rule curvskel documents; a point in
    several goes to the deformation displacing it most.
    """
    own = np.abs(np.asarray(own, dtype=np.float64))
    if own.ndim == 1:
        own = own[None, :]
    if own.shape[0] == 0:
        return np.full(own.shape[1], -1, dtype=np.int32)
    tau = np.maximum(
        FOOTPRINT_FRACTION * np.abs(np.asarray(depths, dtype=np.float64))[:, None],
        FOOTPRINT_SIGMAS * np.asarray(noise, dtype=np.float64),
    )
    inside = own >= tau
    labels = np.argmax(np.where(inside, own, -1.0), axis=0).astype(np.int32)
    labels[~inside.any(axis=0)] = -1
    return labels


def _rotation(tilt, azimuth) -> NDArray[np.float64]:
    """Rotation by ``tilt`` degrees about the horizontal axis normal to ``azimuth`` (Rodrigues)."""
    t, a = math.radians(tilt), math.radians(azimuth)
    k = np.array([-math.sin(a), math.cos(a), 0.0])  # tilts +z towards (cos a, sin a, 0)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(t) * kx + (1 - math.cos(t)) * kx @ kx


def _surface(spec: ZooSpec, uv) -> tuple[NDArray, NDArray]:
    """Base points and outward unit normals at parameters ``uv`` (before tilt and offset)."""
    u, v = uv[:, 0], uv[:, 1]
    if spec.base == "flat":
        pts = np.column_stack([u, v, np.zeros_like(u)])
        nrm = np.tile([0.0, 0.0, 1.0], (len(u), 1))
    elif spec.base == "cylinder":
        r = spec.radius
        assert r is not None  # ZooSpec checks a cylinder has its radius
        th = u / r  # arc length around the axis: exact density
        nrm = np.column_stack([np.sin(th), np.zeros_like(u), np.cos(th)])
        pts = np.column_stack([r * nrm[:, 0], v, r * nrm[:, 2] - r])
    elif spec.base == "sphere":
        r = spec.radius
        assert r is not None  # ZooSpec checks a sphere has its radius
        rho2 = u * u + v * v
        c = np.sqrt(1.0 - rho2 / (4.0 * r * r))  # Lambert equal-area: rho = 2 R sin(theta / 2)
        pts = np.column_stack([u * c, v * c, -rho2 / (2.0 * r)])
        nrm = (pts - np.array([0.0, 0.0, -r])) / r
    else:  # wavy
        a, length = spec.wave
        w = 2.0 * np.pi / length
        h = a * np.sin(w * u) * np.sin(w * v)
        nrm = np.column_stack(
            [
                -a * w * np.cos(w * u) * np.sin(w * v),
                -a * w * np.sin(w * u) * np.cos(w * v),
                np.ones_like(u),
            ]
        )
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        pts = np.column_stack([u, v, h])
    if spec.tilt:
        rot = _rotation(spec.tilt, spec.azimuth)
        pts, nrm = pts @ rot.T, nrm @ rot.T
    return pts + np.asarray(spec.offset, dtype=np.float64), nrm


def _sample(spec: ZooSpec, gen) -> NDArray[np.float64]:
    lx, ly = spec.size
    s = spec.spacing
    if spec.sampling == "poisson":
        return sample_poisson((lx, ly), s, gen)
    if spec.sampling == "uniform":
        return sample_uniform((lx, ly), s, gen)
    if spec.sampling in ("grid", "jittered"):
        nx, ny = max(1, round(lx / s)), max(1, round(ly / s))
        gu, gv = np.meshgrid(
            (np.arange(nx) + 0.5) * (lx / nx) - lx / 2, (np.arange(ny) + 0.5) * (ly / ny) - ly / 2
        )
        uv = np.column_stack([gu.ravel(), gv.ravel()])
        if spec.sampling == "jittered":
            uv = uv + gen.uniform(-0.5, 0.5, uv.shape) * np.array([lx / nx, ly / ny])
        return uv
    if spec.sampling == "scan-lines":
        gap = spec.line_gap
        step = s * s / gap  # mean spacing sqrt(step * gap)
        n_lines, n_along = max(1, round(ly / gap)), max(1, round(lx / step))
        lines = (np.arange(n_lines) + 0.5) * (ly / n_lines) - ly / 2
        lines = lines + gen.uniform(-_LINE_WOBBLE, _LINE_WOBBLE, n_lines) * gap
        phase = gen.random(n_lines)  # each line starts at its own phase, like a real profiler's
        k = np.arange(n_along)
        along = (k[None, :] + phase[:, None]) * (lx / n_along) - lx / 2
        along = along + gen.uniform(-_LINE_ALONG_JITTER, _LINE_ALONG_JITTER, along.shape) * step
        across = lines[:, None] + gen.normal(0.0, _LINE_ACROSS_JITTER * step, along.shape)
        uv = np.column_stack([along.ravel(), across.ravel()])
        return np.clip(uv, [-lx / 2, -ly / 2], [lx / 2, ly / 2])
    # gradient: density g^-t, t = 0 at -u .. 1 at +u; its mean is (1 - 1/g) / ln g of the
    # densest, so a Poisson disk that dense, thinned, keeps area / s^2 points on average
    g = spec.gradient
    mean = (1.0 - 1.0 / g) / math.log(g)
    uv = sample_poisson((lx, ly), s * math.sqrt(mean), gen)
    keep = gen.random(len(uv)) < g ** (-(uv[:, 0] + lx / 2) / lx)
    return uv[keep]


def _fits(c, reach, half, margin) -> bool:
    return bool(np.all(np.abs(c) <= half - reach - margin))


def _layout(spec: ZooSpec, gen) -> NDArray[np.float64]:
    """Centres of the deformations in the parameter domain."""
    half = np.asarray(spec.size, dtype=np.float64) / 2
    margin = MARGIN_SPACINGS * spec.spacing
    shapes = spec.deformations
    if spec.layout == "pair":
        a, b = shapes
        for _ in range(_MAX_TRIES):
            mid = gen.uniform(-half, half)
            th = gen.uniform(0.0, 2.0 * np.pi)
            d = 0.5 * spec.separation * np.array([np.cos(th), np.sin(th)])
            if _fits(mid - d, a.reach, half, margin) and _fits(mid + d, b.reach, half, margin):
                return np.array([mid - d, mid + d])
        raise ValueError(f"{spec.name}: the pair does not fit on the sheet")
    if spec.layout == "border":
        (shape,) = shapes
        side = int(gen.integers(4))  # 0: -u, 1: +u, 2: -v, 3: +v
        along_axis = 1 if side < 2 else 0
        lim = half[along_axis] - shape.reach - margin
        if lim <= 0:
            raise ValueError(f"{spec.name}: the border is too short for the deformation")
        c = np.zeros(2)
        c[along_axis] = gen.uniform(-lim, lim)
        c[1 - along_axis] = (1 if side % 2 else -1) * (half[1 - along_axis] - spec.inset)
        return c[None, :]
    centres: list[NDArray] = []
    for shape in shapes:
        if shape.center is not None:
            centres.append(np.asarray(shape.center, dtype=np.float64))
            continue
        lim = half - shape.reach - margin
        if np.any(lim <= 0):
            raise ValueError(f"{spec.name}: a deformation of reach {shape.reach:g} m does not fit")
        for _ in range(_MAX_TRIES):
            c = gen.uniform(-lim, lim)
            if all(
                np.hypot(*(c - o)) >= shape.reach + other.reach
                for o, other in zip(centres, shapes, strict=False)
            ):
                centres.append(c)
                break
        else:
            raise ValueError(f"{spec.name}: the deformations do not fit on the sheet apart")
    return np.array(centres).reshape(-1, 2)


def _place_holes(spec: ZooSpec, centres, gen) -> NDArray[np.float64]:
    half = np.asarray(spec.size, dtype=np.float64) / 2
    margin = MARGIN_SPACINGS * spec.spacing
    placed: list[tuple[NDArray, float]] = []
    for r in spec.holes:
        for _ in range(_MAX_TRIES):
            c = gen.uniform(-(half - r - margin), half - r - margin)
            if all(
                np.hypot(*(c - o)) >= s.reach + r + margin
                for o, s in zip(centres, spec.deformations, strict=True)
            ) and all(np.hypot(*(c - o)) >= r + ro + margin for o, ro in placed):
                placed.append((c, r))
                break
        else:
            raise ValueError(f"{spec.name}: no room for a hole of radius {r:g} m")
    return np.array([c for c, _ in placed]).reshape(-1, 2)


def build(spec: ZooSpec, rng=None) -> ZooScene:
    """Generate the scene of ``spec`` with its ground truth.

    Parameters
    ----------
    spec : ZooSpec
    rng : int or Generator, optional
        Overrides ``spec.seed``; by default the scene depends on the spec only.

    Returns
    -------
    ZooScene

    Notes
    -----
    Random draws, in this order from one stream: deformation centres, hole
    centres, the sampling, the noise, the point order (a random permutation,
    so no sampler's order can help or hurt).
    """
    gen = np.random.default_rng(spec.seed if rng is None else rng)
    centres = _layout(spec, gen)
    hole_centres = _place_holes(spec, centres, gen)
    uv = _sample(spec, gen)
    for c, r in zip(hole_centres, spec.holes, strict=True):
        uv = uv[np.hypot(uv[:, 0] - c[0], uv[:, 1] - c[1]) >= r]
    n = len(uv)
    own = np.array(
        [
            s.own(uv[:, 0] - c[0], uv[:, 1] - c[1])
            for s, c in zip(spec.deformations, centres, strict=True)
        ]
    )
    own = own.reshape(len(spec.deformations), n)
    depths = tuple(float(s.depth) for s in spec.deformations)
    disp = own.sum(axis=0)
    labels = footprint_labels(own, depths, spec.noise)
    e = gen.normal(0.0, spec.noise, n) if spec.noise > 0 else np.zeros(n)
    base, normal = _surface(spec, uv)
    pts = base + (disp + e)[:, None] * normal
    order = gen.permutation(n)
    k = spec.scale
    pts, disp, labels = pts[order], disp[order], labels[order]
    if k != 1.0:
        pts, disp = pts * k, disp * k
    cloud = PointCloud.from_points(
        pts, units=spec.units, source=f"curvskel zoo: {spec.name}", up=(0.0, 0.0, 1.0)
    )
    params = {
        "spec": spec.to_dict(),
        "centers": centres.tolist(),
        "hole_centers": hole_centres.tolist(),
        "n_points": n,
        "unit_scale": k,
        "lengths": "spec, centers and hole_centers in metres",
    }
    return ZooScene(spec, cloud, disp, labels, tuple(d * k for d in depths), spec.noise * k, params)


def greedy_matches(iou) -> list[tuple[int, int]]:
    """``(true, found)`` pairs, the highest IoU first, each deformation matched at most once,
    down to ``MATCH_IOU``."""
    matches, used_t, used_f = [], set(), set()
    for flat in np.argsort(-iou, axis=None, kind="stable"):
        i, j = np.unravel_index(flat, iou.shape)
        if iou[i, j] < MATCH_IOU:
            break
        if i in used_t or j in used_f:
            continue
        used_t.add(i)
        used_f.add(j)
        matches.append((int(i), int(j)))
    return matches


def score_matched(defs, iou, by_true, true_depths, why: list):
    """Per true deformation (``true_depths``): its IoU with the found one matched to it
    (``by_true``), depth error, found depth and whether its kind is right, each failure of the
    pass rule appended to ``why``; ``(ious, errors, found_depths, kinds)``."""
    ious: list[float] = []
    errors: list[float | None] = []
    found_depths: list[float | None] = []
    kinds: list[bool] = []
    for i, true_depth in enumerate(true_depths):
        j = by_true.get(i)
        if j is None:
            ious.append(0.0)
            errors.append(None)
            found_depths.append(None)
            kinds.append(False)
            best = float(iou[i].max()) if iou.shape[1] else 0.0
            why.append(f"true #{i} not found (best IoU {best:.2f})")
            continue
        desc = defs[j].description
        err = abs(abs(float(desc.depth)) - abs(true_depth)) / abs(true_depth)
        kind_ok = desc.kind == ("dent" if true_depth < 0 else "bulge")
        ious.append(float(iou[i, j]))
        errors.append(float(err))
        found_depths.append(float(desc.depth))
        kinds.append(bool(kind_ok))
        if iou[i, j] < PASS_IOU:
            why.append(f"true #{i} IoU {iou[i, j]:.2f} < {PASS_IOU}")
        if not err <= PASS_DEPTH_ERROR:
            why.append(f"true #{i} depth error {100 * err:.1f}% > {100 * PASS_DEPTH_ERROR:g}%")
        if not kind_ok:
            why.append(f"true #{i} found as a {desc.kind}")
    return ious, errors, found_depths, kinds


def score(analysis, scene: ZooScene) -> dict:
    """Compare an analysis of ``scene.cloud`` with the scene's truth.

    Parameters
    ----------
    analysis : Analysis
        Needs ``region`` (per-point deformation id, -1 none), ``deformations``
        (each with ``id`` and ``description.depth`` / ``description.kind``)
        and, optionally, ``cloud.valid``.
    scene : ZooScene

    Returns
    -------
    dict
        JSON-ready: ``n_true``, ``n_found``; ``matches`` ``[[true, found id,
        IoU], ...]``; per true deformation ``iou`` (0 when unmatched),
        ``depth_error`` (relative, of the magnitudes; ``None`` when unmatched),
        ``found_depth`` and ``kind_ok``; ``false_positives`` (found ids);
        ``passed`` and ``why`` (the failures, ``""`` when passed).

    Notes
    -----
    IoU is over valid points, truth labels against ``analysis.region``.
    Pairs with IoU >= ``MATCH_IOU`` are matched greedily, best first; a found
    deformation below ``MATCH_IOU`` against every true one is a false
    positive. PASS: as many found as true, no false positive, and every true
    deformation matched with IoU >= ``PASS_IOU``, ``| |found depth| - |true
    depth| | <= PASS_DEPTH_ERROR |true depth|`` and the right kind (a dent
    for a negative true depth). curvskel's ``description.depth`` is signed
    (negative for a dent), the truth's too; magnitudes are compared and the
    sign is checked through ``kind``. A noise-only scene passes iff nothing
    is found.
    """
    truth = np.asarray(scene.labels)
    found = np.asarray(analysis.region)
    cloud = getattr(analysis, "cloud", None)
    valid = (
        np.asarray(cloud.valid, dtype=bool)
        if cloud is not None
        else np.ones(len(truth), dtype=bool)
    )
    defs = list(analysis.deformations)
    n_true, n_found = len(scene.depths), len(defs)
    t = np.where(valid, truth, -1)
    # region id -> position in `defs` (ids need not be 0..n-1): a table shifted by one for -1
    top = max([int(found.max(initial=-1))] + [int(d.id) for d in defs])
    column = np.full(top + 2, -1, dtype=np.int64)
    for j, d in enumerate(defs):
        column[int(d.id) + 1] = j
    f = column[np.where(valid, found, -1) + 1]
    size_t = np.bincount(t[t >= 0], minlength=n_true)[:n_true]
    size_f = np.bincount(f[f >= 0], minlength=n_found)[:n_found]
    both = (t >= 0) & (f >= 0)
    inter = np.zeros((n_true, n_found))
    np.add.at(inter, (t[both], f[both]), 1.0)
    union = size_t[:, None] + size_f[None, :] - inter
    iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)

    matches = greedy_matches(iou)
    by_true = dict(matches)

    why = []
    if n_found != n_true:
        why.append(f"found {n_found}, expected {n_true}")
    fps = [int(defs[j].id) for j in range(n_found) if n_true == 0 or iou[:, j].max() < MATCH_IOU]
    if fps:
        why.append(f"{len(fps)} false positive(s) (id {', '.join(map(str, fps))})")
    ious, errors, found_depths, kinds = score_matched(defs, iou, by_true, scene.depths, why)
    return {
        "n_true": n_true,
        "n_found": n_found,
        "matches": [[i, int(defs[j].id), float(iou[i, j])] for i, j in matches],
        "iou": ious,
        "depth_error": errors,
        "found_depth": found_depths,
        "true_depth": [float(d) for d in scene.depths],
        "kind_ok": kinds,
        "false_positives": fps,
        "passed": not why,
        "why": "; ".join(why),
    }
