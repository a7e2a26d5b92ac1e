"""Where a sequence's frames come from: files, a glob, clouds in memory, or a ROS / RealSense bag.

Every sequence goes through one :class:`FrameSource`: labels and (when the
source has them) time stamps known up front, and frames loaded one at a time
as :class:`~curvskel.PointCloud`, so a long recording is never held in
memory. :func:`open_frames` builds one from whatever the user has.
"""

from __future__ import annotations

import glob as _glob
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..cloud import PointCloud
from ._convert import as_cloud

__all__ = ["FrameSource", "open_frames", "list_frames", "file_identity"]

_FRAME_EXTENSIONS = (
    ".ply",
    ".pcd",
    ".xyz",
    ".csv",
    ".txt",
    ".pts",
    ".npy",
    ".npz",
    ".png",
    ".tif",
    ".tiff",
    ".las",
    ".laz",
    ".e57",
)


@dataclass(frozen=True, eq=False)
class FrameSource:
    """Frames in time order, loaded one at a time.

    Attributes
    ----------
    labels : tuple of str
        One per frame: a file name, ``"frame N"``, or ``"TOPIC#M"`` (the M-th
        message of a bag topic).
    times : tuple of float or None
        The time of each frame in seconds where the source has one (a bag's
        record time), else None. The stamp a frame's results carry is its
        message's header stamp (``cloud.acquisition["stamp"]``).
    parameters : dict
        What the frames are and how they are read (path, topic, depth scale,
        the frames picked), recorded in ``sequence.json``.
    """

    labels: tuple[str, ...]
    times: tuple[float | None, ...]
    parameters: dict
    _load: Callable[[int], PointCloud] = field(repr=False)
    _close: Callable[[], None] | None = field(default=None, repr=False)
    _identity: Callable[[int], dict | None] | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.labels)

    def load(self, i: int) -> PointCloud:
        """Frame ``i`` as a :class:`~curvskel.PointCloud`."""
        if not 0 <= i < len(self):
            raise IndexError(f"frame {i} is outside the sequence (0..{len(self) - 1})")
        return self._load(i)

    def identity(self, i: int) -> dict | None:
        """What frame ``i``'s file is now (size and modification time; a bag's: the recording's), for a
        resumed run to tell a replaced frame from the one it analysed; None for frames in memory."""
        return None if self._identity is None else self._identity(i)

    def close(self) -> None:
        """Release the recording a bag source keeps open (nothing for other sources)."""
        if self._close is not None:
            self._close()

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def select(
        self,
        *,
        start: int | None = None,
        end: int | None = None,
        every: int = 1,
        start_time: float | None = None,
        end_time: float | None = None,
    ) -> FrameSource:
        """The frames ``start <= i < end``, every ``every``-th, within ``[start_time, end_time)``.

        Times are seconds from the first frame's (sources with times only).
        """
        from .._validation import check_positive_int

        every = check_positive_int(every, "every")
        for name, value in (("start", start), ("end", end)):
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int) or value < 0
            ):
                raise ValueError(f"`{name}` must be a frame index >= 0; got {value!r}")
        keep = list(range(len(self)))[start:end]
        if start_time is not None or end_time is not None:
            times = [t for t in self.times if t is not None]
            if len(times) < len(self.times):
                raise ValueError(
                    "these frames have no time stamps: pick them by index (--start N --end N), "
                    "not by seconds"
                )
            lo = -math.inf if start_time is None else float(start_time)
            hi = math.inf if end_time is None else float(end_time)
            keep = [i for i in keep if lo <= times[i] - times[0] < hi]
        keep = keep[::every]
        if not keep:
            raise ValueError(
                f"no frame left of the {len(self)} with start={start}, end={end}, every={every}, "
                f"start_time={start_time}, end_time={end_time}"
            )
        picked = {
            "start": start,
            "end": end,
            "every": every,
            "start_time": start_time,
            "end_time": end_time,
            "indices": keep if len(keep) < len(self) else None,
        }
        identity = self._identity
        return FrameSource(
            tuple(self.labels[i] for i in keep),
            tuple(self.times[i] for i in keep),
            {**self.parameters, "selection": picked},
            lambda j: self._load(keep[j]),
            self._close,
            None if identity is None else lambda j: identity(keep[j]),
        )


#: Tables curvskel writes beside results (not in RESULT_NAMES: a batch's own files).
_OTHER_RESULTS = ("batch.csv",)


def file_identity(path) -> dict | None:
    """Size and modification time of a file (a folder: of its files), None when it cannot be read."""
    path = Path(path)
    try:
        files = [path] if path.is_file() else sorted(q for q in path.rglob("*") if q.is_file())
        stats = [q.stat() for q in files]
    except OSError:
        return None
    return {
        "bytes": sum(s.st_size for s in stats),
        "mtime_ns": max((s.st_mtime_ns for s in stats), default=0),
        "n_files": len(files),
    }


def list_frames(source) -> list[Path]:
    """The frame files of a folder (sorted by name), a glob pattern, or a list of paths.

    Ground-truth files (``*_truth.npz``) and result files are skipped.

    Raises
    ------
    ValueError
        If nothing matches.
    """
    if isinstance(source, (str, os.PathLike)):
        p = Path(source)
        if p.is_dir():
            from ._atomic import RESULT_NAMES

            # a folder that is also its own --out holds sequence.csv: a result, not a frame
            files = sorted(
                q
                for q in p.iterdir()
                if q.suffix.lower() in _FRAME_EXTENSIONS
                and q.name not in RESULT_NAMES
                and q.name not in _OTHER_RESULTS
                and not q.name.startswith(".")
            )
        else:
            files = sorted(Path(q) for q in _glob.glob(str(source)))
        where = f"{str(source)!r}"
    else:
        files = [Path(q) for q in source]
        where = "the list given"
    files = [q for q in files if not q.name.endswith("_truth.npz") and q.is_file()]
    if not files:
        raise ValueError(
            f"no frame files found in {where}; give a folder of frames (.ply, .pcd, .xyz, .npy, depth .png ...), "
            "a glob such as 'frames/*.pcd', or a ROS bag (.bag, or a ROS 2 bag folder) with --topic"
        )
    return files


def open_frames(
    source,
    *,
    topic: str | None = None,
    info_topic: str | None = None,
    intrinsics=None,
    depth_scale: float | None = None,
    max_depth: float | None = None,
    units: str | None = None,
    start: int | None = None,
    end: int | None = None,
    every: int = 1,
    start_time: float | None = None,
    end_time: float | None = None,
    format: str | None = None,
) -> FrameSource:
    """The frames of a folder, a glob, a list of files or clouds, or a ROS / RealSense bag.

    Parameters
    ----------
    source : str, os.PathLike, FrameSource or iterable
        A ROS 1 or RealSense ``.bag``, a ROS 2 bag folder (sqlite3 or MCAP) or
        a ``.db3`` / ``.mcap`` file, with or without ``metadata.yaml`` (the
        RealSense SDK writes them bare); a folder of frame files or a glob
        (see :func:`list_frames`); or an iterable of paths, PointClouds,
        arrays or Open3D clouds, in time order.
    topic : str, optional
        Bags: the topic to read, a depth ``sensor_msgs/Image`` (16UC1 or mono16
        in millimetres, 32FC1 in metres), a ``sensor_msgs/CompressedImage`` of
        depth (``compressedDepth`` PNG or RVL, or a 16-bit PNG; decided per
        message from its ``format``) or a ``sensor_msgs/PointCloud2``
        (organized or not). Required for a bag; the error lists the usable ones.
    info_topic : str, optional
        Bags: the ``CameraInfo`` topic of a depth image topic; by default the
        ``camera_info`` beside it (``/ns/image_raw`` -> ``/ns/camera_info``;
        RealSense ``.../Depth_0/image/data`` -> ``.../Depth_0/info/camera_info``,
        ``.../Depth_0/image/data/compressedDepth`` -> ``.../Depth_0/image/camera_info``).
    intrinsics : optional
        Depth image files: the camera (see :func:`curvskel.io.read_cloud`).
    depth_scale : float, optional
        Raw depth units per metre, as Open3D's ``depth_scale``. Default: the
        intrinsics file's, a RealSense recording's "Depth Units", else by the
        encoding (1000 for 16-bit millimetres, 1 for float metres).
    max_depth : float, optional
        Range cut: points farther than this along z (metres) are invalid.
    units : str, optional
        Files: length unit of the coordinates.
    format : str, optional
        Files: their format when the extension does not say (see :func:`curvskel.io.read_cloud`).
    start, end : int, optional
        Keep the frames ``start <= i < end`` (indices into the topic's messages or the files).
    every : int, optional
        Then keep every ``every``-th.
    start_time, end_time : float, optional
        Bags: keep the messages recorded in ``[start_time, end_time)`` seconds
        after the topic's first one.

    Returns
    -------
    FrameSource
        Close it (or use it in a ``with``) when it reads a bag.

    Raises
    ------
    ValueError
        If no frame is found, a bag is given without ``topic`` (the message
        lists the usable topics) or with a topic it does not hold.
    ImportError
        If a bag is given and rosbags is not installed (``pip install 'curvskel[ros]'``).
    """
    if isinstance(source, FrameSource):
        return (
            source.select(
                start=start, end=end, every=every, start_time=start_time, end_time=end_time
            )
            if (start, end, every, start_time, end_time) != (None, None, 1, None, None)
            else source
        )
    from ._bag import Recording, is_recording

    if isinstance(source, (str, os.PathLike)) and is_recording(source):
        recording = Recording(source)
        try:
            labels, times, load_message, params = recording.frames(
                topic, info_topic=info_topic, depth_scale=depth_scale, max_depth=max_depth
            )
            frames = FrameSource(
                tuple(labels),
                tuple(times),
                params,
                load_message,
                recording.close,
                lambda i: file_identity(source),
            )
            if not len(frames):
                raise ValueError(f"{str(source)!r}: topic {topic!r} holds no message")
            return frames.select(
                start=start, end=end, every=every, start_time=start_time, end_time=end_time
            )
        except BaseException:
            recording.close()
            raise
    for name, value in (("topic", topic), ("info_topic", info_topic)):
        if value is not None:
            raise ValueError(
                f"`{name}` applies to ROS recordings; {str(source)!r} is not one (a .bag, .db3 or "
                ".mcap file, or a ROS 2 bag folder with metadata.yaml)"
            )
    if isinstance(source, (str, os.PathLike)):
        items: list = list_frames(source)
        where = str(source)
    else:
        items = list(source)
        where = "frames given"
        if not items:
            raise ValueError("`frames` is empty; give at least one frame")
    labels = tuple(
        Path(x).name if isinstance(x, (str, os.PathLike)) else f"frame {i}"
        for i, x in enumerate(items)
    )
    read = {
        "intrinsics": intrinsics,
        "depth_scale": depth_scale,
        "max_depth": max_depth,
        "units": units,
        "format": format,
    }

    def load(i: int) -> PointCloud:
        x = items[i]
        if isinstance(x, (str, os.PathLike)):
            from . import read_cloud

            return read_cloud(x, **{k: v for k, v in read.items() if v is not None})
        from ._camera import clip_depth

        return clip_depth(as_cloud(x, intrinsics=intrinsics, depth_scale=depth_scale), max_depth)

    params = {
        "kind": "files" if all(isinstance(x, (str, os.PathLike)) for x in items) else "frames",
        "source": where,
        "n_frames": len(items),
        "depth_scale": depth_scale,
        "max_depth": max_depth,
    }

    def identity(i: int) -> dict | None:
        x = items[i]
        return file_identity(x) if isinstance(x, (str, os.PathLike)) else None

    frames = FrameSource(labels, (None,) * len(items), params, load, None, identity)
    return frames.select(
        start=start, end=end, every=every, start_time=start_time, end_time=end_time
    )
