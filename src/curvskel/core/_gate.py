"""The change gate: a fixed camera's frame analysed only where it changed beyond the noise.

With a :class:`~curvskel.core.change.PixelReference`, most of a frame is the reference again
plus sensor noise. The gate decides that without the change map, in one compiled pass
(:func:`curvskel._kernels.changetiles.tile_sums`): per pixel seen in both, the displacement along the
reference normal at the analysis scale (the same ``n . x - offset`` the analysis measures);
per tile of the image (the analysis window's width) its sum, its pixel count and the
absolute differences of neighbouring displacements.

*The test.* The noise of a pixel's displacement is measured on the frame as the change map
measures it (:func:`curvskel.core._pixel_noise._block_noise`: from the differences of neighbouring
pixels, which a smooth deformation barely enters, in blocks of ``NOISE_BLOCK_FRACTION`` of the
image), floored by what the reference knows of the sensor (the spread of its frames, the
depth step). The mean displacement over every square of 1 and 2 tiles (``_SCALES``, every
position) is compared with its standard deviation, ``sigma sqrt((1 + 1/N) / n)`` for ``n`` pixels
against the mean of ``N`` reference frames (the reference's own noise is shared by the
pixels of its smoothing window). The frame is idle when no square stands out by more than
the threshold at which noise alone exceeds it somewhere in the frame with probability
``GATE_FALSE_ALARM`` (Bonferroni over every square tested). A square averages more pixels
than the analysis's window and smoothing do, so a press whose single pixels are deep in the
noise stands out in it before the analysis can find it (tested against the detection limit
of the ungated analysis on simulated presses). The model assumes the pixels' noise
independent; a sensor whose noise is correlated over the window makes the squares noisier
than assumed, and idle frames then open crops (slower, never less found).

*Idle.* The result is the reference's own analysis at the analysis scale (against itself: no
deformation, computed once per reference and options), with the frame's points and its
displacement; ``parameters["change"]["gate"]`` says what was tested.

*Changed.* The box around every changed square and every pixel that came into view (the
tool over the background: another surface, which a deformation's ring must not be taken by),
grown by what the analysis reads around a deformation (the footprint's reference ring, the
window, the smoothing passes), is analysed as an organized sub-image against the same
reference (its cached surface and segmentation sliced, its noise measured in the frame's
blocks), and the result is put back in the frame's indexing over the idle arrays. A
deformation reaching the edge of the crop grows it until it does not.

What differs from the frame analysed whole: the thresholds taken from the curvature
histogram, the base plane, the frame's own segmentation and the robust spreads are the
crop's, not the frame's; outside the crop the per-point arrays are the idle frame's.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ._checks import _Options, options_key
from ._pixel_noise import NOISE_BLOCK_FRACTION, depth_step
from .change import OCCLUDER_SIGMAS, PixelReference
from .footprint import SMOOTHING_PASSES

if TYPE_CHECKING:
    from .result import Deformation

__all__ = ["GATE_FALSE_ALARM", "gated_analysis", "gate_test"]

#: The chance that a frame of noise only (nothing changed) is found changed somewhere: the
#: family-wise false alarm of the gate's tests. A false alarm costs the analysis of a crop.
GATE_FALSE_ALARM = 1e-3
#: The squares tested, in tiles of the analysis window. The analysis reads a deformation through
#: its window (the curvature) and its smoothing passes (the footprint's displacement); a square
#: of two windows averages four times the pixels of the widest of them, and any wider press is
#: at least that deep over such a square.
_SCALES = (1, 2)
#: A square is tested when it holds at least this many pixels (its mean is then near normal).
_MIN_PIXELS = 16
#: A crop grows this many times at most (each by its margin) before the frame is analysed whole.
_MAX_GROWTH = 4
#: Gaussian noise's mean |x - y| over its standard deviation: 2 / sqrt(pi).
_MEAN_ABS_DIFF = 2.0 / math.sqrt(math.pi)


@dataclasses.dataclass(frozen=True, eq=False)
class _Model:
    """What the gate needs of a reference at one analysis scale (computed once)."""

    tile: int
    valid: np.ndarray
    normals: np.ndarray
    offset: np.ndarray
    # Per tile: the noise floor the reference knows (spread of its frames, depth step)
    floor: np.ndarray
    scales: tuple
    threshold: float
    n_tests: int


@dataclasses.dataclass(frozen=True, eq=False)
class GateTest:
    """The gate's verdict on one frame: its displacement, the changed tiles and the record."""

    displacement: np.ndarray
    changed: np.ndarray  # (tiles_h, tiles_w) bool
    record: dict
    both: np.ndarray
    seen: tuple  # the pixel box of the tiles with a pixel valid in the frame or the reference

    @property
    def idle(self) -> bool:
        return not self.changed.any()


def _model(reference: PixelReference, nb_parameters: dict, window: int) -> _Model:
    key = ("gate",) + tuple(
        sorted((k, v) for k, v in nb_parameters.items() if k in ("k", "radius", "window"))
    )
    cache = reference._normals
    if key not in cache:
        n, offset, smooth = reference.surface(nb_parameters)
        h, w = reference.shape
        tile = max(2, int(window))
        ok = reference.valid
        u = reference.points - reference.viewpoint
        r = np.linalg.norm(u, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.abs(np.einsum("ij,ij->i", np.nan_to_num(u / r[:, None]), n))
            step = depth_step(reference.points[:, 2], ok) * r / np.abs(reference.points[:, 2])
        # the floors of PixelReference.displacement, at their smaller (smoothed) value
        floor = np.nan_to_num(step) / np.sqrt(12.0)
        if reference.n_frames > 1:
            floor = np.fmax(
                floor,
                np.nan_to_num(reference._typical_spread())
                * np.sqrt(1.0 + 1.0 / reference.n_frames),
            )
        floor = np.where(ok, floor * cos, np.nan)
        th, tw = -(-h // tile), -(-w // tile)
        padded = np.full((th * tile, tw * tile), np.nan)
        padded[:h, :w] = floor.reshape(h, w)
        with np.errstate(invalid="ignore"):
            blocks = padded.reshape(th, tile, tw, tile)
            floor_t = np.nan_to_num(
                np.nanmin(np.where(np.isfinite(blocks), blocks, np.inf), axis=(1, 3)), posinf=0.0
            )
        scales = tuple(s for s in _SCALES if s <= max(th, tw))
        n_tests = sum(max(th - s + 1, 1) * max(tw - s + 1, 1) for s in scales)
        from scipy.special import ndtri

        threshold = float(ndtri(1.0 - GATE_FALSE_ALARM / (2.0 * n_tests)))
        # the reference's own arrays (finite wherever the reference is valid, the only pixels read)
        cache[key] = _Model(
            tile,
            np.ascontiguousarray(ok),
            np.ascontiguousarray(n, dtype=np.float64),
            np.ascontiguousarray(offset, dtype=np.float64),
            floor_t,
            tuple(scales),
            threshold,
            n_tests,
        )
    return cache[key]


def gate_test(reference: PixelReference, cloud, nb_parameters: dict, window: int) -> GateTest:
    """The gate's test of ``cloud`` (an organized frame of the reference's camera)."""
    # imported here: its kernel has an explicit signature, so importing it compiles it, and a
    # run without a fixed camera's reference never needs it
    from .._kernels.changetiles import ABS_DIFF, COUNT, NEW, PAIRS, SUM, UNMATCHED, tile_sums

    m = _model(reference, nb_parameters, window)
    h, w = reference.shape
    tile = m.tile
    th, tw = -(-h // tile), -(-w // tile)
    disp = np.empty(h * w)
    sums = np.empty((th, tw, 6))
    fvalid = np.ascontiguousarray(cloud.valid, dtype=bool)
    tile_sums(
        np.ascontiguousarray(cloud.points, dtype=np.float64),
        fvalid,
        m.valid,
        m.normals,
        m.offset,
        h,
        w,
        tile,
        disp,
        sums,
    )
    # the noise per pixel, in the change map's blocks (NOISE_BLOCK_FRACTION of the image)
    nb = max(1, round(max(8, round(NOISE_BLOCK_FRACTION * min(h, w))) / tile))
    bh, bw = -(-th // nb), -(-tw // nb)
    pad = np.zeros((bh * nb, bw * nb, 2))
    pad[:th, :tw] = sums[:, :, [ABS_DIFF, PAIRS]]
    block = pad.reshape(bh, nb, bw, nb, 2).sum(axis=(1, 3))
    total = sums[:, :, PAIRS].sum()
    whole = sums[:, :, ABS_DIFF].sum() / total / _MEAN_ABS_DIFF if total else 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        sigma_b = np.where(
            block[..., 1] >= 64, block[..., 0] / block[..., 1] / _MEAN_ABS_DIFF, whole
        )
    sigma = np.fmax(np.repeat(np.repeat(sigma_b, nb, axis=0), nb, axis=1)[:th, :tw], m.floor)
    factor = 1.0 + 1.0 / reference.n_frames
    s_sum, s_cnt = sums[:, :, SUM], sums[:, :, COUNT]
    s_var = s_cnt * sigma * sigma * factor
    changed = np.zeros((th, tw), dtype=bool)
    z_max = 0.0
    for s in m.scales:
        S, N, V = (_box(a, s) for a in (s_sum, s_cnt, s_var))
        with np.errstate(invalid="ignore", divide="ignore"):
            z = np.where((N >= _MIN_PIXELS) & (V > 0), np.abs(S) / np.sqrt(V), 0.0)
        z_max = max(z_max, float(z.max()) if z.size else 0.0)
        hit = z > m.threshold
        if hit.any():  # every tile (seen in both) of a square that stood out
            squares = np.zeros_like(changed)
            for i, j in np.ndindex(min(s, th), min(s, tw)):
                squares[i : i + hit.shape[0], j : j + hit.shape[1]] |= hit
            changed |= squares & (s_cnt > 0)
    record = {
        "applied": True,
        "tested": "mean displacement over squares of tiles of the window",
        "tile": tile,
        "scales": list(m.scales),
        "n_tests": m.n_tests,
        "false_alarm": GATE_FALSE_ALARM,
        "threshold_sigmas": m.threshold,
        "max_sigmas": z_max,
        "changed_tiles": int(changed.sum()),
        "n_tiles": th * tw,
        "n_unmatched": int(sums[:, :, UNMATCHED].sum()),
        "median_noise": float(np.median(sigma[s_cnt > 0])) if (s_cnt > 0).any() else None,
    }
    rows, cols = np.nonzero((s_cnt > 0) | (sums[:, :, UNMATCHED] > 0))
    seen = (
        (
            int(rows.min()) * tile,
            min(h, (int(rows.max()) + 1) * tile),
            int(cols.min()) * tile,
            min(w, (int(cols.max()) + 1) * tile),
        )
        if rows.size
        else (0, h, 0, w)
    )
    if changed.any():
        # what came into view (the tool over the background) is one of the analysis's other surfaces
        changed |= sums[:, :, NEW] > 0
        # something in front of the reference (a tile nearer by the change map's occluder rule: the
        # tool, a hand) cuts the frame's surfaces apart where the reference's were whole: the frame's
        # own segmentation needs the whole view
        with np.errstate(invalid="ignore", divide="ignore"):
            front = (s_cnt > 0) & (s_sum / np.maximum(s_cnt, 1) > OCCLUDER_SIGMAS * sigma)
        record["in_front"] = int(front.sum())
        if front.any():
            changed[:] = True
    return GateTest(
        disp, changed & _within(seen, tile, changed.shape), record, fvalid & m.valid, seen
    )


def _within(box, tile, shape):
    """The tiles of a pixel box."""
    out = np.zeros(shape, dtype=bool)
    out[box[0] // tile : -(-box[1] // tile), box[2] // tile : -(-box[3] // tile)] = True
    return out


def _box(a, s):
    """Sums of ``a`` over every ``s`` x ``s`` square of it (all the whole squares' positions)."""
    if s == 1:
        return a
    c = np.zeros((a.shape[0] + 1, a.shape[1] + 1))
    c[1:, 1:] = a.cumsum(0).cumsum(1)
    s0, s1 = min(s, a.shape[0]), min(s, a.shape[1])
    return c[s0:, s1:] - c[:-s0, s1:] - c[s0:, :-s1] + c[:-s0, :-s1]


# -- the analysis behind the gate ----------------------------------------------------------


def gated_analysis(analyze_part, cloud, reference: PixelReference, options: _Options):
    """The analysis of ``cloud`` against ``reference`` made only where ``cloud`` changed (the
    module notes), or a str saying why the gate does not apply (the frame is then analysed
    whole): no fixed scale (a ``window``, a ``radius`` or a ``scale`` chosen beforehand, as a
    sequence has: one frame's automatic choice is its own), or not a frame of the reference's
    pixel grid.

    ``analyze_part(part, part_reference, options)`` analyses an organized cloud against a
    :class:`~curvskel.core.change.PixelReference` with the call's ``options`` (the
    :func:`~curvskel.core.pipeline.analyze` options record), ungated: the reference against
    itself, and each crop against the reference's pixels in it."""
    from .scale import window_for_radius
    from .surfaces import probe_step

    t0 = time.perf_counter()
    fixed = (
        options.scale is not None
        or options.radius is not None
        or isinstance(options.window, (int, np.integer))
    )
    if not fixed or options.k is not None:
        return "no fixed window or radius (a sequence's scale, `window=N`, `radius=R`, `scale=`)"
    if not cloud.organized or tuple(cloud.shape) != tuple(reference.shape):
        return "not a frame of the reference's pixel grid"
    template = _template(analyze_part, reference, options)
    nb = template.parameters["neighborhood"]
    spacing, reach = float(template.parameters["spacing"]), float(nb["reach"])
    key: dict[str, float]
    if nb["method"] == "window":
        key, window = {"window": int(nb["value"])}, int(nb["value"])
    elif nb["method"] == "radius":
        key, window = {"radius": float(nb["value"])}, window_for_radius(float(nb["value"]), spacing)
    else:
        return f"{nb['method']} neighbourhoods"
    test = gate_test(reference, cloud, key, window)
    if test.idle:
        return _idle(template, cloud, test, t0)
    # what the analysis reads around a deformation: its footprint's reference ring (2 reaches and
    # 3 edges out), the window of the ring's points, the smoothing passes
    margin = (
        int(math.ceil((2.0 * reach + 3.0 * spacing) / spacing)) + window // 2 + SMOOTHING_PASSES
    )
    # the pixels outside the box of those seen are invalid in both: nothing to analyse there; a
    # margin of them kept, so that at the crop's edge every filter of the analysis (windows, the
    # segmentation's) meets invalid pixels as in the frame, not the edge of an image
    h, w = reference.shape
    a0, a1, b0, b1 = test.seen
    limits = (max(0, a0 - margin), min(h, a1 + margin), max(0, b0 - margin), min(w, b1 + margin))
    boxes = _boxes(test.changed, test.record["tile"], margin, limits)
    labels = reference._normals.get("surfaces")
    if labels is not None and labels.max() > 0:
        # the reference shows several surfaces (the tool above the sheet, a box on a table): the
        # frame's own segmentation, which cuts one from another where they meet, is made on the
        # whole view, and a crop would cut a surface the view shows whole
        boxes = [limits]
        test.record["whole_view"] = f"the reference shows {int(labels.max()) + 1} surfaces"
    # the crop's first pixel on the frame's crease-probe grid (its decimated pixels the frame's)
    step = probe_step(reference.shape)
    parts = []
    for box in boxes:
        for _ in range(_MAX_GROWTH):
            box = (box[0] - box[0] % step, box[1], box[2] - box[2] % step, box[3])
            part = _crop_analysis(analyze_part, cloud, reference, options, box)
            grown = _grown(part, box, margin, limits)
            if grown == box:
                break
            box = grown
        else:
            return f"a deformation still reached the edge of its crop after {_MAX_GROWTH} crops"
        parts.append((box, part))
    return _embed(template, cloud, test, parts, t0, margin)


def _template(analyze_part, reference: PixelReference, options: _Options):
    """The reference against itself at the analysis scale (no deformation): the idle frame's
    per-point arrays. Once per reference and options."""
    key = ("gate-template", options_key(options))
    if key not in reference._normals:
        template = analyze_part(reference.cloud(), reference, options)
        # Each frame has its own
        reference._normals[key] = dataclasses.replace(template, displacement=None)
    return reference._normals[key]


def _idle(template, cloud, test: GateTest, t0):
    ms = 1e3 * (time.perf_counter() - t0)
    return dataclasses.replace(
        template,
        cloud=dataclasses.replace(cloud, valid=test.both),
        parameters=_parameters(template, test, []),
        displacement=test.displacement,
        timings={"gate": ms / 1e3, "total": ms / 1e3},
        compile_s=0.0,
    )


def _parameters(base, test: GateTest, boxes) -> dict:
    p = dict(base.parameters)
    change = dict(p.get("change") or {})
    change.update(
        n_kept=int(test.both.sum()),
        n_occluded=0,
        n_occluders=0,
        n_unmatched=test.record["n_unmatched"],
    )
    gate = dict(test.record, idle=not boxes, crops=[list(map(int, b)) for b in boxes])
    p["change"] = {**change, "gate": gate}
    return p


def _boxes(changed, tile, margin, limits):
    """The pixel box ``(r0, r1, c0, c1)`` around every changed tile, grown by ``margin`` pixels,
    within ``limits`` (a box): one crop, so that each deformation's analysis sees every other
    surface that came into view (the tool and its shaft), as the frame's does."""
    a0, a1, b0, b1 = limits
    rows, cols = np.nonzero(changed)
    return [
        (
            max(a0, int(rows.min()) * tile - margin),
            min(a1, (int(rows.max()) + 1) * tile + margin),
            max(b0, int(cols.min()) * tile - margin),
            min(b1, (int(cols.max()) + 1) * tile + margin),
        )
    ]


def _sub_reference(reference: PixelReference, box) -> PixelReference:
    """The reference's pixels in ``box``, its cached per-pixel arrays (surfaces at each scale,
    typical spread, segmentation) sliced, and the image's noise blocks: the full image's
    values, not the crop's own."""
    (r0, r1, c0, c1), (h, w), shape = box, reference.shape, reference.shape
    sub = dataclasses.replace(  # its other fields (frames, source, units, excess) the same
        reference,
        points=_crop(reference.points, shape, box),
        spread=_crop(reference.spread, shape, box),
        shape=(r1 - r0, c1 - c0),
        _normals={},
    )
    for k, v in reference._normals.items():
        if _gate_key(k):
            continue
        if isinstance(v, np.ndarray) and v.shape[:1] == (h * w,):
            sub._normals[k] = _crop(v, shape, box)
        elif isinstance(v, tuple) and all(
            isinstance(a, np.ndarray) and a.shape[:1] == (h * w,) for a in v
        ):
            sub._normals[k] = tuple(_crop(a, shape, box) for a in v)
    if "surfaces-key" in reference._normals:  # the options the sliced segmentation was made with
        sub._normals["surfaces-key"] = reference._normals["surfaces-key"]
    # the noise of the crop's difference measured in the frame's blocks, not the crop's own
    b = max(8, int(round(NOISE_BLOCK_FRACTION * min(h, w))))
    sub._normals["grid"] = (b, r0 % b, c0 % b)
    return sub


def _crop_analysis(analyze_part, cloud, reference, options, box):
    """The analysis of ``cloud``'s pixels in ``box`` against the reference's, and the frame's
    indices of the crop's points (row-major)."""
    (r0, r1, c0, c1), w, shape = box, reference.shape[1], reference.shape
    idx = (np.arange(r0, r1)[:, None] * w + np.arange(c0, c1)[None, :]).ravel()
    fields = {k: _crop(v, shape, box) for k, v in (cloud.fields or {}).items()}
    sub = dataclasses.replace(
        cloud,
        points=_crop(cloud.points, shape, box),
        valid=_crop(cloud.valid, shape, box),
        shape=(r1 - r0, c1 - c0),
        fields=fields,
    )
    return analyze_part(sub, _held_sub_reference(reference, box), options), idx


def _crop(a, shape, box):
    """``a[idx]``, ``idx`` the pixel box's row-major indices in an image of ``shape``: a slice's copy."""
    r0, r1, c0, c1 = box
    return a.reshape(tuple(shape) + a.shape[1:])[r0:r1, c0:c1].copy().reshape((-1,) + a.shape[1:])


def _put(out, shape, box, values):
    """``out[idx] = values`` (see :func:`_crop`) through a slice of C-contiguous ``out``'s image."""
    (r0, r1, c0, c1), rest = box, out.shape[1:]
    assert out.flags.c_contiguous
    out.reshape(tuple(shape) + rest)[r0:r1, c0:c1] = np.reshape(values, (r1 - r0, c1 - c0) + rest)


def _held_sub_reference(reference: PixelReference, box) -> PixelReference:
    """:func:`_sub_reference`, with the pixel pitch of its box (:meth:`PixelReference.pitch`, which `same_camera` reads:
    a pass over every pixel of the crop's reference) kept on ``reference`` for the next frame's
    crop of the same box (the last box's only: the memory held stays flat)."""
    sub = _sub_reference(reference, box)
    held = reference._normals.get(("gate-pitch",))
    if held is None or held[0] != tuple(box):
        reference._normals[("gate-pitch",)] = (tuple(box), sub.pitch())
    else:
        sub._normals["pitch"] = held[1]
    return sub


def _gate_key(k) -> bool:
    """Whether ``k`` is a key of the gate's own entries in a reference's cache."""
    return isinstance(k, tuple) and str(k[0]).startswith("gate")


def _grown(part, box, margin, limits):
    """``box`` grown where a deformation of its analysis comes within ``margin`` of an edge
    that is not one of ``limits``."""
    analysis, _ = part
    r0, r1, c0, c1 = box
    a0, a1, b0, b1 = limits
    ww = c1 - c0
    for d in analysis.deformations:
        ij = np.asarray(d.region.indices)
        rows, cols = ij // ww + r0, ij % ww + c0
        if r0 > a0 and rows.min() - margin < r0:
            r0 = max(a0, rows.min() - 2 * margin)
        if r1 < a1 and rows.max() + margin >= r1:
            r1 = min(a1, rows.max() + 2 * margin + 1)
        if c0 > b0 and cols.min() - margin < c0:
            c0 = max(b0, cols.min() - 2 * margin)
        if c1 < b1 and cols.max() + margin >= c1:
            c1 = min(b1, cols.max() + 2 * margin + 1)
    return (int(r0), int(r1), int(c0), int(c1))


def _embed(template, cloud, test: GateTest, parts, t0, margin):
    """The crops' analyses put back in the frame's indexing over the reference's arrays."""
    from .skeleton import Skeleton

    n = cloud.n_points
    valid = test.both.copy()
    curv = template.curvature
    c, normals, eig = curv.curvature.copy(), curv.normals.copy(), curv.eigenvalues.copy()
    levels, region = template.levels.copy(), np.full(n, -1, dtype=np.int32)
    boundary, height = np.zeros(n, dtype=bool), template.height.copy()
    disp = test.displacement.copy()
    deformations: list[Deformation] = []
    rejected: dict[str, int] = {}
    timings: dict[str, float] = {}
    shape = tuple(cloud.shape)
    for box, (a, idx) in parts:
        for out, values in (
            (valid, a.cloud.valid),
            (c, a.curvature.curvature),
            (normals, a.curvature.normals),
            (eig, a.curvature.eigenvalues),
            (levels, a.levels),
            (height, a.height),
            (boundary, a.boundary),
            (disp, a.displacement),
            (region, np.where(a.region >= 0, a.region + len(deformations), -1)),
        ):
            if values is not None:
                _put(out, shape, box, values)
        for d in a.deformations:
            m = idx.astype(np.int64)
            g = d.region
            reg = dataclasses.replace(
                g,
                indices=m[g.indices],
                boundary_indices=m[g.boundary_indices],
                critical=int(m[g.critical]),
                seed_index=int(m[g.seed_index]),
            )
            s = d.skeleton
            pred = np.where(s.predecessor >= 0, m[np.maximum(s.predecessor, 0)], -1)
            skel = Skeleton(
                int(m[s.critical]),
                m[s.region],
                s.distance,
                pred,
                m[s.boundary_indices],
                m[s.targets],
                [m[p] for p in s.paths],
                s.lengths,
            )
            desc = dataclasses.replace(
                d.description,
                paths=[dataclasses.replace(p, indices=m[p.indices]) for p in d.description.paths],
            )
            deformations.append(
                dataclasses.replace(
                    d, id=len(deformations), region=reg, skeleton=skel, description=desc
                )
            )
        for k, v in a.rejected.items():
            rejected[k] = rejected.get(k, 0) + v
        for k, v in a.timings.items():
            timings[k] = timings.get(k, 0.0) + v
    first = parts[0][1][0]
    test_boxes = [b for b, _ in parts]
    params = _parameters(first, test, test_boxes)
    params["change"]["gate"].update(
        margin=margin,
        crop_pixels=int(sum(len(i) for _, (_, i) in parts)),
        crop_change=[a.parameters.get("change") for _, (a, _) in parts],
    )
    for k in ("n_kept", "n_occluded", "n_occluders"):
        params["change"][k] = int(sum(a.parameters["change"][k] for _, (a, _) in parts)) + (
            int(test.both.sum())
            - int(
                sum(
                    a.parameters["change"]["n_kept"] + a.parameters["change"]["n_occluded"]
                    for _, (a, _) in parts
                )
            )
            if k == "n_kept"
            else 0
        )
    params["change"]["n_unmatched"] = test.record["n_unmatched"]
    timings["total"] = time.perf_counter() - t0
    field_ = dataclasses.replace(curv, curvature=c, normals=normals, eigenvalues=eig)
    return dataclasses.replace(
        first,
        cloud=dataclasses.replace(cloud, valid=valid),
        parameters=params,
        curvature=field_,
        levels=levels,
        region=region,
        boundary=boundary,
        height=height,
        displacement=disp,
        deformations=deformations,
        rejected=rejected,
        timings=timings,
        compile_s=0.0,
    )
