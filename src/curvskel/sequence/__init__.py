"""Sequences of frames, many input files, and scores against ground truth.

- :func:`analyze_sequence` (:mod:`._analyze`): every frame analysed with the
  same parameters, deformations tracked over time, contact onset and release
  (Sect. 4.2, Figs. 4-6 of Mateo, Gil & Torres); :func:`radius_sweep`.
- :mod:`curvskel.sequence.batch`: :func:`~curvskel.sequence.batch.analyze_files`,
  many clouds or sequences into one folder, resumable, on Dask if asked.
- :mod:`curvskel.sequence.evaluate`: result folders scored against the
  simulator's ground truth.
"""

from ._analyze import (
    FrameSummary,
    SequenceAnalysis,
    SkippedFrame,
    SweepPoint,
    analyze_sequence,
    list_frames,
    radius_sweep,
)

__all__ = [
    "FrameSummary",
    "SkippedFrame",
    "SequenceAnalysis",
    "analyze_sequence",
    "list_frames",
    "radius_sweep",
    "SweepPoint",
]
