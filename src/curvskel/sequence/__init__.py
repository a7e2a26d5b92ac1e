"""Sequences of frames, many input files, and scores against ground truth.

- :func:`analyze_sequence` (:mod:`._analyze`): every frame analysed with the
  same parameters, deformations tracked over time, contact onset and release
  (Sect. 4.2, Figs. 4-6 of Mateo, Gil & Torres); :func:`radius_sweep`.
- :mod:`curvskel.sequence.batch`: :func:`~curvskel.sequence.batch.analyze_files`,
  many clouds or sequences into one folder, resumable, on Dask if asked.
- :mod:`curvskel.sequence.evaluate`: result folders scored against the
  simulator's ground truth.
- :func:`run_sequence` (:mod:`._run`): frames analysed into a result folder as
  ``curvskel sequence`` does (whole or not at all, resumable);
  :func:`parse_reference` reads the ``reference=`` a user gives; :class:`dask_client`
  is the Dask client a parallel run uses (given, a scheduler's or a local cluster).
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
from ._distributed import dask_client
from ._reference import parse_reference
from ._run import run_sequence

__all__ = [
    "FrameSummary",
    "SkippedFrame",
    "SequenceAnalysis",
    "analyze_sequence",
    "list_frames",
    "radius_sweep",
    "SweepPoint",
    "run_sequence",
    "parse_reference",
    "dask_client",
]
