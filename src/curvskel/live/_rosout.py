"""``--ros-out DIR``: a ROS 2 bag of results beside the input bag (written with rosbags, ``curvskel[ros]``).

Per analysed frame, stamped with the input's header stamp (the bag's record time too; the
wall clock for a frame without one):

- ``/curvskel/markers`` (``visualization_msgs/msg/MarkerArray``): a DELETEALL, then per
  deformation its outline (``LINE_STRIP``, namespace ``outline``) and its skeleton paths
  (``LINE_LIST``, namespace ``paths``), marker id its track id, in the input's ``frame_id``;
- ``/curvskel/frame`` (``std_msgs/msg/String``): the frame's summary as JSON (what
  ``sequence.json`` keeps of a frame).

``ros2 bag play`` of both bags shows the results in RViz or Foxglove over the input. The bag is
written into a hidden folder beside DIR and renamed to it when the run ends.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from ..io._atomic import PART_PREFIX
from ..io.output import _clean, _json_default
from ._geometry import frame_geometry

__all__ = ["RosBagSink", "MARKER_TOPIC", "FRAME_TOPIC"]

MARKER_TOPIC = "/curvskel/markers"
FRAME_TOPIC = "/curvskel/frame"
_LINE_STRIP, _LINE_LIST, _DELETEALL = 4, 5, 3


def _rosbags():
    try:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise ImportError(
            "--ros-out writes a ROS 2 bag, which needs rosbags: pip install 'curvskel[ros]'"
        ) from exc
    return Writer, get_typestore(Stores.ROS2_HUMBLE)


class RosBagSink:
    """Write every analysed update of a :class:`~curvskel.Monitor` into a ROS 2 bag of
    results (``curvskel watch --ros-out``; needs ``curvskel[ros]``).

    Per analysed frame, at the input's header stamp, a ``MarkerArray`` of the deformations'
    outlines and skeleton paths on ``/curvskel/markers`` and the frame's summary as JSON on
    ``/curvskel/frame`` (see the module notes). The bag is written into a hidden folder
    beside ``path`` and renamed to it at :meth:`close`.

    Parameters
    ----------
    path : str or os.PathLike
        The bag folder to write; it must not exist.

    Attributes
    ----------
    path : Path
    n_frames : int
        Frames written so far.

    Raises
    ------
    ImportError
        rosbags is not installed.
    ValueError
        ``path`` exists.

    Examples
    --------
    In a loop of one's own (see :class:`~curvskel.live.Recorder`)::

        sink = RosBagSink("results_bag")
        for label, frame in bag_frames(source):
            sink.frame(monitor.update(frame, label=label))
        sink.close()        # then: ros2 bag play input_bag results_bag
    """

    def __init__(self, path):
        Writer, self.ts = _rosbags()
        self.path = Path(path)
        if self.path.exists():
            raise ValueError(
                f"--ros-out {str(path)!r} exists; a ROS 2 bag is written into a new folder"
            )
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._dir = Path(tempfile.mkdtemp(prefix=PART_PREFIX, dir=self.path.parent))
        self.writer = Writer(self._dir / self.path.name, version=9)
        self.writer.open()
        self.markers = self.writer.add_connection(
            MARKER_TOPIC, "visualization_msgs/msg/MarkerArray", typestore=self.ts
        )
        self.frames = self.writer.add_connection(
            FRAME_TOPIC, "std_msgs/msg/String", typestore=self.ts
        )
        self.n_frames = 0

    def frame(self, update, monitor=None) -> None:
        """Write a :class:`~curvskel.live.MonitorUpdate`'s markers and summary (nothing while the
        reference is gathered); ``monitor`` is taken for the same call as :meth:`Recorder.frame
        <curvskel.live.Recorder.frame>` and not used."""
        a, s = update.analysis, update.summary
        if a is None:
            return
        ts = self.ts
        acq = a.cloud.acquisition or {}
        t_ns = acq.get("stamp_ns") or int(
            round((s.stamp if s.stamp is not None else time.time()) * 1e9)
        )
        stamp = ts.types["builtin_interfaces/msg/Time"](sec=t_ns // 10**9, nanosec=t_ns % 10**9)
        header = ts.types["std_msgs/msg/Header"](
            stamp=stamp, frame_id=str(acq.get("frame_id", "camera"))
        )
        markers = [self._marker(header, "all", 0, _DELETEALL, [], (0, 0, 0))]
        for g in frame_geometry(a, s):
            for k, ring in enumerate(g.rings):
                markers.append(
                    self._marker(
                        header,
                        "outline",
                        1000 * g.track + k,
                        _LINE_STRIP,
                        np.vstack([ring, ring[:1]]),
                        (1.0, 0.3, 0.1),
                    )
                )
            segments = [np.repeat(p, 2, axis=0)[1:-1] for p in g.paths]  # consecutive pairs
            if segments:
                markers.append(
                    self._marker(
                        header, "paths", g.track, _LINE_LIST, np.vstack(segments), (0.1, 0.6, 1.0)
                    )
                )
        msg = ts.types["visualization_msgs/msg/MarkerArray"](markers=markers)
        self.writer.write(
            self.markers, t_ns, ts.serialize_cdr(msg, "visualization_msgs/msg/MarkerArray")
        )
        text = json.dumps(
            _clean(dict(s.to_record(), deformations=s.deformations)), default=_json_default
        )
        self.writer.write(
            self.frames,
            t_ns,
            ts.serialize_cdr(ts.types["std_msgs/msg/String"](data=text), "std_msgs/msg/String"),
        )
        self.n_frames += 1

    def _marker(self, header, ns, mid, kind, points, rgb):
        T = self.ts.types
        Point, Vector3 = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Vector3"]
        pose = T["geometry_msgs/msg/Pose"](
            position=Point(x=0.0, y=0.0, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        )
        Duration = T["builtin_interfaces/msg/Duration"]
        return T["visualization_msgs/msg/Marker"](
            header=header,
            ns=ns,
            id=int(mid),
            type=kind,
            action=_DELETEALL if kind == _DELETEALL else 0,
            pose=pose,
            scale=Vector3(x=0.002, y=0.0, z=0.0),
            color=T["std_msgs/msg/ColorRGBA"](r=rgb[0], g=rgb[1], b=rgb[2], a=1.0),
            lifetime=Duration(sec=0, nanosec=0),
            frame_locked=False,
            points=[
                Point(x=float(x), y=float(y), z=float(z))
                for x, y, z in np.asarray(points, dtype=float)
            ],
            colors=[],
            texture_resource="",
            texture=T["sensor_msgs/msg/CompressedImage"](
                header=header, format="", data=np.zeros(0, dtype=np.uint8)
            ),
            uv_coordinates=[],
            text="",
            mesh_resource="",
            mesh_file=T["visualization_msgs/msg/MeshFile"](
                filename="", data=np.zeros(0, dtype=np.uint8)
            ),
            mesh_use_embedded_materials=False,
        )

    def close(self, seq=None) -> None:
        """Finish the bag and rename it to ``path`` (``seq`` is not used)."""
        self.writer.close()
        os.replace(self._dir / self.path.name, self.path)
        shutil.rmtree(self._dir, ignore_errors=True)

    def abandon(self) -> None:
        """Stop and remove the part-written bag."""
        try:
            self.writer.close()
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)

    def wrote(self) -> str:
        """What was written, in one line (as ``curvskel watch`` prints it at the end)."""
        return f"wrote {self.path} (ROS 2 bag: {self.n_frames} frames on {MARKER_TOPIC} and {FRAME_TOPIC})"
