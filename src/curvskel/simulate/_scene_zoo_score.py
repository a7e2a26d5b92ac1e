"""Scoring an analysis against a scene zoo frame's truth, or a real frame against its labels.

:func:`score` is the scene zoo's rule (GitHub issue "The camera sees a
scene"): IoU on the deformed surface's own points; the pass criteria are the
robustness zoo's (:data:`~curvskel.simulate._zoo_shapes.PASS_IOU`,
``PASS_DEPTH_ERROR``, ``MATCH_IOU``). :func:`score_labelled` scores a real
frame with per-point labels (mOSD: 1-9 the table, 20 and up the objects).
"""

from __future__ import annotations

import numpy as np

from ._zoo import greedy_matches, score_matched
from ._zoo_shapes import MATCH_IOU

__all__ = ["score", "score_labelled", "TABLE_LABELS", "OBJECT_LABEL", "TABLE_IOU", "OBJECT_PURITY"]

#: mOSD labels: 1-9 are (parts of) the supporting table, 20 and up the objects
#: (20-29 the first, 30-39 the second, ...), 0 the NaN points.
TABLE_LABELS = range(1, 10)
OBJECT_LABEL = 20
#: Targets of the issue on mOSD: the table found as one surface with this IoU
#: against label 1 ...
TABLE_IOU = 0.95
#: ... and each object on surfaces of its own: at least this fraction of its
#: points on surfaces whose majority is that object.
OBJECT_PURITY = 0.9


def _found_columns(analysis, n):
    """Per point, the position in ``analysis.deformations`` of its region (-1 none), and the list."""
    found = np.asarray(analysis.region)
    defs = list(analysis.deformations)
    top = max([int(found.max(initial=-1))] + [int(d.id) for d in defs])
    column = np.full(top + 2, -1, dtype=np.int64)
    for j, d in enumerate(defs):
        column[int(d.id) + 1] = j
    cloud = getattr(analysis, "cloud", None)
    valid = np.asarray(cloud.valid, dtype=bool) if cloud is not None else np.ones(n, dtype=bool)
    return column[np.where(valid, found, -1) + 1], defs, valid


def _majority(values, where, minlength) -> int:
    """The most frequent non-negative value of ``values[where]``, -1 if none."""
    v = values[where]
    v = v[v >= 0]
    return int(np.bincount(v, minlength=minlength).argmax()) if v.size else -1


def score(analysis, scene) -> dict:
    """Compare an analysis of ``scene.cloud`` with the scene's truth.

    Parameters
    ----------
    analysis : Analysis
        Needs ``region`` (per-point deformation id, -1 none), ``deformations``
        (each with ``id`` and ``description.depth`` / ``description.kind``)
        and, optionally, ``cloud.valid``.
    scene : BuiltScene

    Returns
    -------
    dict
        JSON-ready: ``n_true``, ``n_found``; ``matches`` ``[[true, found id,
        IoU], ...]``; per true deformation ``iou`` (0 when unmatched),
        ``depth_error`` (relative, of the magnitudes, against the visible
        depth; ``None`` when unmatched), ``found_depth``, ``kind_ok``;
        ``false_positives`` (found ids) and ``fp_surfaces`` (the true surface
        most of each one's points lie on, ``"clutter"`` for outliers and
        flying pixels); ``passed`` and ``why``.

    Notes
    -----
    The IoU of true deformation :math:`i` on host surface :math:`S_i` and
    found region :math:`F_j` is :math:`|T_i \\cap F_j| / |T_i \\cup (F_j
    \\cap S_i)|` over valid points: the found region's points on other
    surfaces (the indenter, a box beside the dent) or on no surface (flying
    pixels, outliers) do not count against it. Matching and the pass rule
    are the robustness zoo's: pairs with IoU >= ``MATCH_IOU`` matched
    greedily, best first; a found deformation below ``MATCH_IOU`` against
    every true one is a false positive; a scene passes with as many found as
    true, no false positive, every true one matched with IoU >= ``PASS_IOU``,
    ``| |found| - |visible true| | <= PASS_DEPTH_ERROR |visible true|`` and
    the right kind. A noise-only scene passes iff nothing is found.
    """
    truth = np.asarray(scene.labels)
    surf = np.asarray(scene.surface)
    f, defs, valid = _found_columns(analysis, len(truth))
    n_true, n_found = len(scene.depths), len(defs)
    t = np.where(valid, truth, -1)
    inter = np.zeros((n_true, n_found))
    both = (t >= 0) & (f >= 0)
    np.add.at(inter, (t[both], f[both]), 1.0)
    size_t = np.bincount(t[t >= 0], minlength=n_true)[:n_true].astype(np.float64)
    on_host = np.zeros((n_true, n_found))
    for i, host in enumerate(scene.hosts):
        sel = (f >= 0) & (surf == host)
        on_host[i] = np.bincount(f[sel], minlength=n_found)[:n_found]
    union = size_t[:, None] + on_host - inter
    iou = np.divide(inter, union, out=np.zeros_like(inter), where=union > 0)

    matches = greedy_matches(iou)
    by_true = dict(matches)

    why = []
    if n_found != n_true:
        why.append(f"found {n_found}, expected {n_true}")
    fp_cols = [j for j in range(n_found) if n_true == 0 or iou[:, j].max() < MATCH_IOU]
    fps = [int(defs[j].id) for j in fp_cols]
    fp_surfaces = []
    for j in fp_cols:
        sid = _majority(surf, f == j, len(scene.surfaces))
        fp_surfaces.append(scene.surfaces[sid] if sid >= 0 else "clutter")
    if fps:
        why.append(f"{len(fps)} false positive(s) (on {', '.join(fp_surfaces)})")
    ious, errors, found_depths, kinds = score_matched(defs, iou, by_true, scene.visible_depths, why)
    return {
        "n_true": n_true,
        "n_found": n_found,
        "matches": [[i, int(defs[j].id), float(iou[i, j])] for i, j in matches],
        "iou": ious,
        "depth_error": errors,
        "found_depth": found_depths,
        "true_depth": [float(d) for d in scene.visible_depths],
        "kind_ok": kinds,
        "false_positives": fps,
        "fp_surfaces": fp_surfaces,
        "passed": not why,
        "why": "; ".join(why),
    }


def score_labelled(analysis, labels) -> dict:
    """Score an analysis of a real labelled frame: deformations on the table, on the objects.

    Parameters
    ----------
    analysis : Analysis
        Needs ``region``, ``deformations`` and, optionally, ``cloud.valid``
        and ``surface`` (per-point surface id, int32, -1 none).
    labels : (N,) array_like of int
        Per-point labels, mOSD's scheme: 0 none, 1-9 the table, 20-29 the
        first object, 30-39 the second, ...

    Returns
    -------
    dict
        JSON-ready: ``n_found``; ``on_table``, ``on_objects``, ``elsewhere``
        (deformations by the label most of their points carry); with
        ``analysis.surface``: ``table_iou`` (the IoU of the surface holding
        most label-1 points against label 1) and ``object_purity`` (per
        object, the fraction of its points on surfaces whose majority is that
        object), else ``None`` for both; ``passed`` (nothing on the table or
        the objects, and, when surfaces are given, ``table_iou >= TABLE_IOU``
        and every purity ``>= OBJECT_PURITY``) and ``why``.
    """
    labels = np.asarray(labels).astype(np.int64).ravel()
    f, defs, valid = _found_columns(analysis, len(labels))
    # 1 table, 2.. objects, 0 none
    group = np.where(
        labels >= OBJECT_LABEL, labels // 10, np.where(np.isin(labels, list(TABLE_LABELS)), 1, 0)
    )
    group = np.where(valid, group, 0)
    owners = [_majority(group, f == j, int(group.max()) + 1) for j in range(len(defs))]
    on_table = sum(o == 1 for o in owners)
    on_objects = sum(o >= 2 for o in owners)
    why = []
    if on_table:
        why.append(f"{on_table} deformation(s) on the table")
    if on_objects:
        why.append(f"{on_objects} deformation(s) on the objects")
    surface = getattr(analysis, "surface", None)
    table_iou = purity = None
    if surface is not None:
        s = np.where(valid, np.asarray(surface).astype(np.int64).ravel(), -1)
        table = valid & (labels == 1)
        sid = _majority(s, table, int(s.max(initial=-1)) + 1)
        if sid >= 0:
            mine = s == sid
            table_iou = float((mine & table).sum() / (mine | table).sum())
        else:
            table_iou = 0.0
        n_s = int(s.max(initial=-1)) + 1
        major = np.array([_majority(group, s == k, int(group.max()) + 1) for k in range(n_s)])
        purity = {}
        for obj in sorted(set(group[group >= 2].tolist())):
            pts = (group == obj) & (s >= 0)
            purity[int(obj) * 10] = float(np.mean(major[s[pts]] == obj)) if pts.any() else 0.0
        if table_iou < TABLE_IOU:
            why.append(f"table IoU {table_iou:.3f} < {TABLE_IOU}")
        low = [f"{k}: {v:.2f}" for k, v in purity.items() if v < OBJECT_PURITY]
        if low:
            why.append(f"objects sharing surfaces ({', '.join(low)})")
    return {
        "n_found": len(defs),
        "on_table": int(on_table),
        "on_objects": int(on_objects),
        "elsewhere": int(len(defs) - on_table - on_objects),
        "table_iou": table_iou,
        "object_purity": purity,
        "passed": not why,
        "why": "; ".join(why),
    }
