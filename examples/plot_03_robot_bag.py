"""
A robot's bag
=============

A depth camera on a robot records a press as a ROS bag: 16-bit depth images in
millimetres (``sensor_msgs/Image``, ``16UC1``) and the camera's ``CameraInfo``.
:func:`curvskel.open_frames` reads the bag one frame at a time (with the rosbags
package: no ROS installation needed), finds the intrinsics beside the depth topic, and
:func:`~curvskel.sequence.analyze_sequence` takes the frames as they come, each with its
header stamp. Here the bag is written first, from a simulated camera view of a press.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

import curvskel
from curvskel.sequence import analyze_sequence
from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

# %%
# A 160 x 120 depth camera 30 cm above a sheet that a 20 mm sphere presses 8 mm deep.
camera = Camera(width=160, height=120, fx=200.0, distance=0.3)
trajectory = Trajectory(n_frames=12, approach=2, press=5, hold=3, release=2, max_depth=0.008)
sim = simulate_sequence(
    [Sphere(0.02)],
    trajectory,
    sheet=Sheet(size=(0.2, 0.2)),
    sampling="camera",
    camera=camera,
    rng=3,
)

# %%
# The bag, as a camera driver writes it: depth in millimetres, one message every 1/30 s.
store = get_typestore(Stores.ROS1_NOETIC)
T = store.types
bag = Path(tempfile.mkdtemp()) / "press.bag"
t0 = 1_700_000_000 * 10**9


def header(i):
    t = t0 + i * 33_333_333
    return T["std_msgs/msg/Header"](
        seq=i,
        stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
        frame_id="camera_depth_optical_frame",
    )


with Writer(bag) as writer:
    depth_topic = writer.add_connection(
        "/camera/depth/image_raw", "sensor_msgs/msg/Image", typestore=store
    )
    info_topic = writer.add_connection(
        "/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", typestore=store
    )
    k = [camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1]
    info = T["sensor_msgs/msg/CameraInfo"](
        header=header(0),
        height=camera.height,
        width=camera.width,
        distortion_model="plumb_bob",
        D=np.zeros(5),
        K=np.array(k, float),
        R=np.eye(3).ravel(),
        P=np.array([camera.fx, 0, camera.cx, 0, 0, camera.fy, camera.cy, 0, 0, 0, 1, 0], float),
        binning_x=0,
        binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )
    writer.write(info_topic, t0, store.serialize_ros1(info, "sensor_msgs/msg/CameraInfo"))
    for i, frame in enumerate(sim.frames):
        z = frame.cloud.grid[..., 2]
        mm = np.where(np.isfinite(z), np.rint(np.nan_to_num(z) * 1000), 0).astype(np.uint16)
        image = T["sensor_msgs/msg/Image"](
            header=header(i),
            height=mm.shape[0],
            width=mm.shape[1],
            encoding="16UC1",
            is_bigendian=0,
            step=2 * mm.shape[1],
            data=mm.view(np.uint8).reshape(-1),
        )
        writer.write(
            depth_topic,
            t0 + i * 33_333_333 + 5_000_000,
            store.serialize_ros1(image, "sensor_msgs/msg/Image"),
        )
print(f"{bag.name}: {bag.stat().st_size / 1e6:.1f} MB")

# %%
# Read it back and analyse it, every frame against the first, with the fast pixel windows.
with curvskel.open_frames(bag, topic="/camera/depth/image_raw") as frames:
    seq = analyze_sequence(frames, reference="first", window="auto")
for f in seq.frames:
    print(
        f"t = {f.stamp - seq.frames[0].stamp:5.3f} s: {f.n_deformations} deformation(s), "
        f"depth {1000 * f.max_depth:4.1f} mm"
    )

# %%
# Depth over the recording's own time axis, and the pressed frame's depth image.
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 3.8))
t = [f.stamp - seq.frames[0].stamp for f in seq.frames]
ax0.plot(t, [1000 * f.max_depth for f in seq.frames], "o-")
ax0.set_xlabel("time since the first frame (s)")
ax0.set_ylabel("depth (mm)")
peak = sim.frames[seq.peak if seq.peak is not None else len(sim.frames) // 2].cloud.grid[..., 2]
image = ax1.imshow(1000 * peak, cmap="viridis")
fig.colorbar(image, ax=ax1, label="depth from the camera (mm)")
ax1.set_title("the pressed frame")
fig.tight_layout()
