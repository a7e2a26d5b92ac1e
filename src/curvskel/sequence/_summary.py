"""What one frame of a sequence showed (per-frame summaries: no per-point data)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FrameSummary", "SkippedFrame"]


@dataclass(frozen=True)
class FrameSummary:
    """What one frame shows, in the cloud's units.

    Attributes
    ----------
    index : int
        Position in the sequence.
    label : str
        Where the frame came from (a file name, ``"frame N"``, or ``"TOPIC#M"``
        for the M-th message of a bag topic).
    n_deformations : int
    n_boundary : int
        Boundary points of all deformations (the quantity of Fig. 5).
    deformations : list of dict
        Per deformation: ``track`` (stable id across frames), ``id`` (within
        the frame), ``kind``, ``depth``, ``area``, ``volume``, ``n_points``,
        ``n_boundary``, ``centroid``, ``critical_xyz``, ``mean_path_length``,
        ``length_cv``, ``homogeneous``.
    displacement : dict or None
        With a reference frame: ``min``, ``max`` and ``rms`` signed
        displacement of the frame's points from the reference surface.
    stamp : float or None
        The frame's time in seconds: its message's header stamp for a frame
        from a bag (``PointCloud.acquisition["stamp"]``), else None.
    reach : float or None
        The frame's neighbourhood reach (sets the tracking gate); kept so a
        resumed run can replay the tracking without the frame.
    """

    index: int
    label: str
    n_deformations: int
    n_boundary: int
    deformations: list[dict]
    displacement: dict | None = None
    stamp: float | None = None
    reach: float | None = None

    def to_record(self) -> dict:
        """The frame as plain JSON-able data, untracked (``track`` None); :meth:`from_record` inverts it."""
        return {
            "index": self.index,
            "label": self.label,
            "n_deformations": self.n_deformations,
            "n_boundary": self.n_boundary,
            "deformations": [dict(d, track=None) for d in self.deformations],
            "displacement": self.displacement,
            "stamp": self.stamp,
            "reach": self.reach,
        }

    @classmethod
    def from_record(cls, record: dict) -> FrameSummary:
        return cls(
            record["index"],
            record["label"],
            record["n_deformations"],
            record["n_boundary"],
            [dict(d, track=None) for d in record["deformations"]],
            record.get("displacement"),
            record.get("stamp"),
            record.get("reach"),
        )

    @property
    def max_depth(self) -> float:
        """Largest |depth| of the frame's deformations (0 when none)."""
        return max((abs(d["depth"]) for d in self.deformations), default=0.0)

    @property
    def total_area(self) -> float:
        return float(sum(d["area"] for d in self.deformations))


@dataclass(frozen=True)
class SkippedFrame:
    """A frame that could not be read (``skip_unreadable``): where it was and why.

    Attributes
    ----------
    index : int
    label : str
    error : str
        The reader's one-line message.
    """

    index: int
    label: str
    error: str

    def to_record(self) -> dict:
        return {"index": self.index, "label": self.label, "error": self.error}
