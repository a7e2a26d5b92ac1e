"""The per-pixel change of an organized frame from undeformed frames of the same camera.

A fixed camera watching a press sees every pixel along the same ray in every
frame. The natural measurement is then pixel against pixel: the frame's point
on a ray against the reference's point on that ray, the displacement being the
component of their difference along the reference surface's normal there
(point-to-plane to the reference's tangent plane at the analysis scale through
the reference pixel itself, so a frame against itself is exactly 0). No
nearest-neighbour search, no neighbourhood centroid (whose offset from a
curved surface, about :math:`r^2/4R`, a centroid reference adds to every
depth), no edge bias.

The noise is that of the difference, measured on it: locally, in blocks of the
image, robustly (from the differences of neighbouring pixels, which a smooth
deformation barely changes), with floors from what the data say of the sensor
(the depth step of quantized depth, found in the frame's own depths, and the
spread of the reference pixels over several undeformed frames).

What appears in front of the reference is no displacement: a patch of pixels
nearer than the reference beyond its noise whose border in the frame is mostly
a depth jump (a finger, a tool, a hand) is an *occluder*; its pixels are left
out and counted. Pixels seen in only one of the two are left out too.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .._kernels.stats import MAD_TO_SIGMA, median
from ..cloud import PointCloud
from ..errors import CurvskelWarning
from ._pixel_noise import (  # noqa: F401 - depth_step and the block size are this module's too
    NOISE_BLOCK_FRACTION,
    _block_median,
    _block_noise,
    depth_step,
    smoothing_excess,
)

__all__ = [
    "PixelReference",
    "PixelChange",
    "pixel_reference",
    "match_reference",
    "depth_step",
    "OCCLUDER_SIGMAS",
    "OCCLUDER_DETACHED",
    "SMOOTH_CURVATURE",
    "QUANTIZED_STEP",
    "MOTION_SIGMAS",
    "MOTION_SHARE",
    "NOISE_BLOCK_FRACTION",
    "SAME_RAY_PIXELS",
]

#: Pixels nearer than the reference by this many noise sigmas of the difference may be an
#: occluder's (a patch of them is one when its border is a depth jump).
OCCLUDER_SIGMAS = 6.0
#: A nearer patch is an occluder when at least this share of its border's pixel pairs are
#: depth jumps in the frame (cut from its pixel graph): it stands in front of the surface.
#: A bulge rises continuously from the surface: its border pairs are all connected.
OCCLUDER_DETACHED = 0.5
#: Frame and reference see along the same rays when their pixels' directions differ by less
#: than this many pixel pitches (median over the pixels both see).
SAME_RAY_PIXELS = 0.5
#: The reference surface at a pixel is its neighbourhood's plane where the neighbourhood's surface
#: variation is within this factor of the median of its image block (as flat as the noise lets a
#: surface be); elsewhere (curved parts, creases, edges) the plane through the pixel itself.
SMOOTH_CURVATURE = 1.5
#: Depth is quantized where its levels are further apart than this fraction of the depth (10 um
#: at 1 m: far below any depth camera's noise, far above float round-off). The reference surface
#: is then the pixel itself, whose rounding a static pixel of the frame repeats.
QUANTIZED_STEP = 1e-5
#: A pixel moved when its difference exceeds this many noise sigmas; more than ``MOTION_SHARE``
#: of the compared pixels moving is the view moving (the camera bumped, the object slid): a
#: press moves the patch around its contact, well under a quarter of the view.
MOTION_SIGMAS = 4.0
MOTION_SHARE = 0.25
#: Over several reference frames, a pixel's readings farther than this many robust deviations
#: from their median are flicker, left out of its mean and spread.
TRIM_SIGMAS = 4.0
#: A reference pixel (over several frames) is valid where at least this share of the frames see it.
MIN_VALID_SHARE = 0.5


@dataclass(frozen=True)
class PixelChange:
    """How a frame's pixels matched its reference, before the analysis.

    Attributes
    ----------
    kept : (P,) ndarray of bool
        Pixels analysed: valid in both, not occluded.
    occluded : (P,) ndarray of bool
        Pixels of occluders (nearer surfaces in front of the reference).
    n_occluders : int
        Occluding patches.
    n_unmatched : int
        Pixels valid in the frame but not in the reference (or invalid in the frame but seen in it).
    ray_noise : (P,) ndarray of float64
        Standard deviation of the along-ray difference per pixel (local, floored).
    step : float
        Median depth step of quantized depth found in the data (0 when unquantized).
    step_map : (P,) ndarray of float64
        The depth step per pixel, along the ray.
    moved_share : float
        Share of the compared pixels whose difference exceeds ``MOTION_SIGMAS`` sigmas.
    surfaces : (P,) ndarray of int32 or None
        Per pixel the frame's own surface (-1: none), where the frame was segmented.
    """

    kept: NDArray[np.bool_]
    occluded: NDArray[np.bool_]
    n_occluders: int
    n_unmatched: int
    ray_noise: NDArray[np.float64]
    step: float
    step_map: NDArray[np.float64] | None = None
    moved_share: float = 0.0
    surfaces: NDArray[np.int32] | None = None

    @property
    def motion(self) -> dict:
        """The ``motion`` record: the share of the compared pixels that moved beyond
        ``MOTION_SIGMAS`` noise sigmas, and whether that is the whole view moving (over
        ``MOTION_SHARE``: the camera or the object, not a press)."""
        return {
            "moved_share": self.moved_share,
            "rigid_motion_suspected": self.moved_share > MOTION_SHARE,
        }

    def to_dict(self) -> dict:
        return {
            "n_kept": int(self.kept.sum()),
            "n_occluded": int(self.occluded.sum()),
            "n_occluders": self.n_occluders,
            "n_unmatched": self.n_unmatched,
            "depth_step": self.step,
            "motion": self.motion,
            "frame_surfaces": None if self.surfaces is None else int(self.surfaces.max()) + 1,
            "median_ray_noise": float(median(self.ray_noise[self.kept]))
            if self.kept.any()
            else None,
        }


@dataclass(frozen=True, eq=False)
class PixelReference:
    """The undeformed frame(s) of a fixed camera, pixel by pixel.

    Build it with :func:`pixel_reference`; :func:`curvskel.analyze` builds one
    itself for an organized reference of the frame's shape.

    Attributes
    ----------
    points : (P, 3) ndarray of float64
        Per pixel the reference point: the (flicker-trimmed) mean range over
        the frames along the pixel's ray (NaN where too few frames see it).
    spread : (P,) ndarray of float64
        Per pixel the standard deviation of the ranges kept (NaN with one frame).
    shape : tuple of int
    viewpoint : (3,) ndarray of float64
        The camera centre (the frames' viewpoint, else the origin).
    n_frames : int
    source : str or None
    excess : float or None
        How much more of the frames' differences than of white noise the footprint's smoothing
        keeps (:func:`~curvskel.core._pixel_noise.smoothing_excess`: the correlated part of
        the camera's noise; None from one frame, which cannot tell it).
    """

    points: NDArray[np.float64]
    spread: NDArray[np.float64]
    shape: tuple[int, int]
    viewpoint: NDArray[np.float64]
    n_frames: int = 1
    source: str | None = None
    units: str = "m"
    excess: float | None = None
    _normals: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def valid(self) -> NDArray[np.bool_]:
        return np.isfinite(self.points).all(axis=1)  # type: ignore[return-value]  # (N,) of an (N, 3) array

    def cloud(self) -> PointCloud:
        """The reference as an organized cloud (its per-pixel points)."""
        return PointCloud(
            self.points,
            self.valid,
            shape=self.shape,
            viewpoint=self.viewpoint,
            units=self.units,
            source=self.source,
        )

    def same_camera(self, cloud: PointCloud) -> bool:
        """Whether ``cloud`` is a frame of this camera: the same pixel grid, seeing along the same rays."""
        if cloud.shape is None or tuple(cloud.shape) != tuple(self.shape):
            return False
        o = self.viewpoint
        both = cloud.valid & self.valid
        if not both.any():
            return False
        idx = np.flatnonzero(both)[:: max(1, int(both.sum()) // 20_000)]
        a, b = _unit(cloud.points[idx] - o), _unit(self.points[idx] - o)
        angle = np.linalg.norm(np.cross(a, b), axis=1)
        return bool(median(angle) <= SAME_RAY_PIXELS * self.pitch())

    def pitch(self) -> float:
        """The median angle between horizontally neighbouring pixels' rays (made once)."""
        if "pitch" not in self._normals:
            self._normals["pitch"] = _pixel_pitch(self.points, self.shape, self.viewpoint)
        return self._normals["pitch"]

    def change(self, cloud: PointCloud) -> PixelChange:
        """Which pixels of ``cloud`` are compared (valid in both, not occluded), and the noise of
        the along-ray difference (see the module notes)."""
        from ._occluders import occluders
        from .adjacency import adjacency_grid

        o = self.viewpoint
        ref_ok, ok = self.valid, np.asarray(cloud.valid, dtype=bool)
        both = ok & ref_ok
        n_unmatched = int(np.count_nonzero(ok != ref_ok))
        r = _range(cloud.points, o)
        r_ref = _range(self.points, o)
        dr = np.where(both, r_ref - r, np.nan)  # positive where the frame is nearer the camera
        step_px = depth_step(cloud.points[:, 2], ok)
        z = np.abs(cloud.points[:, 2])
        with np.errstate(invalid="ignore", divide="ignore"):
            # The difference holds two roundings (frame and reference), taken along the ray.
            floor = np.where(both, step_px / np.sqrt(6.0) * r / z, np.nan)
        if self.n_frames > 1:
            floor = np.fmax(floor, self._typical_spread() * np.sqrt(1.0 + 1.0 / self.n_frames))
        sigma = np.fmax(_block_noise(dr, self.shape, self._normals.get("grid")), floor)
        sigma = np.where(both, np.nan_to_num(sigma), np.nan)
        near = both & (dr > OCCLUDER_SIGMAS * sigma) & (dr > 0)
        occluded = np.zeros_like(both)
        n_occ = 0
        if near.any():
            graph = adjacency_grid(cloud.points, self.shape, valid=ok)
            occluded, n_occ = occluders(near, both, graph, self.shape, OCCLUDER_DETACHED)
        kept = both & ~occluded
        moved = (
            float(np.mean(np.abs(dr[kept]) > MOTION_SIGMAS * sigma[kept])) if kept.any() else 0.0
        )
        if moved > MOTION_SHARE:
            warnings.warn(
                f"{moved:.0%} of the frame's pixels moved against the reference (a press moves a patch): "
                "the camera or the object moved; register the frame to its reference (--align, "
                "align=True) or take a reference after the move",
                CurvskelWarning,
                stacklevel=4,
            )
        steps = step_px[kept]
        with np.errstate(invalid="ignore", divide="ignore"):
            along = np.where(both, np.nan_to_num(step_px * r / z), 0.0)
        return PixelChange(
            kept,
            occluded,
            n_occ,
            n_unmatched,
            sigma,
            float(median(steps)) if steps.size else 0.0,
            along,
            moved,
        )

    def surface(self, nb_parameters: dict, rng=0):
        """The reference surface at the frame's analysis scale (``{"window": w}``, ``{"radius": r}``
        or ``{"k": k}``), computed once per scale: per pixel the unit normal (facing the camera)
        and the offset ``n · x`` of its tangent plane, and whether that plane is the
        neighbourhood's (smoothed) or passes through the pixel itself.

        The neighbourhood's plane (through its centroid) averages the reference's noise away,
        but lies off a curved or creased surface (by about r^2/4R on a cylinder): it is taken
        only where the neighbourhood is as flat as the noise lets a surface be (its surface
        variation within ``SMOOTH_CURVATURE`` times the median of its block of the image, which
        on a smooth surface is the noise's); elsewhere the plane passes through the reference
        pixel, which is unbiased (a frame against itself: exactly 0 there)."""
        from .curvature import compute_curvature
        from .scale import _neighborhoods

        key = tuple(
            sorted((k, v) for k, v in nb_parameters.items() if k in ("k", "radius", "window"))
        )
        if key not in self._normals:
            cloud = self.cloud()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                nb, _ = _neighborhoods(
                    cloud, *(dict(key).get(k) for k in ("k", "radius", "window")), rng
                )  # type: ignore[call-arg]  # the three fill k, radius, window
                field_ = compute_curvature(cloud.points, nb, viewpoint=self.viewpoint)
            n = np.array(field_.normals, dtype=np.float64)
            bad = ~np.isfinite(n).all(axis=1) & self.valid
            # Where no normal is defined, the ray towards the camera stands for it.
            n[bad] = -_unit(self.points[bad] - self.viewpoint)
            c = field_.curvature
            typical = _block_median(np.where(self.valid, c, np.nan), self.shape)
            smooth = self.valid & ~bad & np.isfinite(c) & (c <= SMOOTH_CURVATURE * typical)
            # Quantized depth repeats its rounding at a pixel of a static scene, which only the
            # plane through the pixel itself cancels.
            z = np.abs(self.points[:, 2])
            smooth &= ~(depth_step(self.points[:, 2], self.valid) > QUANTIZED_STEP * z)
            anchor = self.points
            if smooth.any():  # the centroids cost a pass over every neighbourhood: only when used
                centroids = nb.means(cloud.points)
                smooth &= np.isfinite(centroids).all(axis=1)
                if "surfaces" in self._normals:
                    # A pixel window is no ball: beside the tool it holds the tool's pixels, and
                    # their centroid lies off the surface by their depth, however flat they are.
                    smooth &= nb.uniform(self._normals["surfaces"])
                anchor = np.where(smooth[:, None], centroids, self.points)
            offset = np.einsum("ij,ij->i", np.nan_to_num(anchor), n)
            self._normals[key] = (n, offset, smooth)
            self._normals[("anchor",) + key] = anchor
        return self._normals[key]

    def nearest_surface(self, nb_parameters: dict, rng=0):
        """This reference as a :class:`~curvskel.core.reference.ReferenceSurface` (measured to the
        nearest point, for a frame that no longer sees along its rays: registered to it): per
        pixel the point its tangent plane passes through (the neighbourhood's centroid where
        flat and continuous, else the pixel itself) and the normal, as :meth:`surface` decides."""
        from .reference import ReferenceSurface

        n, _, _ = self.surface(nb_parameters, rng)
        key = tuple(
            sorted((k, v) for k, v in nb_parameters.items() if k in ("k", "radius", "window"))
        )
        anchor = self._normals[("anchor",) + key]
        ok = self.valid & np.isfinite(anchor).all(axis=1) & np.isfinite(n).all(axis=1)
        return ReferenceSurface(anchor[ok], n[ok], self.source)

    def segment(self, surfaces, key=None) -> None:
        """Find the reference's surfaces once per ``key`` (the options they depend on):
        ``surfaces(cloud)`` gives per pixel the surface of the reference's cloud it lies on
        (-1: none), as the scene's analysis finds them
        (:func:`curvskel.core.scene.scene_surfaces`). Another ``key`` finds them again."""
        if "surfaces" not in self._normals or self._normals.get("surfaces-key") != key:
            self._normals["surfaces"] = np.asarray(surfaces(self.cloud()), dtype=np.int32)
            self._normals["surfaces-key"] = key
            # what was made of the surfaces found before (or of none): the interior, the
            # tangent planes (:meth:`surface`) and the change gate's models of them
            for made in [k for k in self._normals if k == "interior" or isinstance(k, tuple)]:
                del self._normals[made]

    def joint(self, graph, change: PixelChange):
        """``graph`` (the frame's pixel graph) with only the edges between pixels of one surface in
        both images: of the reference (:meth:`segment`) and of the frame (``change.surfaces``).
        The difference of two pixels is a displacement of one surface only where both images
        see that surface there. The tool above the surface it will press is another surface of
        the reference; in the frame, pressing, it is another surface of the frame (cut from the
        dent at the crease where they meet), whatever the other image sees at its pixels. A
        candidate on such a piece is not surrounded by the surface it would deform. A surface's
        border is known to the crease probe's pixel step (:func:`~curvskel.core.surfaces.probe_step`):
        pixels within a step of another surface, in either image, keep no edge. Unchanged
        before :meth:`segment`."""
        labels = self._normals.get("surfaces")
        if labels is None or change.surfaces is None:
            return graph
        if "interior" not in self._normals:
            self._normals["interior"] = _interior(labels, self.valid, self.shape)
        inside = self._normals["interior"] & _interior(
            change.surfaces, np.isfinite(change.ray_noise) | change.occluded, self.shape
        )
        rows = np.repeat(np.arange(graph.shape[0]), np.diff(graph.indptr))
        own, cols = change.surfaces, graph.indices
        keep = (
            inside[rows] & inside[cols] & (labels[rows] == labels[cols]) & (own[rows] == own[cols])
        )
        indptr = np.concatenate([[0], np.cumsum(np.bincount(rows[keep], minlength=graph.shape[0]))])
        return type(graph)((graph.data[keep], graph.indices[keep], indptr), shape=graph.shape)

    def displacement(self, cloud: PointCloud, change: PixelChange, nb_parameters: dict, rng=0):
        """Per pixel the displacement along the reference normal (NaN where not kept; positive
        towards the camera) and ``(noise, frame noise, excess)``: the difference's noise,
        measured locally on it, not below the depth step's and the reference frames' spread;
        the part of it that is the frame's own sensor noise (not the reference's, not the
        rounding); and what smoothing leaves of it beyond white noise (:attr:`excess`)."""
        n, offset, smooth = self.surface(nb_parameters, rng)
        kept = change.kept
        out = np.full(len(cloud.points), np.nan)
        out[kept] = np.einsum("ij,ij->i", cloud.points[kept], n[kept]) - offset[kept]
        u = _unit(self.points - self.viewpoint)
        cos = np.abs(np.einsum("ij,ij->i", np.nan_to_num(u), n))
        # The floor along the ray is the frame's rounding, and the raw reference pixel's where that is used.
        floor = change.step_map * np.where(smooth, 1.0 / np.sqrt(12.0), 1.0 / np.sqrt(6.0))
        if (
            self.n_frames > 1
        ):  # the block's typical spread, since one pixel's spread over N readings is noisy
            floor = np.fmax(floor, self._typical_spread() * np.sqrt(1.0 + 1.0 / self.n_frames))
        noise = np.where(
            kept,
            np.nan_to_num(
                np.fmax(_block_noise(out, self.shape, self._normals.get("grid")), floor * cos)
            ),
            np.nan,
        )
        # The frame's own part of the noise: a raw reference pixel carries as much noise as the frame
        # (one frame) or 1/N of it (the mean of N frames), the smoothed plane next to none.
        ref_share = np.where(smooth, 0.0, 1.0 / self.n_frames)
        # The frame's rounding (uniform, bounded, averaged away by the smoothing) is no sensor noise
        # where the reference's rounding is averaged (a mean of N, a smoothed plane); against one raw
        # frame the two roundings of a static pixel are alike, and half the variance is the sensor's.
        rounding = np.where(smooth | (self.n_frames > 1), (change.step_map * cos) ** 2 / 12.0, 0.0)
        own = noise * noise / (1.0 + ref_share) - rounding
        return out, (noise, np.sqrt(np.fmax(own, 0.0)), self.excess)

    def _typical_spread(self) -> NDArray[np.float64]:
        """Per pixel the median spread of the reference readings in its image block (cached)."""
        if "spread" not in self._normals:
            self._normals["spread"] = _block_median(self.spread, self.shape)
        return self._normals["spread"]

    def to_dict(self) -> dict:
        labels = self._normals.get("surfaces")
        return {
            "kind": "pixels",
            "source": self.source,
            "n_frames": self.n_frames,
            "smoothed_noise_excess": self.excess,
            "shape": list(self.shape),
            "reference_surfaces": None if labels is None else int(labels.max()) + 1,
            "median_spread": (
                float(median(self.spread[np.isfinite(self.spread)]))
                if np.isfinite(self.spread).any()
                else None
            ),
        }


def match_reference(reference, cloud: PointCloud):
    """``(reference, change)``: for an organized frame and an organized reference of its camera
    (a :class:`PixelReference` or a cloud of the frame's shape seeing along its rays) the
    :class:`PixelReference` and the frame's :class:`PixelChange`; else the reference as given
    (a cloud, to measure to its nearest points) and None."""
    if isinstance(reference, PixelReference):
        pref = reference
    elif (
        isinstance(reference, PointCloud)
        and reference.shape is not None
        and cloud.shape is not None
        and tuple(reference.shape) == tuple(cloud.shape)
    ):
        pref = pixel_reference(reference)
    else:
        return reference, None
    if not cloud.organized or not pref.same_camera(cloud):
        warnings.warn(
            "the reference's pixels do not see along the frame's rays (the camera moved, or other "
            "intrinsics or decimation): the displacement is measured to the nearest reference "
            "point, not pixel by pixel",
            CurvskelWarning,
            stacklevel=3,
        )
        return (reference if isinstance(reference, PointCloud) else pref.cloud()), None
    return pref, pref.change(cloud)


def pixel_reference(frames, *, source: str | None = None) -> PixelReference:
    """The :class:`PixelReference` of one or more undeformed organized frames of one camera.

    Parameters
    ----------
    frames : PointCloud or sequence of PointCloud
        Organized frames of the same shape, seen from the same camera (a
        static scene before contact).
    source : str, optional

    Returns
    -------
    PixelReference
        Per pixel the mean range along its ray over the frames that see it
        (invalid where fewer than half do), readings beyond ``TRIM_SIGMAS``
        robust deviations of their median (or 1.5 depth steps) left out as
        flicker, and the standard deviation of the readings kept.

    Raises
    ------
    ValueError
        If a frame is not organized or the shapes differ.
    """
    frames = [frames] if isinstance(frames, PointCloud) else list(frames)
    if not frames:
        raise ValueError("a pixel reference needs at least one frame")
    first = frames[0]
    for f in frames:
        if not isinstance(f, PointCloud) or f.shape is None:
            raise ValueError(
                "a per-pixel reference needs organized frames (depth images, organized PCD or "
                "PointCloud2) of one camera; these are unstructured: use one reference frame"
            )
        if tuple(f.shape) != tuple(first.shape):
            raise ValueError(
                f"the reference frames differ in shape ({tuple(first.shape)} and {tuple(f.shape)}); "
                "give frames of one camera"
            )
    o = np.zeros(3) if first.viewpoint is None else np.asarray(first.viewpoint, dtype=np.float64)
    units = first.units
    excess = None
    if len(frames) == 1:
        pts = np.where(first.valid[:, None], first.points, np.nan)
        spread = np.full(len(pts), np.nan)
    else:
        ranges = np.stack([np.where(f.valid, _range(f.points, o), np.nan) for f in frames])
        dirs = np.nansum(
            np.stack([np.where(f.valid[:, None], _unit(f.points - o), 0.0) for f in frames]), axis=0
        )
        seen = np.isfinite(ranges).sum(axis=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            centre = np.nanmedian(ranges, axis=0)
            mad = MAD_TO_SIGMA * np.nanmedian(np.abs(ranges - centre), axis=0)
            # Flicker (a reading of another surface) is left out: readings beyond TRIM_SIGMAS
            # robust deviations of the median, or 1.5 depth steps where they are quantized (their
            # MAD can be 0).
            step = (
                depth_step(first.points[:, 2], first.valid)
                * _range(first.points, o)
                / np.abs(first.points[:, 2])
            )
            tol = np.fmax(TRIM_SIGMAS * mad, 1.5 * np.nan_to_num(step))
            near = np.abs(ranges - centre) <= tol
            kept = np.where(near, ranges, np.nan)
            # A mean, so that quantized readings are averaged, not rounded again
            r = np.nanmean(kept, axis=0)
            spread = np.nanstd(kept, axis=0, ddof=1)
        from .footprint import SMOOTHING_PASSES

        excess = smoothing_excess(ranges, first.shape, SMOOTHING_PASSES)
        good = seen >= max(1, int(np.ceil(MIN_VALID_SHARE * len(frames))))
        u = _unit(dirs)
        pts = np.where(good[:, None], o + u * r[:, None], np.nan)
        spread = np.where(good, spread, np.nan)
    src = source if source is not None else first.source
    return PixelReference(
        np.ascontiguousarray(pts, dtype=np.float64),
        spread,
        tuple(first.shape),
        o,
        len(frames),
        src,
        units,
        excess,
    )


# -- helpers ------------------------------------------------------------------------------


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _range(points, o):
    return np.linalg.norm(np.asarray(points, dtype=np.float64) - o, axis=1)


def _pixel_pitch(points, shape, o) -> float:
    """Median angle between horizontally neighbouring pixels' rays."""
    h, w = shape
    u = _unit(np.asarray(points).reshape(h, w, 3).reshape(-1, 3) - o).reshape(h, w, 3)
    a = np.linalg.norm(np.cross(u[:, 1:], u[:, :-1]), axis=2)
    a = a[np.isfinite(a)]
    return float(median(a)) if a.size else 0.0


def _interior(labels, valid, shape) -> NDArray[np.bool_]:
    """Pixels of a surface (label >= 0) with no valid pixel of another label (or of none: an
    outlier) within the crease probe's pixel step."""
    from scipy import ndimage

    from .surfaces import probe_step

    size = 2 * probe_step(shape) + 1
    lab = np.asarray(labels, dtype=np.float64).reshape(shape)
    ok = np.asarray(valid, dtype=bool).reshape(shape)
    hi = ndimage.maximum_filter(np.where(ok, lab, -np.inf), size=size, mode="nearest")
    lo = ndimage.minimum_filter(np.where(ok, lab, np.inf), size=size, mode="nearest")
    return ((hi == lab) & (lo == lab) & (lab >= 0)).reshape(-1)
