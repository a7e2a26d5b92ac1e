"""In the robot's loop: frames analysed as they come (:class:`~curvskel.Monitor`), watched
sources and what robotics tools show of them (``curvskel watch``, Rerun recordings, ROS 2
result bags).

- The monitor: :class:`~curvskel.Monitor` (its page is the top level's), ``update(frame)``
  per frame returning a :class:`MonitorUpdate`, a :class:`ContactEvent` when a contact
  starts or ends.
- Sources, each yielding ``(label, frame)``: :func:`folder_frames` (a folder being filled),
  :func:`bag_frames` (a ROS / RealSense bag replayed, as fast as analysed or at its pace).
- Sinks: :class:`Recorder` (a lean recording, kept through a kill), :class:`RerunSink` (a
  Rerun ``.rrd``), :class:`RosBagSink` (a ROS 2 bag of markers and summaries). The three
  take the same calls: ``frame(update, monitor)`` per update, ``close(monitor.summary())``
  at the end, ``abandon()`` for a run that did not start, ``wrote()`` for the line saying
  what was written.

``curvskel watch`` is this loop; the user guide's live page shows it written out.
"""

from ._monitor import ContactEvent, Monitor, MonitorUpdate
from ._record import Recorder
from ._rerun import RerunSink
from ._rosout import RosBagSink
from ._sources import bag_frames, folder_frames

__all__ = [
    "Monitor",
    "MonitorUpdate",
    "ContactEvent",
    "folder_frames",
    "bag_frames",
    "Recorder",
    "RerunSink",
    "RosBagSink",
]
