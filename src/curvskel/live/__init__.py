"""In the robot's loop: frames analysed as they come (:class:`Monitor`), watched sources and
what robotics tools show of them (``curvskel watch``, Rerun recordings, ROS 2 result bags)."""

from ._monitor import ContactEvent, Monitor, MonitorUpdate

__all__ = ["Monitor", "MonitorUpdate", "ContactEvent"]
