"""ROS 1 bags, ROS 2 bags (sqlite3, MCAP) and RealSense recordings, through rosbags.

A ROS 2 bag is its folder (with ``metadata.yaml``) or a bare ``.db3`` /
``.mcap`` file, as the RealSense SDK writes one. rosbags (pure Python, the
``ros`` extra) is imported only when a recording is opened. A topic's
messages are indexed by their bag time once, then read one at a time, so a
long recording is never held in memory.
"""

from __future__ import annotations

import re
from pathlib import Path

from ..errors import CloudFormatError
from ._common import one_line
from ._compressed import COMPRESSED_FORMATS, compressed_format
from ._ros import (
    DEPTH_ENCODINGS,
    camera_info_intrinsics,
    image_to_cloud,
    pointcloud2_to_cloud,
    stamp_nanoseconds,
    stamp_seconds,
)

__all__ = ["Recording", "is_recording", "ROS_EXTRA"]

ROS_EXTRA = "pip install 'curvskel[ros]'"
IMAGE, COMPRESSED, INFO, CLOUD = (
    "sensor_msgs/msg/Image",
    "sensor_msgs/msg/CompressedImage",
    "sensor_msgs/msg/CameraInfo",
    "sensor_msgs/msg/PointCloud2",
)
FLOAT32, STRING = "std_msgs/msg/Float32", "std_msgs/msg/String"
#: A RealSense recording's depth stream (ROS 1: ``.../image/data``; the SDK's ROS 2 files:
#: ``.../image/data/compressedDepth``): its sensor's prefix, for the "Depth Units" option.
_REALSENSE_DEPTH = re.compile(r"^(/device_\d+/sensor_\d+)/Depth_\d+/image/data(/compressedDepth)?$")
#: Where that option is: a Float32 in ROS 1 bags, a String ("0.001000") in the SDK's ROS 2 files.
_DEPTH_UNITS = ("option/Depth Units/value", "option/Depth_Units/value")
#: What a recording is told by its name: what the messages say about it is the reader's.
RECORDING_SUFFIXES = (".bag", ".db3", ".mcap")


def is_recording(path) -> bool:
    """True for a ``.bag``, ``.db3`` or ``.mcap`` file, or a ROS 2 bag folder (``metadata.yaml``)."""
    p = Path(path)
    if p.is_file():
        return p.suffix.lower() in RECORDING_SUFFIXES
    return p.is_dir() and (p / "metadata.yaml").is_file()


def _rosbags():
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise ImportError(f"reading ROS bags needs the rosbags package: {ROS_EXTRA}") from exc
    return AnyReader, Stores, get_typestore


class Recording:
    """An open recording: its topics, and the frames of one of them.

    Parameters
    ----------
    path : str or os.PathLike
        A ROS 1 / RealSense ``.bag``, a ROS 2 bag folder, or a ``.db3`` / ``.mcap``
        file, inside such a folder or bare (without ``metadata.yaml``).
    """

    def __init__(self, path):
        any_reader, stores, get_typestore = _rosbags()
        p = Path(path)
        if (
            p.is_file()
            and p.suffix.lower() in (".db3", ".mcap")
            and (p.parent / "metadata.yaml").is_file()
        ):
            p = p.parent  # the folder's metadata lists every file of a split bag
        self.path = p
        self.kind = "ROS 1 bag" if p.suffix.lower() == ".bag" else "ROS 2 bag"
        try:
            self.reader = any_reader([p], default_typestore=get_typestore(stores.LATEST))
            self.reader.open()
        except Exception as exc:  # rosbags raises its own error types, and OSError, for bad files
            raise CloudFormatError(
                f"{str(path)!r} is not a readable ROS bag ({one_line(exc)}); a recording is a ROS 1 .bag, a "
                "ROS 2 .db3 (sqlite3) or .mcap file, or a ROS 2 bag folder: is the file complete, and was "
                "the recorder stopped cleanly?"
            ) from exc
        self.topics = {
            name: (info.msgtype, info.msgcount, info.connections)
            for name, info in self.reader.topics.items()
        }
        if any(name.startswith("/device_0/") for name in self.topics):
            self.kind = "RealSense bag" if self.kind == "ROS 1 bag" else "RealSense ROS 2 bag"

    def close(self) -> None:
        self.reader.close()

    def _messages(self, topic: str, start=None, stop=None):
        for conn, t, raw in self.reader.messages(
            connections=self.topics[topic][2], start=start, stop=stop
        ):
            yield t, self.reader.deserialize(raw, conn.msgtype)

    def usable_topics(self) -> list[str]:
        """The depth image (raw or compressed) and PointCloud2 topics, described for an error message."""
        out = []
        for name, (msgtype, count, _) in sorted(self.topics.items()):
            if msgtype == CLOUD:
                out.append(f"{name} (PointCloud2, {count} messages)")
            elif msgtype == IMAGE and count:
                encoding = next(self._messages(name))[1].encoding
                if encoding in DEPTH_ENCODINGS:
                    out.append(f"{name} (Image {encoding}, {count} messages)")
            elif msgtype == COMPRESSED and count:
                form = next(self._messages(name))[1].format
                if compressed_format(form) is not None:
                    out.append(f"{name} (CompressedImage depth {form!r}, {count} messages)")
        return out

    def _describe_topics(self) -> str:
        usable = self.usable_topics()
        if usable:
            return "usable topics: " + "; ".join(usable)
        return (
            "it holds no depth image (16UC1, 32FC1, raw or compressedDepth) or PointCloud2 topic; its "
            "topics: " + ", ".join(f"{n} ({t})" for n, (t, _, _) in sorted(self.topics.items()))
        )

    @staticmethod
    def info_candidates(topic: str) -> list[str]:
        """Where the ``CameraInfo`` of an image topic is looked for, nearest first.

        ROS puts it in the image's namespace (``/ns/image_raw`` and
        ``/ns/image_raw/compressedDepth`` -> ``/ns/camera_info``); RealSense
        ROS 1 bags beside the stream (``.../Depth_0/image/data`` ->
        ``.../Depth_0/info/camera_info``), the SDK's ROS 2 files in the image's
        namespace (``.../Depth_0/image/data/compressedDepth`` ->
        ``.../Depth_0/image/camera_info``).
        """
        parts = topic.rstrip("/").split("/")
        return [
            c
            for up in (1, 2)
            for prefix in ["/".join(parts[:-up])]
            for c in (f"{prefix}/camera_info", f"{prefix}/info/camera_info")
        ]

    def frames(
        self,
        topic: str | None,
        *,
        info_topic: str | None = None,
        depth_scale: float | None = None,
        max_depth: float | None = None,
    ):
        """Labels, bag times (s), a loader ``load(i) -> PointCloud`` and the parameters of a topic's frames.

        Raises
        ------
        ValueError
            Without ``topic``, or with one the recording does not hold (the
            message lists the usable topics).
        CloudFormatError
            If a depth image topic has no ``CameraInfo`` to go with it.
        """
        where = f"{str(self.path)!r} ({self.kind})"
        if topic is None:
            raise ValueError(
                f"{where}: give the topic to analyse with --topic (topic= in the API); "
                f"{self._describe_topics()}"
            )
        if topic not in self.topics:
            raise ValueError(f"{where} has no topic {topic!r}; {self._describe_topics()}")
        msgtype = self.topics[topic][0]
        if msgtype not in (IMAGE, COMPRESSED, CLOUD):
            raise ValueError(
                f"{where}: topic {topic!r} holds {msgtype}, not depth images or point clouds; "
                f"{self._describe_topics()}"
            )
        index: list[
            tuple[int, int]
        ] = []  # (bag time in ns, occurrence among messages of that time)
        for _conn, t, _ in self.reader.messages(connections=self.topics[topic][2]):
            index.append((t, index[-1][1] + 1 if index and index[-1][0] == t else 0))
        params = {
            "kind": self.kind,
            "recording": str(self.path),
            "topic": topic,
            "msgtype": msgtype,
            "n_messages": len(index),
        }
        cameras = []
        if msgtype in (IMAGE, COMPRESSED):
            first = next(self._messages(topic))[1] if index else None
            if msgtype == IMAGE and first is not None and first.encoding not in DEPTH_ENCODINGS:
                raise ValueError(
                    f"{where}: topic {topic!r} has image encoding {first.encoding!r}, not a depth "
                    f"image ({', '.join(DEPTH_ENCODINGS)}; is it the colour stream?); "
                    f"{self._describe_topics()}"
                )
            if (
                msgtype == COMPRESSED
                and first is not None
                and compressed_format(first.format) is None
            ):
                raise ValueError(
                    f"{where}: topic {topic!r} has CompressedImage format {first.format!r}, not a "
                    f"compressed depth image ({', '.join(COMPRESSED_FORMATS)}; is it the colour "
                    f"stream?); {self._describe_topics()}"
                )
            looked = [info_topic] if info_topic else self.info_candidates(topic)
            info_topic = next((c for c in looked if self.topics.get(c, (None,))[0] == INFO), None)
            if info_topic is None:
                infos = [n for n, (t, _, _) in sorted(self.topics.items()) if t == INFO]
                raise CloudFormatError(
                    f"{where}: no CameraInfo for {topic!r} on {', '.join(map(repr, looked))}; name its "
                    f"camera_info topic with --info-topic (CameraInfo topics: {', '.join(infos) or 'none'})"
                )
            cameras = [
                (t, camera_info_intrinsics(m, f"{info_topic!r}"))
                for t, m in self._messages(info_topic)
            ]
            if not cameras:
                raise CloudFormatError(f"{where}: {info_topic!r} holds no CameraInfo message")
            params["info_topic"] = info_topic
            units, units_topic = self._realsense_depth_units(topic)
            if units is not None and depth_scale is None:
                depth_scale = 1.0 / units
                params["depth_scale_from"] = "RealSense 'Depth Units' option"
                params["depth_units_topic"] = units_topic
        params["depth_scale"] = depth_scale
        params["max_depth"] = max_depth
        labels = [f"{topic}#{i}" for i in range(len(index))]
        times = [t * 1e-9 for t, _ in index]

        def load(i: int):
            t, nth = index[i]
            msg = next(m for j, (_, m) in enumerate(self._messages(topic, t, t + 1)) if j == nth)
            record = {
                "recording": str(self.path),
                "topic": topic,
                "message": i,
                "bag_time": t * 1e-9,
                "stamp": stamp_seconds(msg.header) or t * 1e-9,
                "stamp_ns": stamp_nanoseconds(msg.header) or t,
            }
            source = f"{self.path.name}:{topic}#{i}"
            if msgtype == CLOUD:
                return pointcloud2_to_cloud(
                    msg, max_depth=max_depth, source=source, acquisition=record
                )
            camera = next((c for ct, c in reversed(cameras) if ct <= t), cameras[0][1])
            record["info_topic"] = params["info_topic"]
            for key in ("depth_scale_from", "depth_units_topic"):
                if key in params:
                    record[key] = params[key]
            return image_to_cloud(
                msg,
                camera,
                depth_scale=depth_scale,
                max_depth=max_depth,
                source=source,
                acquisition=record,
            )

        return labels, times, load, params

    def _realsense_depth_units(self, topic: str) -> tuple[float | None, str | None]:
        """Metres per raw unit from a RealSense recording's "Depth Units" option, and its topic."""
        m = _REALSENSE_DEPTH.match(topic)
        names = [f"{m.group(1)}/{option}" for option in _DEPTH_UNITS] if m else []
        name = next((n for n in names if self.topics.get(n, (None,))[0] in (FLOAT32, STRING)), None)
        if name is None:
            return None, None
        text = next((msg.data for _, msg in self._messages(name)), None)
        try:
            value = None if text is None else float(text)
        except ValueError:
            raise CloudFormatError(
                f"{str(self.path)!r}: the RealSense 'Depth Units' option on {name!r} is "
                f"{text!r}, not a number of metres; give --depth-scale"
            ) from None
        return (value, name) if value is not None and value > 0 else (None, None)
