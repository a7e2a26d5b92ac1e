"""``curvskel watch --out``: a recording lean enough for hours at camera rate, kept through a kill.

The folder is locked for the run. Per frame: a line in ``frames.jsonl`` (its summary), and,
only for a frame with a deformation, its result folder ``frames/NNNN/``: ``analysis.json``
and ``deformation_points.npz``, the per-point arrays at the deformations' points only (with
``full``, for every frame, ``points.npz`` with every point, float32 where exact), written
beside under a ``.curvskel-part-*`` name and renamed (a folder appears whole or not at all).
Every ``checkpoint_s`` seconds and at the end, ``sequence.json``
and ``sequence.csv`` (each written whole) with every frame so far: a kill loses at most the
summaries of the last ``checkpoint_s`` seconds from them (the journal has them), never a file
in part.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..io._atomic import PART_PREFIX, RESULT_NAMES
from ..io.output import (
    _clean,
    _json_default,
    _lean,
    analysis_json,
    held,
    output_errors,
    point_fields,
    write_result_files,
    write_sequence_results,
)

__all__ = ["Recorder", "JOURNAL_FILE", "CHECKPOINT_S", "DEFORMATION_POINTS", "write_deformation_points"]

JOURNAL_FILE = "frames.jsonl"
#: Seconds between two checkpoints of sequence.json / sequence.csv.
CHECKPOINT_S = 5.0


#: The lean frame folder's per-point file: the rows of the points in a deformation only.
DEFORMATION_POINTS = "deformation_points.npz"


def write_deformation_points(analysis, folder) -> None:
    """``analysis.json`` and ``deformation_points.npz`` into ``folder``: every per-point array of
    ``points.npz`` (float32 where exact, as there), but only at the points of a deformation
    (``region >= 0``) and their boundary, with ``index``, their rows in the full frame (the pixel
    of an organized one), and the frame's ``shape``."""
    folder = Path(folder)
    (folder / "analysis.json").write_text(analysis_json(analysis), encoding="utf-8")
    keep = np.flatnonzero((analysis.region >= 0) | analysis.boundary)
    arrays = {"points": analysis.cloud.points, **point_fields(analysis)}
    arrays = _lean({k: v[keep] for k, v in arrays.items()}, float(analysis.parameters["neighborhood"]["reach"]))
    extra: dict = {} if analysis.cloud.shape is None else {"shape": np.array(analysis.cloud.shape)}
    np.savez_compressed(folder / DEFORMATION_POINTS, index=keep.astype(np.int64), n_points=analysis.cloud.n_points,
                        **arrays, **extra)


class Recorder:
    """Write a watched stream into ``out`` (see the module notes)."""

    def __init__(self, out, *, full: bool = False, checkpoint_s: float = CHECKPOINT_S, clock=time.monotonic):
        self.out, self.full, self.checkpoint_s, self.clock = Path(out), full, checkpoint_s, clock
        earlier = [n for n in RESULT_NAMES + (JOURNAL_FILE,) if (self.out / n).exists()]
        if earlier:
            raise ValueError(f"--out {str(self.out)!r} already holds a recording ({earlier[0]}); give a new or "
                             "empty folder (a watch appends to nothing it did not start)")
        self._lock = held(self.out)
        self._journal = open(self.out / JOURNAL_FILE, "a", encoding="utf-8")
        self._frames = self.out / "frames"
        self._last = clock()
        self.n_frames = self.n_written = 0
        self.bytes_written = 0

    def frame(self, update) -> None:
        """Record one :class:`~curvskel.live.MonitorUpdate` (its backlog of reference frames too)."""
        with output_errors(self.out):
            for s in update.backlog:
                self._line(s)
            if update.summary is None:
                return
            self._line(update.summary)
            if self.full or update.summary.n_deformations:
                self._frames.mkdir(exist_ok=True)
                part = Path(tempfile.mkdtemp(prefix=PART_PREFIX, dir=self._frames))
                try:  # written beside, then renamed: the folder appears whole or not at all
                    if self.full:
                        write_result_files(update.analysis, part, ply=False, lean=True)
                    else:
                        write_deformation_points(update.analysis, part)
                    self.bytes_written += sum(p.stat().st_size for p in part.iterdir())
                    os.replace(part, self._frames / f"{update.index:04d}")
                except BaseException:
                    shutil.rmtree(part, ignore_errors=True)
                    raise
                self.n_written += 1

    def _line(self, summary) -> None:
        self._journal.write(json.dumps(_clean(summary.to_record()), default=_json_default) + "\n")
        self._journal.flush()
        self.n_frames += 1

    def due(self) -> bool:
        return self.clock() - self._last >= self.checkpoint_s

    def checkpoint(self, sequence) -> None:
        """``sequence.json`` and ``sequence.csv`` of ``sequence`` (the monitor's summary), each whole."""
        with output_errors(self.out):
            os.fsync(self._journal.fileno())
            write_sequence_results(sequence, self.out)
        self._last = self.clock()

    def abandon(self) -> None:
        """Stop without a checkpoint (the run did not start)."""
        self._journal.close()
        self._lock.release()

    def close(self, sequence) -> None:
        try:
            self.checkpoint(sequence)
        finally:
            self._journal.close()
            self._lock.release()
