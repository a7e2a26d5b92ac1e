"""Deformations followed over the frames of a sequence: stable track ids and the contact events.

Tracking matches the deformations of consecutive frames by centroid
(Hungarian assignment, :func:`scipy.optimize.linear_sum_assignment`) within
a gate; the contact onset is the frame where the boundary points appear and
stay (Sect. 4.2, Fig. 5 of Mateo, Gil & Torres).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = [
    "ONSET_PERSISTENCE",
    "RELEASE_PERSISTENCE",
    "TRACK_GATE_RADII",
    "ONSET_GROWTH_SIGMAS",
    "ONSET_BASELINE_FRAMES",
    "ContactEvent",
    "ContactEvents",
    "onset_boundary_growth",
]

#: A contact starts at the first frame of a run of at least this many frames
#: with a deformation (one noisy frame is not a contact).
ONSET_PERSISTENCE = 2
#: A contact ends (causally, as it happens) at the first of this many frames in a row without
#: a deformation after an onset.
RELEASE_PERSISTENCE = 2


#: The boundary-growth onset (the paper mode's): the first frame whose boundary points, and the
#: next frame's, exceed the median of all earlier frames by this many of their robust deviations ...
ONSET_GROWTH_SIGMAS = 5.0
#: ... given at least this many earlier frames to measure that level on.
ONSET_BASELINE_FRAMES = 3

#: Deformations in consecutive frames are the same one when their centroids are
#: closer than this many neighbourhood radii (or than their semi-major axis).
TRACK_GATE_RADII = 3.0


def _summaries(result) -> list[dict]:
    pts = result.cloud.points
    out = []
    for d in result.deformations:
        s = d.description
        out.append(
            {
                "id": d.id,
                "track": None,
                "kind": s.kind,
                "depth": s.depth,
                "area": s.area,
                "volume": s.volume,
                "n_points": int(d.region.indices.size),
                "n_boundary": int(d.region.boundary_indices.size),
                "centroid": s.centroid.tolist(),
                "critical_xyz": pts[d.region.critical].tolist(),
                "semi_major": float(s.axes[0]),
                "mean_path_length": float(s.path_lengths.mean()) if s.path_lengths.size else 0.0,
                "length_cv": s.length_cv,
                "homogeneous": s.homogeneous,
            }
            | ({} if d.contact is None else {"contact": d.contact.summary()})
        )
    return out


class _Tracker:
    """Stable ids: Hungarian matching of centroids between consecutive frames, gated by distance."""

    def __init__(self, gate: float):
        self.gate = gate
        self.previous: list[dict] = []
        self.next_id = 0
        self.tracks: dict[int, list[int]] = {}

    def assign(self, frame: int, current: list[dict]) -> None:
        if current and self.previous:
            a = np.array([d["centroid"] for d in self.previous])
            b = np.array([d["centroid"] for d in current])
            cost = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
            gate = np.maximum(self.gate, np.array([d["semi_major"] for d in self.previous]))[
                :, None
            ]
            big = 1e6 * (cost.max() + 1.0)
            rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, big))
            for r, c in zip(rows, cols, strict=True):
                if cost[r, c] <= gate[r, 0]:
                    current[c]["track"] = self.previous[r]["track"]
        for d in current:
            if d["track"] is None:
                d["track"] = self.next_id
                self.next_id += 1
            self.tracks.setdefault(d["track"], []).append(frame)
        self.previous = current


def onset_boundary_growth(n_boundary, *, n_sigmas: float = ONSET_GROWTH_SIGMAS) -> int | None:
    """The position where the boundary-point count grows out of its earlier level (the paper's Fig. 5).

    Parameters
    ----------
    n_boundary : (F,) array_like of int
        Boundary points per frame, in time order.
    n_sigmas : float, optional
        A frame has grown when its count exceeds the median of the earlier
        frames by this many of their robust standard deviations (1.4826 MAD,
        at least one point).

    Returns
    -------
    int or None
        Position of the first frame (after ``ONSET_BASELINE_FRAMES``) that
        has grown, and whose next frame (if any) has too; None if none has.

    Notes
    -----
    Sect. 4.2: "Fig. 5 shows the evolution of the boundary points and how
    they grow quickly in the first iterations. This fact indicates that the
    contact between robot hand and elastic surface is occurring in that
    moment." The paper gives no rule for "quickly"; the reading taken: before
    the contact the count is that of the noise (the curvature regions of a
    flat sheet, from Otsu's threshold), a level with its own spread; the
    contact starts at the first frame that leaves that level, measured on
    all the frames before it, and stays out of it the next frame (a one-frame
    burst is not a contact).

    Examples
    --------
    >>> onset_boundary_growth([3, 2, 3, 3, 40, 80, 110, 112, 111, 110])
    4
    """
    from .._kernels.stats import MAD_TO_SIGMA

    n = np.asarray(n_boundary, dtype=np.float64).reshape(-1)
    for t in range(ONSET_BASELINE_FRAMES, n.size):
        before = n[:t]
        level = float(np.median(before))
        sigma = max(MAD_TO_SIGMA * float(np.median(np.abs(before - level))), 1.0)
        top = level + n_sigmas * sigma
        if n[t] > top and (t + 1 >= n.size or n[t + 1] > top):
            return t
    return None


@dataclass(frozen=True)
class ContactEvent:
    """A contact event, decided as the frames came.

    Attributes
    ----------
    kind : {"onset", "release"}
    frame : int
        The frame it refers to: the first of the run of frames that decided it.
    decided_at : int
        The frame at which it was decided (``frame + ONSET_PERSISTENCE - 1`` for an onset,
        ``frame + RELEASE_PERSISTENCE - 1`` for a release).
    """

    kind: str
    frame: int
    decided_at: int

    def to_dict(self) -> dict:
        return {"kind": self.kind, "frame": self.frame, "decided_at": self.decided_at}


class ContactEvents:
    """Causal contact events: each frame told once, in order, whether it shows a deformation.

    Out of contact, ``ONSET_PERSISTENCE`` frames in a row with a deformation are an onset (at
    the first of them); in contact, ``RELEASE_PERSISTENCE`` frames in a row without one are a
    release (at the first of them). Any number of contacts follow one another. Keeps two
    counters, not the frames.
    """

    def __init__(self):
        self.in_contact = False
        self._start: int | None = None
        self._run = 0

    def push(self, index: int, present: bool) -> list[ContactEvent]:
        """The events frame ``index`` decides (none or one)."""
        if bool(present) != self.in_contact:  # the state this frame argues for
            if self._run == 0:
                self._start = index
            self._run += 1
        else:
            self._run = 0
        if self._run < (RELEASE_PERSISTENCE if self.in_contact else ONSET_PERSISTENCE):
            return []
        assert self._start is not None  # set when this run of frames began
        event = ContactEvent("release" if self.in_contact else "onset", self._start, index)
        self.in_contact, self._run = not self.in_contact, 0
        return [event]


def _events(frames: list):
    present = [f.n_deformations > 0 for f in frames]
    causal = ContactEvents()
    onset = next(
        (
            e[0].frame
            for f, p in zip(frames, present, strict=True)
            if (e := causal.push(f.index, p))
        ),
        None,
    )
    if onset is None and present and present[-1] and ONSET_PERSISTENCE > 1:
        # a contact that starts in the last frames: accept the shorter run at the end
        i = len(present) - 1
        while i > 0 and present[i - 1]:
            i -= 1
        onset = frames[i].index
    depths = [f.max_depth for f in frames]
    peak = frames[int(np.argmax(depths))].index if any(d > 0 for d in depths) else None
    release = None
    if peak is not None:
        after = [f for f in frames if f.index > peak]
        release = next((f.index for f in after if f.n_deformations == 0), None)
    return onset, peak, release


def sequence_events(frames: list, method: str = "default"):
    """(onset, peak, release) of a sequence's frame summaries, by the offline rules: the onset
    the first run of ``ONSET_PERSISTENCE`` frames with a deformation (a shorter run at the end
    accepted), or with ``method="paper"`` where the boundary points grow quickly (Fig. 5,
    :func:`onset_boundary_growth`); the peak the deepest frame; the release the first frame
    after the peak without a deformation."""
    onset, peak, release = _events(frames)
    if (
        method == "paper" and frames
    ):  # Fig. 5: contact starts where the boundary points grow quickly
        at = onset_boundary_growth([f.n_boundary for f in frames])
        onset = None if at is None else frames[at].index
    return onset, peak, release
