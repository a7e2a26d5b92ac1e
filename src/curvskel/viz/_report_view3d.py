"""The data of the report's interactive 3-D view: decimated points and colourings, per frame.

Arrays travel as base64 little-endian typed arrays (decoded in the page into
``Float32Array`` etc., which plotly.js draws directly): about 4 bytes per
value instead of ~20 characters of JSON text.
"""

from __future__ import annotations

import base64

import numpy as np

from ._plot_data import AXIS_VIEW_DEGREES, MEASURED_LAYERS, ResultView
from ._plot_style import CURVATURE_LABEL, NONE_COLOR, display_units, level_colors, region_color
from ._report_html import plotly_text

__all__ = ["MAX_VIEW_POINTS", "EXAGGERATIONS", "display_indices", "frame_payload", "scene_payload"]

#: The 3-D view shows at most this many points per frame; every point of a
#: deformation (region, boundary, paths) is kept, the rest is a seeded sample.
MAX_VIEW_POINTS = 60_000
#: Height exaggerations offered in the view (along the sheet's normal axis).
EXAGGERATIONS = (1, 2, 5, 10, 20)
#: The default exaggeration makes the height range at least this fraction of
#: the sheet's extent, so millimetre dents on a 30 cm sheet can be seen.
EXAGGERATE_TO = 0.12
_CURVATURE_SCALE = "Viridis"
_HEIGHT_SCALE = "RdBu"


def _b64(values, dtype: str) -> dict:
    arr = np.ascontiguousarray(np.asarray(values), dtype=np.dtype(dtype).newbyteorder("<"))
    return {"dtype": dtype.lstrip("<"), "b64": base64.b64encode(arr.tobytes()).decode("ascii")}


#: Compact views (sequence reports) store a value as a 16-bit step of its
#: frame's range when that step is at most this fraction of the point spacing
#: (coordinates) or of the range (colour values): invisible on screen, half
#: the bytes of float32.
QUANTIZE_SPACING = 0.1
_Q_NAN = 65535


def _quantized(values, *, max_step: float | None = None) -> dict | None:
    """``values`` as uint16 steps of their range (65535 = NaN), or None when the step would exceed ``max_step``."""
    v = np.asarray(values, dtype=np.float64)
    finite = np.isfinite(v)
    lo = float(v[finite].min()) if finite.any() else 0.0
    hi = float(v[finite].max()) if finite.any() else 0.0
    step = (hi - lo) / (_Q_NAN - 1) or 1.0
    if max_step is not None and hi > lo and step > max_step:
        return None
    q = np.full(v.shape, _Q_NAN, dtype="<u2")
    q[finite] = np.rint((v[finite] - lo) / step).astype("<u2")
    return {
        "dtype": "q2",
        "lo": lo,
        "step": step,
        "b64": base64.b64encode(q.tobytes()).decode("ascii"),
    }


def _compact_xyz(points, spacing: float, dtype: str) -> dict:
    out = {}
    for i, k in enumerate("xyz"):
        q = _quantized(points[:, i], max_step=QUANTIZE_SPACING * spacing) if spacing > 0 else None
        out[k] = q if q is not None else _b64(points[:, i], dtype)
    return out


def _coords_dtype(points, spacing: float) -> str:
    # float32 keeps ~7 digits: enough unless the coordinates are far from the
    # origin compared with the point spacing (UTM-like scans).
    big = float(np.nanmax(np.abs(points))) if points.size else 0.0
    return "<f4" if spacing <= 0 or big * 2.0**-23 < 0.01 * spacing else "<f8"


def _xyz(points, dtype: str) -> dict:
    return {k: _b64(points[:, i], dtype) for i, k in enumerate("xyz")}


def display_indices(
    v: ResultView, max_points: int = MAX_VIEW_POINTS, rng: int = 0, *, strict: bool = False
) -> np.ndarray:
    """Valid points to show: every deformation point, and a seeded sample of the others.

    ``strict``: at most ``max_points`` unless the skeleton and boundary alone
    hold more (a deformation's inside is then sampled too).
    """
    ok = v.valid & np.isfinite(v.points).all(axis=1)
    must = ok & ((v.region >= 0) | v.boundary)
    core = ok & v.boundary
    for d in v.deformations:
        must[d.critical] = core[d.critical] = True
        for p in d.paths:
            must[p.indices] = core[p.indices] = True
    must &= ok
    if strict and must.sum() > max_points:
        inside = np.flatnonzero(must & ~core)
        n_inside = max(int(max_points) - int(core.sum()), 0)
        if inside.size > n_inside:
            must = core.copy()
            must[np.random.default_rng(rng).choice(inside, n_inside, replace=False)] = True
    rest = np.flatnonzero(ok & ~must)
    n_more = max(int(max_points) - int(must.sum()), 0)
    if rest.size > n_more:
        rest = np.random.default_rng(rng).choice(rest, n_more, replace=False)
    return np.sort(np.concatenate([np.flatnonzero(must), rest]))


def _steps(colors) -> list:
    """A plotly colorscale of flat steps, one per category."""
    n = len(colors)
    out = []
    for i, c in enumerate(colors):
        out += [[i / n, c], [(i + 1) / n, c]]
    return out


def _modes(
    v: ResultView,
    curvature_max: float,
    height_max: float,
    hunit: str,
    layer_max: dict | None = None,
) -> dict:
    n = v.n_levels
    edges = v.level_edges
    lev_text = ["0 flat"] + [f"{i} (≥{edges[i - 1]:.2g})" for i in range(1, n)]
    m = len(v.deformations)
    reg_colors = [NONE_COLOR] + [region_color(d.id) for d in v.deformations]
    return {
        "curvature": {
            "key": "curvature",
            "colorscale": _CURVATURE_SCALE,
            "cmin": 0.0,
            "cmax": curvature_max,
            "title": CURVATURE_LABEL.replace(" λ", "<br>λ"),
            "hover": "curvature %{marker.color:.4g}",
        },
        "level": {
            "key": "level",
            "colorscale": _steps(level_colors(n)),
            "cmin": -0.5,
            "cmax": n - 0.5,
            "title": "level",
            "tickvals": list(range(n)),
            "ticktext": lev_text,
            "hover": "level %{marker.color}",
        },
        "region": {
            "key": "region",
            "colorscale": _steps(reg_colors),
            "cmin": -1.5,
            "cmax": m - 0.5,
            "title": "deformation",
            "tickvals": list(range(-1, m)),
            "ticktext": ["none"] + [f"{d.id}: {d.kind}" for d in v.deformations],
            "hover": "deformation %{marker.color}",
        },
        "height": {
            "key": "height",
            "colorscale": _HEIGHT_SCALE,
            "cmin": -height_max,
            "cmax": height_max,
            "title": f"height [{hunit}]",
            "hover": f"height %{{marker.color:.3f}} {hunit}",
        },
        **_measured_modes(v, hunit, layer_max or {}),
    }


def _measured_modes(v: ResultView, hunit: str, top: dict) -> dict:
    """Colourings of a run against a reference: the displacement, M3C2's LoD95 and significance."""
    out = {}
    if "displacement" in v.measured:
        m = top.get("displacement", 1.0)
        out["displacement"] = {
            "key": "displacement",
            "colorscale": _HEIGHT_SCALE,
            "cmin": -m,
            "cmax": m,
            "title": f"displacement [{hunit}]",
            "hover": f"displacement %{{marker.color:.3f}} {hunit}",
        }
    if "lod95" in v.measured:
        out["lod95"] = {
            "key": "lod95",
            "colorscale": _CURVATURE_SCALE,
            "cmin": 0.0,
            "cmax": top.get("lod95", 1.0),
            "title": f"LoD95 [{hunit}]",
            "hover": f"LoD95 %{{marker.color:.3f}} {hunit}",
        }
    if "significant" in v.measured:
        out["significant"] = {
            "key": "significant",
            "colorscale": _steps([NONE_COLOR, "#d62728"]),
            "cmin": -0.5,
            "cmax": 1.5,
            "title": "change",
            "tickvals": [0, 1],
            "ticktext": ["within LoD95", "significant"],
            "hover": "significant %{marker.color}",
        }
    return out


def _measured_values(v: ResultView, shown, hf: float, compact: bool) -> dict:
    out: dict = {}
    for key, a in v.measured.items():
        if key == "significant":
            out[key] = _b64(np.nan_to_num(a[shown]) > 0, "<i1")
            continue
        # Lengths in the display unit; NaN as the height's
        x = np.nan_to_num(a[shown] * hf, nan=0.0)
        out[key] = _quantized(x) if compact else _b64(x, "<f4")
    return out


def measured_max(views: list[ResultView], hf: float) -> dict:
    """The colour range of each measured length layer over ``views`` (one scale for a sequence)."""
    out = {}
    for key in ("displacement", "lod95"):
        tops = [
            float(np.nanmax(np.abs(v.measured[key]))) * hf
            for v in views
            if key in v.measured and np.isfinite(v.measured[key]).any()
        ]
        if tops:
            out[key] = max(tops) or 1.0
    return out


def frame_payload(
    v: ResultView,
    *,
    label: str,
    max_points: int = MAX_VIEW_POINTS,
    curvature_max: float | None = None,
    height_max: float | None = None,
    compact: bool = False,
    layer_max: dict | None = None,
) -> dict:
    """One frame of the view: points, per-point colourings, boundary, skeleton, critical points.

    ``compact`` stores the shown points and their colour values as 16-bit
    steps of their ranges where that is finer than ``QUANTIZE_SPACING`` of
    the point spacing (sequence reports: many frames in one file).
    """
    idx = display_indices(v, max_points, strict=compact)
    hunit, hf = display_units(v.units)["length"]
    hunit = plotly_text(hunit)
    c = v.curvature[idx]
    defined = np.isfinite(c)
    shown, undefined = idx[defined], idx[~defined]
    dtype = _coords_dtype(v.points[shown], v.spacing)
    height = np.nan_to_num(v.height[shown] * hf, nan=0.0)
    cmax = (
        curvature_max
        if curvature_max is not None
        else float(np.max(c[defined], initial=0.0)) or 1.0
    )
    hmax = (
        height_max if height_max is not None else float(np.max(np.abs(height), initial=0.0)) or 1.0
    )
    out: dict = {
        "label": label,
        "n_valid": int(v.valid.sum()),
        "n_shown": int(idx.size),
        "marker_size": 2.0 if shown.size > 30_000 else 3.0 if shown.size > 8_000 else 4.0,
        "points": _compact_xyz(v.points[shown], v.spacing, dtype)
        if compact
        else _xyz(v.points[shown], dtype),
        "values": {
            "curvature": _quantized(c[defined]) if compact else _b64(c[defined], "<f4"),
            "level": _b64(v.levels[shown], "<i1" if compact and v.n_levels < 128 else "<i2"),
            "region": _b64(
                v.region[shown], "<i1" if compact and len(v.deformations) < 127 else "<i2"
            ),
            "height": _quantized(height) if compact else _b64(height, "<f4"),
            **_measured_values(v, shown, hf, compact),
        },
        "undefined": _xyz(v.points[undefined], dtype) if undefined.size else None,
        "boundary": (
            (_compact_xyz if compact else lambda p, _s, d: _xyz(p, d))(
                v.points[v.boundary & v.valid], v.spacing, dtype
            )
            if v.boundary.any()
            else None
        ),
        "modes": _modes(
            v, cmax, hmax, hunit, layer_max if layer_max is not None else measured_max([v], hf)
        ),
        "deformations": [],
    }
    lu, lf = display_units(v.units)["length"]
    lu = plotly_text(lu)
    for d in v.deformations:
        segments = []
        for p in d.paths:
            segments.append(v.points[p.indices])
            segments.append(np.full((1, 3), np.nan))  # a gap: one trace draws every path
        lines = np.concatenate(segments) if segments else np.empty((0, 3))
        out["deformations"].append(
            {
                "id": d.id,
                "kind": d.kind,
                "color": region_color(d.id),
                "text": f"{d.id}: {d.kind}, {abs(d.depth) * lf:.2f} {lu} deep",
                "paths": _xyz(lines, "<f8" if dtype == "<f8" else "<f4"),
                "critical": v.points[d.critical].tolist(),
            }
        )
    return out


def _exaggeration(views: list[ResultView], lo, hi):
    normal = views[0].plane[1]
    k = int(np.argmax(np.abs(normal)))
    if abs(normal[k]) < np.cos(np.radians(AXIS_VIEW_DEGREES)):
        return None, 1, normal
    span = hi - lo
    others = max(span[j] for j in range(3) if j != k)
    default = next(
        (f for f in EXAGGERATIONS if span[k] * f >= EXAGGERATE_TO * others), EXAGGERATIONS[-1]
    )
    return k, default, normal


def scene_payload(
    views: list[ResultView],
    labels: list[str],
    *,
    max_points: int | list[int] = MAX_VIEW_POINTS,
    default_mode: str = "curvature",
    initial_frame: int = 0,
    compact: bool = False,
) -> dict:
    """The whole view: frames sharing one colour scale, one box and one camera."""
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for v in views:
        p = v.points[v.valid]
        if p.size:
            lo = np.minimum(lo, np.nanmin(p, axis=0))
            hi = np.maximum(hi, np.nanmax(p, axis=0))
    pad = 0.02 * (hi - lo) + 1e-9 * float(np.max(hi - lo))
    lo, hi = lo - pad, hi + pad
    hf = display_units(views[0].units)["length"][1]
    cmax = max(
        (float(np.nanmax(v.curvature)) for v in views if np.isfinite(v.curvature).any()),
        default=1.0,
    )
    hmax = max(
        (float(np.nanmax(np.abs(v.height))) * hf for v in views if np.isfinite(v.height).any()),
        default=1.0,
    )
    budget = max_points if isinstance(max_points, list) else [max_points] * len(views)
    layers = measured_max(views, hf)
    frames = [
        frame_payload(
            v,
            label=lab,
            max_points=m,
            curvature_max=cmax or 1.0,
            height_max=hmax or 1.0,
            compact=compact,
            layer_max=layers,
        )
        for v, lab, m in zip(views, labels, budget, strict=True)
    ]
    k, default, normal = _exaggeration(views, lo, hi)
    # look at the surface from the side its normal points to (a depth camera's side),
    # from above and in front, with the normal up on screen
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    if k is not None:
        n = np.eye(3)[k] * (1.0 if normal[k] >= 0 else -1.0)
    helper = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    front = -(helper - (helper @ n) * n)
    front /= np.linalg.norm(front)
    eye = 1.25 * n + 0.95 * front - 0.3 * np.cross(n, front)
    up = n
    u = plotly_text(views[0].units)
    return {
        "units": u,
        "axes": [f"{n} [{u}]" for n in "xyz"],
        "ranges": [[float(lo[i]), float(hi[i])] for i in range(3)],
        "exaggeration": {
            "axis": k,
            "options": list(EXAGGERATIONS) if k is not None else [1],
            "default": default,
        },
        "camera": {
            "up": dict(zip("xyz", map(float, up), strict=True)),
            "eye": dict(zip("xyz", map(float, eye), strict=True)),
            "center": {"x": 0, "y": 0, "z": 0},
        },
        "default_mode": default_mode,
        # the measured layers where every frame has them (a sequence's reference frame has its own)
        "modes": ["curvature", "level", "region", "height"]
        + [k for k in MEASURED_LAYERS if all(k in v.measured for v in views)],
        "frames": frames,
        "initial_frame": int(initial_frame),
    }
