"""Live sources (``curvskel watch``'s): a folder being filled, a bag replayed.

Each yields ``(label, frame)`` one frame at a time, a frame being what
:meth:`~curvskel.Monitor.update` takes (a file path, or a cloud read from a bag).
"""

from __future__ import annotations

import time
from pathlib import Path

from ..io.frames import list_frames

__all__ = ["folder_frames", "bag_frames", "POLL_S"]

#: How often a watched folder is looked at (s); a file is taken once its size has stayed
#: the same for one look (a writer still writing it would have grown it).
POLL_S = 0.05


def folder_frames(
    folder,
    *,
    idle_exit: float | None = None,
    max_frames: int | None = None,
    poll: float = POLL_S,
    clock=time.monotonic,
    sleep=time.sleep,
):
    """The frame files of ``folder`` as they land, in name order, each once.

    Files already there come first. A file is taken when its size is the same on two looks
    ``poll`` seconds apart (hidden files, ``.name``, are never frames: write there and rename
    for an instant landing). Stops after ``max_frames`` frames, or once no new frame has come
    for ``idle_exit`` seconds (None: never; Ctrl-C ends it).

    Parameters
    ----------
    folder : str or os.PathLike
        The folder being filled (``curvskel watch FOLDER``).
    idle_exit : float, optional
        Seconds without a new frame after which the stream ends (``--idle-exit``).
    max_frames : int, optional
        Frames after which the stream ends (``--frames``).
    poll : float, optional
        Seconds between two looks at the folder.
    clock, sleep : callable, optional
        The clock (seconds) and the wait the looks are timed with.

    Yields
    ------
    label : str
        The file's name.
    frame : Path
        The file, as :meth:`Monitor.update <curvskel.Monitor.update>` takes it.

    Raises
    ------
    ValueError
        ``folder`` is not a folder.

    Examples
    --------
    ::

        for label, frame in folder_frames("incoming/", idle_exit=10):
            update = monitor.update(frame, label=label)
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(
            f"{str(folder)!r} is not a folder; watch a folder being filled with frames, or a bag"
        )
    seen: set[str] = set()
    sizes: dict[str, int] = {}
    n, last = 0, clock()
    while max_frames is None or n < max_frames:
        try:
            files = list_frames(folder)
        except ValueError:  # nothing there yet
            files = []
        ready = []
        for f in files:
            if f.name in seen:
                continue
            try:
                size = f.stat().st_size
            except OSError:  # moved away meanwhile
                continue
            if size > 0 and sizes.get(f.name) == size:
                ready.append(f)
            sizes[f.name] = size
        for f in ready:
            seen.add(f.name)
            sizes.pop(f.name, None)
            n, last = n + 1, clock()
            yield f.name, f
            if max_frames is not None and n >= max_frames:
                return
        if idle_exit is not None and clock() - last > idle_exit:
            return
        if not ready:
            sleep(poll)


def bag_frames(
    source,
    *,
    realtime: bool = False,
    max_frames: int | None = None,
    clock=time.monotonic,
    sleep=time.sleep,
):
    """The frames of a ROS / RealSense bag topic, as fast as they are analysed or at their
    recorded pace.

    With ``realtime``, each frame comes not before its record time after the first, as
    ``ros2 bag play`` plays it; a late analysis is not caught up by skipping frames.

    Parameters
    ----------
    source : FrameSource
        The bag's topic, open (:func:`curvskel.io.frames.open_frames`); the caller closes it.
    realtime : bool, optional
        Replay at the recorded rate (``curvskel watch --realtime``).
    max_frames : int, optional
        Frames after which the stream ends (``--frames``).
    clock, sleep : callable, optional
        The clock (seconds) and the wait the replay is timed with.

    Yields
    ------
    label : str
        The frame's label in the bag (topic and message number).
    frame : PointCloud
        The frame read from the bag, as :meth:`Monitor.update <curvskel.Monitor.update>`
        takes it.

    Examples
    --------
    ::

        with open_frames("press.bag", topic="/camera/depth/image_raw") as source:
            for label, frame in bag_frames(source, realtime=True):
                update = monitor.update(frame, label=label)
    """
    start = clock()
    t0 = next((t for t in source.times if t is not None), None)
    for i in range(len(source) if max_frames is None else min(len(source), max_frames)):
        if realtime and t0 is not None and source.times[i] is not None:
            wait = (source.times[i] - t0) - (clock() - start)
            if wait > 0:
                sleep(wait)
        yield source.labels[i], source.load(i)
