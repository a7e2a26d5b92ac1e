"""Score curvskel's results against the ground truth of simulated scenes.

A *result* is what ``curvskel sequence --out DIR`` (``DIR/sequence.json`` and
``DIR/frames/NNNN/``) or ``curvskel analyze --out DIR`` wrote; a *truth* is
what :func:`curvskel.simulate.write_sequence` wrote (``truth.json`` and
``frame_NNNN_truth.npz``). Per-point arrays of both are aligned with the
frame's points, so footprints are compared point by point.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CurvskelError

__all__ = ["FrameScore", "Evaluation", "evaluate", "score_frame", "MIN_OVERLAP_POINTS"]

#: A detection matches a true deformation when their footprints share at least
#: this many points.
MIN_OVERLAP_POINTS = 1


@dataclass(frozen=True)
class FrameScore:
    """Scores of one frame.

    Attributes
    ----------
    index : int
    n_true, n_detected : int
    true_positives : int
        True deformations matched by at least one detection.
    matched_detections : int
        Detections that overlap a true deformation.
    iou : list of float
        Per true deformation: IoU of its footprint with the best detection (0 if missed).
    center_error : list of float
        Per matched true deformation: distance from the detection's critical
        point to the true contact centre, in the cloud's units.
    depth_error, area_error, volume_error : list of float
        Per matched true deformation: relative errors of |depth|, area, |volume|.
    """

    index: int
    n_true: int
    n_detected: int
    true_positives: int
    matched_detections: int
    iou: list[float] = field(default_factory=list)
    center_error: list[float] = field(default_factory=list)
    depth_error: list[float] = field(default_factory=list)
    area_error: list[float] = field(default_factory=list)
    volume_error: list[float] = field(default_factory=list)


@dataclass(frozen=True)
class Evaluation:
    """Per-frame scores and their aggregate.

    Attributes
    ----------
    frames : list of FrameScore
    summary : dict
        ``mean_iou`` (over true deformations, a missed one counting 0),
        ``mean_iou_detected`` (over those found), ``recall`` (true deformations
        found / present), ``precision`` (detections matching a true one / all
        detections), ``mean_center_error``, ``mean_depth_error``,
        ``mean_area_error``, ``mean_volume_error``, ``onset_error`` (frames,
        detected minus true, None when either is undefined), counts;
        ``n_true_unobservable`` counts true deformations whose footprint held
        no point (pressed less than the noise), which are not scored.
    """

    frames: list[FrameScore]
    summary: dict

    def to_dict(self) -> dict:
        from dataclasses import asdict

        return {"summary": self.summary, "frames": [asdict(f) for f in self.frames]}


def _rel(a, b):
    return abs(abs(a) - abs(b)) / abs(b) if b else float("nan")


def score_frame(
    index: int, region, detections: list[dict], labels, truths: list[dict]
) -> FrameScore:
    """Score one frame.

    Parameters
    ----------
    index : int
    region : (N,) array_like of int
        Detected deformation id per point (-1 = none), as in ``points.npz``.
    detections : list of dict
        The ``deformations`` of ``analysis.json`` (``id``, ``critical_point``,
        ``depth``, ``area``, ``volume`` as ``{value, unit}`` or plain numbers).
    labels : (N,) array_like of int
        True deformation id per point (-1 = none; -2 = a pixel that sees the pressing tool,
        ``simulate_sequence(show_indenter=True)``: the IoU is taken over the sheet's points,
        so a detection's points on the tool do not count against it).
    truths : list of dict
        True deformations: ``id``, ``center`` (3,), ``depth``, ``area``, ``volume``.
    """
    region = np.asarray(region)
    labels = np.asarray(labels)
    if region.shape != labels.shape:
        raise CurvskelError(
            f"frame {index}: the result has {region.size} points but the truth {labels.size}; "
            "were they made from the same frames?"
        )

    def val(x):
        return float(x["value"]) if isinstance(x, dict) else float(x)

    sheet = labels != -2
    matched_det = set()
    tp = 0
    ious, centre, depth, area, volume = [], [], [], [], []
    for t in truths:
        tmask = labels == t["id"]
        best_iou, best = 0.0, None
        for d in detections:
            dmask = (region == d["id"]) & sheet
            inter = int(np.count_nonzero(tmask & dmask))
            if inter >= MIN_OVERLAP_POINTS:
                matched_det.add(d["id"])
                iou = inter / int(np.count_nonzero(tmask | dmask))
                if iou > best_iou:
                    best_iou, best = iou, d
        ious.append(best_iou)
        if best is not None:
            tp += 1
            crit = np.asarray(best["critical_point"]["xyz"], dtype=float)
            centre.append(float(np.linalg.norm(crit - np.asarray(t["center"], dtype=float))))
            depth.append(_rel(val(best["depth"]), float(t["depth"])))
            area.append(_rel(val(best["area"]), float(t["area"])))
            volume.append(_rel(val(best["volume"]), float(t["volume"])))
    return FrameScore(
        index, len(truths), len(detections), tp, len(matched_det), ious, centre, depth, area, volume
    )


def _load_truth(truth_dir: Path):
    doc_path = truth_dir / "truth.json"
    if not doc_path.is_file():
        raise CurvskelError(
            f"{str(truth_dir)!r} has no truth.json; give the folder written by `curvskel simulate`"
        )
    doc = json.loads(doc_path.read_text())
    return doc


def _truth_arrays(truth_dir: Path, index: int, name: str | None):
    candidates = [truth_dir / f"frame_{index:04d}_truth.npz"]
    if name:
        stem = Path(name).stem
        candidates.insert(0, truth_dir / f"{stem}_truth.npz")
    for c in candidates:
        if c.is_file():
            return np.load(c)
    raise CurvskelError(
        f"no ground truth for frame {index} in {str(truth_dir)!r} (looked for {candidates[-1].name})"
    )


def _at_kept_pixels(labels, truth: dict, step: int, index: int):
    """The truth labels of a camera frame at the pixels a ``decimate(step)`` result kept."""
    camera = (truth.get("parameters") or {}).get("camera") or {}
    h, w = camera.get("height"), camera.get("width")
    if not h or not w or labels.size != h * w:
        raise CurvskelError(
            f"frame {index}: the result was decimated (1 pixel in {step} x {step}) but the truth is not a "
            "camera pixel grid; analyse the frames without --decimate to score them"
        )
    return np.ascontiguousarray(labels.reshape(h, w)[::step, ::step]).ravel()


def _mean(values):
    v = [x for x in values if np.isfinite(x)]
    return float(np.mean(v)) if v else None


def evaluate(result_dir, truth_dir) -> Evaluation:
    """Score a sequence (or single-frame) result against a simulated truth.

    Parameters
    ----------
    result_dir : str or os.PathLike
        Output of ``curvskel sequence --out`` or ``curvskel analyze --out``
        (decimated camera frames are scored at the pixels they kept).
    truth_dir : str or os.PathLike
        Output of :func:`curvskel.simulate.write_sequence`.

    Returns
    -------
    Evaluation

    Raises
    ------
    CurvskelError
        If a folder lacks its files or the two do not describe the same frames.
    """
    result_dir, truth_dir = Path(result_dir), Path(truth_dir)
    truth = _load_truth(truth_dir)
    true_frames = truth.get("frames", [])
    seq_path = result_dir / "sequence.json"
    if seq_path.is_file():
        seq = json.loads(seq_path.read_text())
        frame_dirs = [
            (f["index"], f.get("label"), result_dir / "frames" / f"{f['index']:04d}")
            for f in seq["frames"]
        ]
        detected_onset = seq["events"]["onset_frame"]
    elif (result_dir / "analysis.json").is_file():
        frame_dirs = [(0, None, result_dir)]
        detected_onset = None
    else:
        raise CurvskelError(f"{str(result_dir)!r} holds neither sequence.json nor analysis.json")
    scores = []
    unobservable = 0
    for index, label, folder in frame_dirs:
        if not (folder / "points.npz").is_file():
            raise CurvskelError(
                f"frame {index}: {str(folder / 'points.npz')!r} is missing (was --no-frames used?)"
            )
        if index >= len(true_frames):
            raise CurvskelError(
                f"frame {index} of the result has no entry in {str(truth_dir / 'truth.json')!r}"
            )
        analysis = json.loads((folder / "analysis.json").read_text())
        region = np.load(folder / "points.npz")["region"]
        arrays = _truth_arrays(truth_dir, index, label)
        labels = arrays["labels"]
        step = int((analysis.get("input") or {}).get("decimation", 1))
        if step > 1:
            labels = _at_kept_pixels(labels, truth, step, index)
        # a true deformation whose footprint holds no point (pressed less than the noise)
        # cannot be seen in this frame: it is counted apart, not as missed
        truths = true_frames[index].get("deformations", [])
        visible = [t for t in truths if np.any(labels == t["id"])]
        unobservable += len(truths) - len(visible)
        scores.append(score_frame(index, region, analysis["deformations"], labels, visible))
    n_true = sum(s.n_true for s in scores)
    n_det = sum(s.n_detected for s in scores)
    true_onset = truth.get("onset_frame")
    summary = {
        "n_frames": len(scores),
        "n_true": n_true,
        "n_detected": n_det,
        "n_true_unobservable": unobservable,
        "mean_iou": _mean([i for s in scores for i in s.iou]),
        "mean_iou_detected": _mean([i for s in scores for i in s.iou if i > 0]),
        "recall": sum(s.true_positives for s in scores) / n_true if n_true else None,
        "precision": sum(s.matched_detections for s in scores) / n_det if n_det else None,
        "mean_center_error": _mean([e for s in scores for e in s.center_error]),
        "mean_depth_error": _mean([e for s in scores for e in s.depth_error]),
        "mean_area_error": _mean([e for s in scores for e in s.area_error]),
        "mean_volume_error": _mean([e for s in scores for e in s.volume_error]),
        "true_onset": true_onset,
        "detected_onset": detected_onset,
        "onset_error": (detected_onset - true_onset)
        if detected_onset is not None and true_onset is not None
        else None,
    }
    return Evaluation(scores, summary)
