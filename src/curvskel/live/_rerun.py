"""``--rerun FILE.rrd``: a Rerun recording of a watched stream or a sequence (``curvskel[rerun]``).

Per frame, on the ``frame`` timeline (and ``stamp``, the input's time, where there is one):

- ``cloud/displacement``: the valid points coloured by their displacement from the reference
  (blue into the surface, red out of it; the height over the fitted plane without a reference),
  the scale the deepest deformation seen so far;
- ``cloud/curvature``: the same points coloured by curvature, yellow at the seed threshold;
- ``deformations/outlines`` and ``deformations/paths``: each deformation's outline and skeleton
  paths, labelled by track;
- ``series/depth``, ``series/area``, ``series/boundary_points``: the deepest deformation's depth,
  the total area and the boundary-point count (Fig. 5).

The file is written beside its name and moved to it when the run ends (a killed run leaves
no ``FILE.rrd``, only a ``.curvskel-part-*`` file).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from ..io._atomic import PART_PREFIX
from ._geometry import diverging, frame_geometry, sequential

__all__ = ["RerunSink", "rerun_module"]


def rerun_module():
    """``rerun`` (rerun-sdk), with an ImportError naming the extra to install."""
    try:
        import rerun
    except ImportError as exc:
        raise ImportError(
            "--rerun writes a Rerun recording, which needs rerun-sdk: pip install 'curvskel[rerun]'"
        ) from exc
    return rerun


class RerunSink:
    """Log every update of a :class:`~curvskel.Monitor` (or a sequence's frames) to the Rerun
    recording ``path`` (``curvskel watch --rerun``; needs ``curvskel[rerun]``).

    What each frame logs is in the module notes: the cloud coloured by displacement and by
    curvature, outlines and skeleton paths labelled by track, depth / area / boundary-point
    series. The recording is written beside ``path`` and moved to it at :meth:`close`; a run
    that ends otherwise leaves only a ``.curvskel-part-*.rrd`` file (:meth:`abandon` removes it).

    Parameters
    ----------
    path : str or os.PathLike
        The ``.rrd`` file to write (its folder is made when missing).

    Attributes
    ----------
    path : Path
    n_frames : int
        Frames logged so far.

    Raises
    ------
    ImportError
        rerun-sdk is not installed.
    ValueError
        ``path`` does not end in ``.rrd``.

    Examples
    --------
    In a loop of one's own (see :class:`~curvskel.live.Recorder`)::

        sink = RerunSink("press.rrd")
        for label, frame in frames:
            sink.frame(monitor.update(frame, label=label))
        sink.close()        # then: rerun press.rrd
    """

    def __init__(self, path):
        rr = rerun_module()
        self.rr, self.path = rr, Path(path)
        if self.path.suffix.lower() != ".rrd":
            raise ValueError(f"--rerun {str(path)!r}: a Rerun recording's name ends in .rrd")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=PART_PREFIX, suffix=".rrd")
        os.close(fd)
        self.tmp = Path(tmp)
        self.rec = rr.RecordingStream("curvskel", make_default=False)
        self.rec.save(str(self.tmp))
        self.deepest = 0.0
        self.n_frames = 0

    def frame(self, update, monitor=None) -> None:
        """Log a :class:`~curvskel.live.MonitorUpdate` (nothing while the reference is gathered).

        ``monitor`` is taken for the same call as :meth:`Recorder.frame
        <curvskel.live.Recorder.frame>` and not used.
        """
        if update.analysis is not None:
            self.log(update.index, update.analysis, update.summary)

    def log(self, index: int, a, s) -> None:
        """Log frame ``index``: its analysis ``a`` (:class:`~curvskel.Analysis`) and tracked
        summary ``s`` (:class:`~curvskel.sequence.FrameSummary`), as a sequence's run does."""
        rr, rec = self.rr, self.rec
        rec.set_time("frame", sequence=int(index))
        if s.stamp is not None:
            rec.set_time("stamp", timestamp=float(s.stamp))
        ok = a.cloud.valid & np.isfinite(a.cloud.points).all(axis=1)
        pts = a.cloud.points[ok]
        u = a.displacement if a.displacement is not None else a.height
        self.deepest = max(self.deepest, s.max_depth)
        noise = float(a.parameters.get("noise") or 0.0)
        limit = max(self.deepest, 3.0 * noise, 1e-9)
        rec.log("cloud/displacement", rr.Points3D(pts, colors=diverging(u[ok], limit)))
        top = float(a.thresholds.seed or np.nanmax(a.curvature.curvature[ok], initial=1e-12))
        rec.log(
            "cloud/curvature", rr.Points3D(pts, colors=sequential(a.curvature.curvature[ok], top))
        )
        geometry = frame_geometry(a, s)
        rings = [r for g in geometry for r in g.rings]
        ring_labels = [f"track {g.track}" for g in geometry for _ in g.rings]
        rec.log(
            "deformations/outlines",
            rr.LineStrips3D([np.vstack([r, r[:1]]) for r in rings], labels=ring_labels or None),
        )
        paths = [p for g in geometry for p in g.paths]
        rec.log(
            "deformations/paths",
            rr.LineStrips3D(
                paths, labels=[f"track {g.track}" for g in geometry for _ in g.paths] or None
            ),
        )
        rec.log("series/depth", rr.Scalars(float(s.max_depth)))
        rec.log("series/area", rr.Scalars(float(s.total_area)))
        rec.log("series/boundary_points", rr.Scalars(float(s.n_boundary)))
        self.n_frames += 1

    def close(self, seq=None) -> None:
        """Finish the recording and move it to ``path`` (``seq`` is not used)."""
        self.rec.flush()
        self.rec.disconnect()
        os.replace(self.tmp, self.path)

    def abandon(self) -> None:
        """Stop and remove the part-written recording."""
        self.rec.disconnect()
        self.tmp.unlink(missing_ok=True)

    def wrote(self) -> str:
        """What was written, in one line (as ``curvskel watch`` prints it at the end)."""
        return f"wrote {self.path} ({self.n_frames} frames; open it with: rerun {self.path})"
