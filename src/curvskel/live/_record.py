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

__all__ = [
    "Recorder",
    "JOURNAL_FILE",
    "CHECKPOINT_S",
    "DEFORMATION_POINTS",
    "write_deformation_points",
]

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
    arrays = _lean(
        {k: v[keep] for k, v in arrays.items()}, float(analysis.parameters["neighborhood"]["reach"])
    )
    extra: dict = {} if analysis.cloud.shape is None else {"shape": np.array(analysis.cloud.shape)}
    np.savez_compressed(
        folder / DEFORMATION_POINTS,
        index=keep.astype(np.int64),
        n_points=analysis.cloud.n_points,
        **arrays,
        **extra,
    )


class Recorder:
    """Record a watched stream into the folder ``out``, lean enough for hours at camera rate.

    What ``curvskel watch --out`` writes (see the module notes): per frame a line of
    ``frames.jsonl``, a frame with a deformation's result folder ``frames/NNNN/``, and every
    ``checkpoint_s`` seconds and at :meth:`close` the ``sequence.json`` and ``sequence.csv``
    of the frames so far. The folder is locked from here to :meth:`close` (or :meth:`abandon`).

    Parameters
    ----------
    out : str or os.PathLike
        A new or empty folder (made when missing).
    full : bool, optional
        Every frame's result folder with every point (``points.npz``), not only the
        deformations' points of the frames with one.
    checkpoint_s : float, optional
        Seconds between two rewrites of ``sequence.json`` and ``sequence.csv``.
    clock : callable, optional
        The clock the checkpoints are timed by (seconds; :func:`time.monotonic`).

    Attributes
    ----------
    out : Path
    n_frames : int
        Frame summaries written to the journal so far.
    n_written : int
        Frame result folders written so far.
    bytes_written : int
        Their size, in bytes.

    Raises
    ------
    ValueError
        ``out`` already holds a recording.
    OutputError
        ``out`` is being written by another run, or cannot be written.

    See Also
    --------
    Monitor : what makes the updates a recorder writes.

    Examples
    --------
    A loop of one's own, as ``curvskel watch incoming/ --out run/`` runs it::

        from curvskel.live import Monitor, Recorder, folder_frames

        monitor, recorder = Monitor(reference="first:5", window="auto"), Recorder("run/")
        try:
            for label, frame in folder_frames("incoming/", idle_exit=10):
                recorder.frame(monitor.update(frame, label=label), monitor)
        finally:
            recorder.close(monitor.summary())
    """

    def __init__(
        self, out, *, full: bool = False, checkpoint_s: float = CHECKPOINT_S, clock=time.monotonic
    ):
        self.out, self.full, self.checkpoint_s, self.clock = Path(out), full, checkpoint_s, clock
        earlier = [n for n in RESULT_NAMES + (JOURNAL_FILE,) if (self.out / n).exists()]
        if earlier:
            raise ValueError(
                f"--out {str(self.out)!r} already holds a recording ({earlier[0]}); give a new or "
                "empty folder (a watch appends to nothing it did not start)"
            )
        self._lock = held(self.out)
        self._journal = open(self.out / JOURNAL_FILE, "a", encoding="utf-8")
        self._frames = self.out / "frames"
        self._last = clock()
        self.n_frames = self.n_written = 0
        self.bytes_written = 0

    def frame(self, update, monitor=None) -> None:
        """Record one :class:`~curvskel.live.MonitorUpdate` (its backlog of reference frames too).

        Parameters
        ----------
        update : MonitorUpdate
        monitor : Monitor, optional
            The monitor the update came from: when a checkpoint is due (:meth:`due`),
            ``sequence.json`` and ``sequence.csv`` are rewritten from its summary.
            Without it, they are written at :meth:`close` only.
        """
        self._write(update)
        if monitor is not None and self.due():
            self.checkpoint(monitor.summary())

    def _write(self, update) -> None:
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
        """Whether ``checkpoint_s`` seconds have passed since the last checkpoint."""
        return self.clock() - self._last >= self.checkpoint_s

    def checkpoint(self, sequence) -> None:
        """Write ``sequence.json`` and ``sequence.csv`` of ``sequence``, each whole.

        Parameters
        ----------
        sequence : SequenceAnalysis
            The frames so far: :meth:`Monitor.summary() <curvskel.Monitor.summary>`.
        """
        with output_errors(self.out):
            os.fsync(self._journal.fileno())
            write_sequence_results(sequence, self.out)
        self._last = self.clock()

    def abandon(self) -> None:
        """Stop without a checkpoint (the run did not start): the journal is closed, the folder unlocked."""
        self._journal.close()
        self._lock.release()

    def close(self, sequence) -> None:
        """The last checkpoint (of ``sequence``, the monitor's summary), then the folder unlocked."""
        try:
            self.checkpoint(sequence)
        finally:
            self._journal.close()
            self._lock.release()

    def wrote(self) -> str:
        """What the recording holds, in one line (as ``curvskel watch`` prints it at the end)."""
        per = (
            f", {self.bytes_written / max(self.n_written, 1) / 1e6:.2f} MB each"
            if self.n_written
            else ""
        )
        return f"wrote {self.out}: {self.n_frames} frame summaries, {self.n_written} frame result folder(s){per}"
