"""Frame sources: depth-image sequences, ROS 1 / ROS 2 / RealSense bags, against the same frames as files.

The bags are written here with rosbags' own writers from a simulated press
seen by a 160 x 120 depth camera; every bag route must give exactly the
deformations (and the evaluation against the simulated truth) of the same
frames read as files, and the message stamps must reach sequence.json/.csv.
Compressed depth (compressedDepth PNG / RVL) is encoded with
``tests/depth_codecs.py``; where pyrealsense2 installs, the RealSense SDK
itself writes a recording (``software_device`` + ``recorder``) and plays it
back as the reference.
"""

from __future__ import annotations

import csv
import json
import shutil
import sys
import warnings

import numpy as np
import pytest
from PIL import Image

from curvskel.cli import main
from curvskel.errors import CloudFormatError
from curvskel.io import Intrinsics, from_depth, read_cloud
from curvskel.io.frames import FrameSource, open_frames
from curvskel.sequence import analyze_sequence
from curvskel.sequence.evaluate import evaluate
from curvskel.simulate import Sheet, Sphere, Trajectory, simulate_sequence, write_sequence
from depth_codecs import compressed_depth_payload, inverse_quantize

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

GRABBER = "pcl_test/grabber_sequences"
#: Header stamp of frame i: T0 + i / 30 s; the bag records each message 5 ms later.
T0_NS, PERIOD_NS, LATENCY_NS = 1_700_000_000_000_000_000, 33_333_333, 5_000_000
OPTIONS = {"reference": "first", "window": "auto"}


def _camera():
    from curvskel.simulate._camera import Camera

    return Camera(width=160, height=120, fx=200.0, distance=0.3)


@pytest.fixture(scope="module")
def press(tmp_path_factory):
    """An 8-frame sphere press seen by a depth camera, written as PCD files with its truth."""
    cam = _camera()
    traj = Trajectory(n_frames=8, approach=2, press=3, hold=2, release=1, max_depth=0.008)
    seq = simulate_sequence(
        [Sphere(0.02)], traj, sheet=Sheet(size=(0.2, 0.2)), sampling="camera", camera=cam, rng=3
    )
    scene = tmp_path_factory.mktemp("scene")
    write_sequence(seq, scene)
    grids = [f.cloud.grid for f in seq.frames]
    return {"dir": scene, "camera": cam, "grids": grids, "pcd": sorted(scene.glob("frame_*.pcd"))}


def _mm(grid, units_per_metre=1000.0):
    z = grid[..., 2]
    return np.where(np.isfinite(z), np.rint(np.nan_to_num(z) * units_per_metre), 0).astype(
        np.uint16
    )


def _header(ts, i, frame_id, ros1):
    t = T0_NS + i * PERIOD_NS
    stamp = ts.types["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9)
    Header = ts.types["std_msgs/msg/Header"]
    return (
        Header(seq=i, stamp=stamp, frame_id=frame_id)
        if ros1
        else Header(stamp=stamp, frame_id=frame_id)
    )


def _image(ts, i, raw, encoding, ros1, frame_id="camera_depth_optical_frame"):
    data = np.ascontiguousarray(raw).view(np.uint8).reshape(-1)
    return ts.types["sensor_msgs/msg/Image"](
        header=_header(ts, i, frame_id, ros1),
        height=raw.shape[0],
        width=raw.shape[1],
        encoding=encoding,
        is_bigendian=0,
        step=raw.shape[1] * raw.itemsize,
        data=data,
    )


def _info(ts, cam, ros1):
    k = np.array([cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1], dtype=np.float64)
    p = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], dtype=np.float64)
    roi = ts.types["sensor_msgs/msg/RegionOfInterest"](
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    names = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    values = dict(zip(names, (np.zeros(5), k, np.eye(3).ravel(), p), strict=True))
    return ts.types["sensor_msgs/msg/CameraInfo"](
        header=_header(ts, 0, "camera_depth_optical_frame", ros1),
        height=cam.height,
        width=cam.width,
        distortion_model="plumb_bob",
        binning_x=0,
        binning_y=0,
        roi=roi,
        **values,
    )


def _cloud2(ts, i, grid, ros1):
    h, w = grid.shape[:2]
    xyz = np.ascontiguousarray(grid.reshape(-1, 3), dtype="<f4")
    Field = ts.types["sensor_msgs/msg/PointField"]
    fields = [Field(name=c, offset=4 * j, datatype=7, count=1) for j, c in enumerate("xyz")]
    return ts.types["sensor_msgs/msg/PointCloud2"](
        header=_header(ts, i, "camera_depth_optical_frame", ros1),
        height=h,
        width=w,
        fields=fields,
        is_bigendian=False,
        point_step=12,
        row_step=12 * w,
        data=xyz.view(np.uint8).reshape(-1),
        is_dense=False,
    )


def _write(path, messages, ros1, storage=None):
    """``messages``: (topic, msgtype, [(frame index, message), ...]) written at their stamp + latency."""
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    writer = Writer1(path) if ros1 else Writer2(path, version=9, storage_plugin=storage)
    with writer:
        for topic, msgtype, items in messages:
            conn = writer.add_connection(topic, msgtype, typestore=ts)
            for i, msg in items:
                data = ts.serialize_ros1(msg, msgtype) if ros1 else ts.serialize_cdr(msg, msgtype)
                writer.write(conn, T0_NS + i * PERIOD_NS + LATENCY_NS, data)
    return path


def _depth_bag(
    path,
    press,
    *,
    ros1=True,
    storage=None,
    topic="/camera/depth/image_raw",
    info=True,
    encoding="16UC1",
    units_per_metre=1000.0,
    extra=(),
):
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if encoding == "32FC1":
        raws = [g[..., 2].astype(np.float32) for g in press["grids"]]
    else:
        raws = [_mm(g, units_per_metre) for g in press["grids"]]
    messages = [
        (
            topic,
            "sensor_msgs/msg/Image",
            [(i, _image(ts, i, r, encoding, ros1)) for i, r in enumerate(raws)],
        )
    ]
    if info:
        info_topic = (
            topic.rsplit("/", 1)[0] + "/camera_info"
            if "/device_0/" not in topic
            else topic.replace("/image/data", "/info/camera_info")
        )
        messages.append(
            (info_topic, "sensor_msgs/msg/CameraInfo", [(0, _info(ts, press["camera"], ros1))])
        )
    messages.extend(item(ts) for item in extra)
    return _write(path, messages, ros1, storage)


@pytest.fixture(scope="module")
def png_frames(press, tmp_path_factory):
    """The same frames as 16-bit millimetre PNGs with an intrinsics JSON: the file route."""
    folder = tmp_path_factory.mktemp("png")
    for i, g in enumerate(press["grids"]):
        Image.fromarray(_mm(g)).save(folder / f"depth_{i:04d}.png")
    cam = press["camera"]
    (folder / "camera.json").write_text(
        json.dumps({"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "depth_scale": 1000})
    )
    return folder


@pytest.fixture(scope="module")
def png_run(png_frames):
    return analyze_sequence(
        str(png_frames / "*.png"), intrinsics=png_frames / "camera.json", **OPTIONS
    )


def _deformations(seq):
    keys = ("kind", "depth", "area", "volume", "n_points", "n_boundary", "centroid", "track")
    return [[{k: d[k] for k in keys} for d in f.deformations] for f in seq.frames]


# --- depth images from files ------------------------------------------------------------


def test_png_sequence_with_intrinsics_finds_the_press(png_run):
    assert [f.n_deformations for f in png_run.frames] == [0, 0, 1, 1, 1, 1, 1, 0]
    # the sphere's 8 mm press, measured on 1 mm depth steps
    assert abs(png_run.frames[4].max_depth - 0.008) < 0.001
    src = png_run.parameters["source"]
    assert src["kind"] == "files" and src["acquisition"]["depth_scale"] == 1000
    assert src["acquisition"]["depth_scale_from"] == "intrinsics"
    assert all(f.stamp is None for f in png_run.frames)


def test_grabber_tiffs_with_their_xml(shared_data, tmp_path):
    folder = shared_data / GRABBER
    xml = folder / "frame_20121214T142255.814212.xml"
    out = tmp_path / "s"
    code = main(
        [
            "sequence",
            str(folder / "*_depth.tiff"),
            "--intrinsics",
            str(xml),
            "--window",
            "auto",
            "--no-frames",
            "--quiet",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    doc = json.loads((out / "sequence.json").read_text())
    assert doc["n_frames"] == 3 and [f["label"] for f in doc["frames"]] == sorted(
        p.name for p in folder.glob("*_depth.tiff")
    )
    # 1 / z_multiplication_factor
    assert doc["parameters"]["source"]["acquisition"]["depth_scale"] == 1000
    # the API route, with --fx ... as a mapping, reads the same first frame
    src = open_frames(
        sorted(folder.glob("*_depth.tiff")),
        intrinsics={"fx": 525, "fy": 525, "cx": 320, "cy": 240},
        max_depth=1.2,
    )
    first = src.load(0)
    pcd = read_cloud(folder / "frame_20121214T142255.814212.pcd")
    near = pcd.valid & (pcd.points[:, 2] <= 1.2)
    np.testing.assert_array_equal(first.valid, near)  # the range cut, against the PCD PCL wrote
    assert first.acquisition["max_depth"] == 1.2


# --- bags against files ----------------------------------------------------------------


def test_ros1_depth_bag_equals_the_png_files(press, png_run, tmp_path):
    bag = _depth_bag(tmp_path / "press.bag", press)
    with open_frames(bag, topic="/camera/depth/image_raw") as frames:
        assert len(frames) == 8 and frames.parameters["info_topic"] == "/camera/depth/camera_info"
        seq = analyze_sequence(frames, **OPTIONS)
    assert _deformations(seq) == _deformations(png_run)
    # the header stamp (not the bag's record time, 5 ms later) is the frame's time
    np.testing.assert_allclose(
        [f.stamp for f in seq.frames],
        [(T0_NS + i * PERIOD_NS) * 1e-9 for i in range(8)],
        rtol=0,
        atol=2e-6,
    )
    acq = seq.parameters["source"]["acquisition"]
    assert acq["topic"] == "/camera/depth/image_raw" and acq["depth_scale"] == 1000
    assert acq["depth_scale_from"] == "16UC1: millimetres (REP 118)" and acq["encoding"] == "16UC1"


def test_realsense_bag_cli_equals_the_files(press, png_frames, tmp_path):
    """RealSense layout, depth in 0.1 mm ("Depth Units" 0.0001), a colour stream beside it."""
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    colour = (
        "/device_0/sensor_1/Color_0/image/data",
        "sensor_msgs/msg/Image",
        [(0, _image(ts1, 0, np.zeros((120, 160, 3), np.uint8), "rgb8", True))],
    )
    units = (
        "/device_0/sensor_0/option/Depth Units/value",
        "std_msgs/msg/Float32",
        [(0, ts1.types["std_msgs/msg/Float32"](data=np.float32(0.0001)))],
    )
    topic = "/device_0/sensor_0/Depth_0/image/data"
    bag = _depth_bag(
        tmp_path / "realsense.bag",
        press,
        topic=topic,
        encoding="mono16",
        units_per_metre=10000,
        extra=(lambda ts: colour, lambda ts: units),
    )
    out = tmp_path / "rs"
    assert (
        main(
            [
                "sequence",
                str(bag),
                "--topic",
                topic,
                "--reference",
                "first",
                "--window",
                "auto",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    doc = json.loads((out / "sequence.json").read_text())
    src = doc["parameters"]["source"]
    assert (
        src["kind"] == "RealSense bag"
        and src["info_topic"] == "/device_0/sensor_0/Depth_0/info/camera_info"
    )
    assert src["acquisition"]["depth_scale_from"] == "RealSense 'Depth Units' option"
    assert abs(src["acquisition"]["depth_scale"] - 10000) < 1e-3  # 1 / float32(0.0001)
    with open(out / "sequence.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    stamps = sorted({float(r["stamp_s"]) for r in rows})
    np.testing.assert_allclose(
        stamps, [(T0_NS + i * PERIOD_NS) * 1e-9 for i in range(8)], rtol=0, atol=2e-6
    )
    # the same 0.1 mm frames as PNG files, read with --depth-scale 10000, give the same deformations
    files = tmp_path / "png"
    files.mkdir()
    for i, g in enumerate(press["grids"]):
        Image.fromarray(_mm(g, 10000)).save(files / f"depth_{i:04d}.png")
    ref = analyze_sequence(
        str(files / "*.png"),
        intrinsics=png_frames / "camera.json",
        depth_scale=1 / float(np.float32(0.0001)),
        **OPTIONS,
    )
    got = [
        [(d["kind"], d["n_points"], d["depth"], d["area"]) for d in f["deformations"]]
        for f in doc["frames"]
    ]
    assert got == [
        [(d["kind"], d["n_points"], d["depth"], d["area"]) for d in f.deformations]
        for f in ref.frames
    ]
    assert (out / "frames" / "0004" / "analysis.json").is_file()
    frame_doc = json.loads((out / "frames" / "0004" / "analysis.json").read_text())
    assert frame_doc["input"]["acquisition"]["topic"] == topic


def test_ros2_mcap_pointcloud2_equals_the_pcd_files(press, tmp_path):
    """Organized PointCloud2 (float32, as the PCD files): the same deformations and evaluation."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    bag = _write(
        tmp_path / "points_mcap",
        [
            (
                "/camera/depth/points",
                "sensor_msgs/msg/PointCloud2",
                [(i, _cloud2(ts, i, g, False)) for i, g in enumerate(press["grids"])],
            )
        ],
        False,
        StoragePlugin.MCAP,
    )
    by_bag, by_pcd = tmp_path / "bag", tmp_path / "pcd"
    common = ["--reference", "first", "--window", "auto", "--quiet"]
    assert (
        main(
            ["sequence", str(bag), "--topic", "/camera/depth/points", *common, "--out", str(by_bag)]
        )
        == 0
    )
    assert main(["sequence", str(press["dir"]), *common, "--out", str(by_pcd)]) == 0
    a, b = (json.loads((d / "sequence.json").read_text()) for d in (by_bag, by_pcd))
    assert [f["deformations"] for f in a["frames"]] == [f["deformations"] for f in b["frames"]]
    ev_bag, ev_pcd = evaluate(by_bag, press["dir"]).summary, evaluate(by_pcd, press["dir"]).summary
    assert ev_bag == ev_pcd
    assert (
        ev_bag["recall"] > 0.6 and ev_bag["precision"] == 1.0 and ev_bag["mean_iou_detected"] > 0.7
    )
    assert a["parameters"]["source"]["kind"] == "ROS 2 bag"


def test_ros2_sqlite_32fc1_back_projects_like_the_camera(press, tmp_path):
    """32FC1 depth in metres: the points are the simulated camera's, to float32 rounding."""
    bag = _depth_bag(
        tmp_path / "float_db3",
        press,
        ros1=False,
        storage=StoragePlugin.SQLITE3,
        topic="/camera/depth/image_rect",
        encoding="32FC1",
    )
    with open_frames(bag, topic="/camera/depth/image_rect", start=1, every=3) as frames:
        assert frames.labels == (
            "/camera/depth/image_rect#1",
            "/camera/depth/image_rect#4",
            "/camera/depth/image_rect#7",
        )
        cloud = frames.load(1)
    truth = press["grids"][4].reshape(-1, 3)
    np.testing.assert_array_equal(cloud.valid, np.isfinite(truth[:, 2]))
    np.testing.assert_allclose(cloud.points[cloud.valid], truth[cloud.valid], rtol=1e-6, atol=1e-9)
    assert cloud.acquisition["depth_scale"] == 1.0 and cloud.acquisition["encoding"] == "32FC1"
    assert cloud.acquisition["stamp"] == pytest.approx((T0_NS + 4 * PERIOD_NS) * 1e-9, abs=2e-6)
    # seconds after the first message: frames 2..4 are recorded within [0.05, 0.15) s
    with open_frames(
        bag.parent / "float_db3" / "float_db3.db3",
        topic="/camera/depth/image_rect",
        start_time=0.05,
        end_time=0.15,
    ) as frames:
        assert [lab.rsplit("#", 1)[1] for lab in frames.labels] == ["2", "3", "4"]


# --- errors -------------------------------------------------------------------------------


def test_bag_errors_name_the_fix(press, tmp_path, capsys):
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    colour = (
        "/camera/color/image_raw",
        "sensor_msgs/msg/Image",
        [(0, _image(ts1, 0, np.zeros((120, 160, 3), np.uint8), "rgb8", True))],
    )
    bag = _depth_bag(tmp_path / "two.bag", press, extra=(lambda ts: colour,))
    assert main(["sequence", str(bag), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("curvskel: error: ") and "\n" not in err
    assert "give the topic to analyse with --topic" in err
    assert "usable topics: /camera/depth/image_raw (Image 16UC1, 8 messages)" in err
    assert "color" not in err  # the colour stream is not a depth topic
    with pytest.raises(
        ValueError, match="has no topic '/nope'; usable topics: /camera/depth/image_raw"
    ):
        open_frames(bag, topic="/nope")
    with pytest.raises(ValueError, match="holds sensor_msgs/msg/CameraInfo, not depth images"):
        open_frames(bag, topic="/camera/depth/camera_info")
    with pytest.raises(
        ValueError, match=r"image encoding 'rgb8', not a depth image.*colour stream"
    ):
        open_frames(bag, topic="/camera/color/image_raw")
    lonely = _depth_bag(tmp_path / "noinfo.bag", press, info=False)
    with pytest.raises(
        Exception,
        match=r"no CameraInfo for '/camera/depth/image_raw' on "
        r"'/camera/depth/camera_info'.*--info-topic",
    ):
        open_frames(lonely, topic="/camera/depth/image_raw")
    # --info-topic points elsewhere
    with open_frames(
        bag, topic="/camera/depth/image_raw", info_topic="/camera/depth/camera_info"
    ) as f:
        assert f.parameters["info_topic"] == "/camera/depth/camera_info"
    with pytest.raises(
        ValueError,
        match="`topic` applies to ROS recordings; .* is not one \\(a .bag, .db3 or .mcap file",
    ):
        open_frames(press["dir"], topic="/x")
    with pytest.raises(ValueError, match="have no time stamps: pick them by index"):
        open_frames(press["dir"], start_time=1.0)
    assert (
        main(
            [
                "sequence",
                str(bag),
                "--topic",
                "/camera/depth/image_raw",
                "--start",
                "soon",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert "--start must be a frame index (e.g. 10) or seconds" in capsys.readouterr().err


def test_missing_rosbags_names_the_extra(press, tmp_path, monkeypatch, capsys):
    bag = _depth_bag(tmp_path / "x.bag", press)
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    assert (
        main(
            [
                "sequence",
                str(bag),
                "--topic",
                "/camera/depth/image_raw",
                "--out",
                str(tmp_path / "o"),
            ]
        )
        == 2
    )
    assert (
        "reading ROS bags needs the rosbags package: pip install 'curvskel[ros]'"
        in capsys.readouterr().err
    )


def test_frame_source_selection_and_in_memory_frames(press):
    clouds = [from_depth(_mm(g), Intrinsics(200.0, 200.0, 79.5, 59.5)) for g in press["grids"]]
    frames = open_frames(clouds, end=6, every=2)
    assert isinstance(frames, FrameSource) and frames.labels == ("frame 0", "frame 2", "frame 4")
    assert frames.load(2) is clouds[4]
    with pytest.raises(ValueError, match="no frame left of the 8"):
        open_frames(clouds, start=8)
    with (
        pytest.raises(ValueError, match="`intrinsics` is how frames are read"),
        warnings.catch_warnings(),
    ):
        analyze_sequence(frames, intrinsics={"fx": 1, "fy": 1, "cx": 0, "cy": 0})


def test_analyze_points_a_bag_to_sequence(press, tmp_path, capsys):
    bag = _depth_bag(tmp_path / "one.bag", press)
    assert main(["analyze", str(bag), "--out", str(tmp_path / "o")]) == 2
    assert (
        "is a ROS recording: analyse its frames with `curvskel sequence" in capsys.readouterr().err
    )


# --- compressed depth and the RealSense SDK's ROS 2 files ---------------------------------------

RS_DEPTH = "/device_0/sensor_0/Depth_0/image/data/compressedDepth"
RS_INFO = "/device_0/sensor_0/Depth_0/image/camera_info"
RS_UNITS = "/device_0/sensor_0/option/Depth_Units/value"


def _compressed(ts, i, payload, fmt, frame_id="camera_depth_optical_frame"):
    return ts.types["sensor_msgs/msg/CompressedImage"](
        header=_header(ts, i, frame_id, False), format=fmt, data=np.frombuffer(payload, np.uint8)
    )


def _bare_db3(folder_path, messages):
    """A ROS 2 sqlite3 file without metadata.yaml, as the RealSense SDK writes one."""
    from rosbags.rosbag2 import StoragePlugin

    _write(folder_path, messages, False, StoragePlugin.SQLITE3)
    bare = folder_path.with_suffix(".db3")
    shutil.move(folder_path / f"{folder_path.name}.db3", bare)
    shutil.rmtree(folder_path)
    return bare


def _realsense_ros2(path, press, *, codec="png", units="0.001000", units_per_metre=1000.0):
    """The SDK's layout: compressedDepth on .../image/data/compressedDepth, CameraInfo beside it, the
    camera as a std_msgs/String and the depth unit as the String option Depth_Units."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    cam = press["camera"]
    string = ts.types["std_msgs/msg/String"]
    text = (
        f"width={cam.width};height={cam.height};fx={cam.fx:g};ppx={cam.cx:g};fy={cam.fy:g};ppy={cam.cy:g};"
        "model=None;coeffs=0,0,0,0,0"
    )
    depth = [
        (
            i,
            _compressed(
                ts,
                i,
                compressed_depth_payload(_mm(g, units_per_metre), codec=codec),
                f"16UC1; compressedDepth {codec}",
                "Depth",
            ),
        )
        for i, g in enumerate(press["grids"])
    ]
    return _bare_db3(
        path,
        [
            (RS_DEPTH, "sensor_msgs/msg/CompressedImage", depth),
            (
                RS_INFO,
                "sensor_msgs/msg/CameraInfo",
                [(i, _info(ts, cam, False)) for i in range(len(depth))],
            ),
            (
                "/device_0/sensor_0/Depth_0/camera_info",
                "std_msgs/msg/String",
                [(0, string(data=text))],
            ),
            (RS_UNITS, "std_msgs/msg/String", [(0, string(data=units))]),
            (
                "/device_0/sensor_1/Color_0/image/data/compressed",
                "sensor_msgs/msg/CompressedImage",
                [(0, _compressed(ts, 0, b"\xff\xd8\xff", "rgb8; jpeg compressed rgb8"))],
            ),
        ],
    )


def _sequence(source, out, topic, *extra):
    assert (
        main(
            [
                "sequence",
                str(source),
                "--topic",
                topic,
                "--reference",
                "first",
                "--window",
                "auto",
                "--quiet",
                "--out",
                str(out),
                *extra,
            ]
        )
        == 0
    )
    return json.loads((out / "sequence.json").read_text())


@pytest.fixture(scope="module")
def png_cli(press, png_frames, tmp_path_factory):
    """The PNG files through the command line: the reference of the compressed routes."""
    out = tmp_path_factory.mktemp("png_cli") / "s"
    assert (
        main(
            [
                "sequence",
                str(png_frames / "*.png"),
                "--intrinsics",
                str(png_frames / "camera.json"),
                "--reference",
                "first",
                "--window",
                "auto",
                "--quiet",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


def _found(doc):
    return [
        [(d["kind"], d["n_points"], d["depth"], d["area"]) for d in f["deformations"]]
        for f in doc["frames"]
    ]


def test_realsense_ros2_db3_without_metadata_equals_the_png_files(press, png_cli, tmp_path, capsys):
    rec = _realsense_ros2(tmp_path / "rec", press)
    assert not (tmp_path / "rec").exists() and rec.suffix == ".db3"
    # without --topic: the compressed depth is listed as usable, the colour jpeg is not
    assert main(["sequence", str(rec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert (
        f"usable topics: {RS_DEPTH} (CompressedImage depth '16UC1; compressedDepth png', 8 messages)"
        in err
        and "Color" not in err
    )
    doc = _sequence(rec, tmp_path / "s", RS_DEPTH)
    src = doc["parameters"]["source"]
    assert src["kind"] == "RealSense ROS 2 bag" and src["info_topic"] == RS_INFO
    assert src["depth_units_topic"] == RS_UNITS and src["depth_scale"] == 1000.0  # 1 / 0.001
    acq = src["acquisition"]
    assert (
        acq["compression"] == "16UC1; compressedDepth png"
        and acq["depth_scale_from"] == "RealSense 'Depth Units' option"
    )
    ref = json.loads((png_cli / "sequence.json").read_text())
    assert _found(doc) == _found(ref)
    ev, ev_png = (
        evaluate(tmp_path / "s", press["dir"]).summary,
        evaluate(png_cli, press["dir"]).summary,
    )
    # the same millimetre frames score the same; millimetre steps on an 8 mm press cost IoU against the
    # float PCD route (0.600 here, compared pixel by pixel; 0.625 to the nearest centroid; 0.937 on
    # float depth; for the PNG files as for the bag)
    assert (
        ev == ev_png
        and ev["recall"] == 1.0
        and ev["precision"] == 1.0
        and ev["mean_iou_detected"] > 0.57
    )
    # the intrinsics used are the CameraInfo's, and the SDK's own String description of the camera agrees
    cam = press["camera"]
    assert acq["intrinsics"] == {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy}
    text = "width=160;height=120;fx=200;ppx=79.5;fy=200;ppy=59.5"
    assert dict(kv.split("=") for kv in text.split(";")) == {
        "width": "160",
        "height": "120",
        "fx": f"{acq['intrinsics']['fx']:g}",
        "ppx": f"{acq['intrinsics']['cx']:g}",
        "fy": f"{acq['intrinsics']['fy']:g}",
        "ppy": f"{acq['intrinsics']['cy']:g}",
    }
    # the analyze hint and sequence --topic agree that a bare .db3 is a recording
    assert main(["analyze", str(rec), "--out", str(tmp_path / "a")]) == 2
    assert (
        f"is a ROS recording: analyse its frames with `curvskel sequence '{rec}' --topic"
        in capsys.readouterr().err
    )


def test_rvl_and_depth_units_in_tenths_of_millimetres(press, png_frames, tmp_path):
    """compressedDepth rvl, the same frames; a Depth_Units of 0.0001 m scales the raw units."""
    ts = get_typestore(Stores.ROS2_HUMBLE)
    topic = "/camera/depth/image_raw/compressedDepth"
    depth = [
        (
            i,
            _compressed(
                ts, i, compressed_depth_payload(_mm(g), codec="rvl"), "16UC1; compressedDepth rvl"
            ),
        )
        for i, g in enumerate(press["grids"])
    ]
    bag = _bare_db3(
        tmp_path / "rvl",
        [
            (topic, "sensor_msgs/msg/CompressedImage", depth),
            (
                "/camera/depth/camera_info",
                "sensor_msgs/msg/CameraInfo",
                [(0, _info(ts, press["camera"], False))],
            ),
        ],
    )
    with open_frames(bag, topic=topic) as frames:
        assert frames.parameters["info_topic"] == "/camera/depth/camera_info"
        cloud = frames.load(4)
    raw = _mm(press["grids"][4])
    z = cloud.points[:, 2].reshape(raw.shape)
    # To the unit, 0 = no measurement
    np.testing.assert_array_equal(np.nan_to_num(z), raw * (1 / 1000.0))
    # RealSense layout, 0.1 mm units: the Depth_Units option is the depth scale
    tenths = _realsense_ros2(
        tmp_path / "tenths", press, codec="rvl", units="0.000100", units_per_metre=10000
    )
    with open_frames(tenths, topic=RS_DEPTH) as frames:
        assert frames.parameters["depth_scale"] == pytest.approx(10000.0)
        z = np.nan_to_num(frames.load(4).points[:, 2].reshape(raw.shape))
    np.testing.assert_allclose(z, _mm(press["grids"][4], 10000) / 10000.0, rtol=1e-12, atol=0)


def test_32fc1_compressed_depth_within_its_quantization(press, tmp_path):
    ts = get_typestore(Stores.ROS2_HUMBLE)
    topic = "/camera/depth/image_rect/compressedDepth"
    msgs = []
    for i, g in enumerate(press["grids"]):
        q, a, b = inverse_quantize(g[..., 2].astype(np.float32))
        msgs.append(
            (
                i,
                _compressed(
                    ts, i, compressed_depth_payload(q, quant=(a, b)), "32FC1; compressedDepth png"
                ),
            )
        )
    bag = _write(
        tmp_path / "f32",
        [
            (topic, "sensor_msgs/msg/CompressedImage", msgs),
            (
                "/camera/depth/camera_info",
                "sensor_msgs/msg/CameraInfo",
                [(0, _info(ts, press["camera"], False))],
            ),
        ],
        False,
        StoragePlugin.MCAP,
    )
    with open_frames(bag, topic=topic) as frames:
        cloud = frames.load(4)
    truth = press["grids"][4].reshape(-1, 3)
    np.testing.assert_array_equal(cloud.valid, np.isfinite(truth[:, 2]))
    z = truth[cloud.valid, 2]
    # one quantization step of the inverse depth is z^2 / depthQuantA metres (A = 100 * 101)
    assert np.all(np.abs(cloud.points[cloud.valid, 2] - z) <= z**2 / 10100 + 1e-6)
    assert cloud.acquisition["depth_scale"] == 1.0 and cloud.acquisition["encoding"] == "32FC1"


def test_compressed_recording_errors_name_the_fix(press, tmp_path):
    rec = _realsense_ros2(tmp_path / "rec", press)
    with pytest.raises(
        ValueError,
        match=rf"has no topic '/nope'; usable topics: {RS_DEPTH} \(CompressedImage depth",
    ):
        open_frames(rec, topic="/nope")
    with pytest.raises(
        ValueError,
        match=r"CompressedImage format 'rgb8; jpeg compressed rgb8', not a compressed "
        r"depth image .*colour stream",
    ):
        open_frames(rec, topic="/device_0/sensor_1/Color_0/image/data/compressed")
    not_a_bag = tmp_path / "notes.db3"
    not_a_bag.write_bytes(b"SQLite? no." * 20)
    with pytest.raises(
        CloudFormatError,
        match=r"'.*notes.db3' is not a readable ROS bag \(.*\); a recording is a "
        r"ROS 1 .bag, a ROS 2 .db3",
    ):
        open_frames(not_a_bag, topic="/x")
    # a truncated message: that frame is skipped and listed, the others analysed
    ts = get_typestore(Stores.ROS2_HUMBLE)
    payloads = [compressed_depth_payload(_mm(g)) for g in press["grids"]]
    payloads[5] = payloads[5][:200]
    cut = _bare_db3(
        tmp_path / "cut",
        [
            (
                "/d/image_raw/compressedDepth",
                "sensor_msgs/msg/CompressedImage",
                [
                    (i, _compressed(ts, i, p, "16UC1; compressedDepth png"))
                    for i, p in enumerate(payloads)
                ],
            ),
            (
                "/d/camera_info",
                "sensor_msgs/msg/CameraInfo",
                [(0, _info(ts, press["camera"], False))],
            ),
        ],
    )
    with open_frames(cut, topic="/d/image_raw/compressedDepth") as frames:
        with pytest.raises(
            CloudFormatError,
            match=r"truncated or its header is wrong: PNG chunk 'IDAT'.*the message "
            r"is damaged .* skips such a frame",
        ):
            frames.load(5)
    doc = _sequence(cut, tmp_path / "s", "/d/image_raw/compressedDepth")
    assert doc["n_frames"] == 7 and [s["label"] for s in doc["skipped"]] == [
        "/d/image_raw/compressedDepth#5"
    ]


def _sdk_recording(path, raws, cam, units=0.001):
    """Push ``raws`` (uint16) through pyrealsense2's software_device and write them with its recorder."""
    rs = pytest.importorskip("pyrealsense2", exc_type=ImportError)
    device = rs.software_device()
    sensor = device.add_sensor("Depth")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = (
        cam.width,
        cam.height,
        cam.fx,
        cam.fy,
        cam.cx,
        cam.cy,
    )
    intr.model, intr.coeffs = rs.distortion.none, [0.0] * 5
    stream = rs.video_stream()
    stream.type, stream.index, stream.uid, stream.width, stream.height = (
        rs.stream.depth,
        0,
        0,
        cam.width,
        cam.height,
    )
    stream.fps, stream.bpp, stream.fmt, stream.intrinsics = 30, 2, rs.format.z16, intr
    profile = sensor.add_video_stream(stream)
    sensor.add_read_only_option(rs.option.depth_units, units)
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(len(raws) + 1)
    sensor.open(profile)
    sensor.start(queue)
    for i, raw in enumerate(raws):
        frame = rs.software_video_frame()
        frame.pixels, frame.bpp, frame.stride = (
            np.ascontiguousarray(raw, np.uint16),
            2,
            cam.width * 2,
        )
        frame.timestamp, frame.domain, frame.frame_number = (
            i * 1000 / 30,
            rs.timestamp_domain.hardware_clock,
            i,
        )
        frame.profile = profile.as_video_stream_profile()
        sensor.on_video_frame(frame)
        queue.wait_for_frame()  # recorded before the next is pushed
    sensor.stop()
    sensor.close()
    del recorder  # the file is complete when the recorder is released
    return rs


def _sdk_playback(rs, path, n):
    """The depth frames and the unit the SDK's own playback reads from ``path`` (its sensor API: the
    pipeline's frame syncer drops frames recorded microseconds apart, as the software device's are)."""
    device = rs.context().load_device(str(path))
    device.as_playback().set_real_time(False)
    sensor = device.query_sensors()[0]
    queue = rs.frame_queue(n + 1, keep_frames=True)
    sensor.open(sensor.get_stream_profiles()[0])
    sensor.start(queue)
    frames = []
    while True:
        ok, frame = queue.try_wait_for_frame(2000)
        if not ok:
            break
        frames.append(np.asanyarray(frame.as_depth_frame().get_data()).copy())
    units = sensor.get_option(rs.option.depth_units)
    sensor.stop()
    sensor.close()
    return frames, units


def test_a_recording_the_realsense_sdk_wrote(press, png_cli, tmp_path):
    """The issue's "done when": `curvskel sequence rec.db3 --topic .../compressedDepth --reference first` on
    the SDK's own file gives the PNG files' deformations; curvskel and the SDK's playback read the same depth."""
    raws = [_mm(g) for g in press["grids"]]
    rec = tmp_path / "recording.db3"
    rs = _sdk_recording(rec, raws, press["camera"])
    assert rec.is_file() and not (tmp_path / "metadata.yaml").exists()
    played, units = _sdk_playback(rs, rec, len(raws))
    assert len(played) == len(raws) and units == pytest.approx(0.001, rel=1e-6)  # float32 0.001
    with open_frames(rec, topic=RS_DEPTH) as frames:
        assert len(frames) == len(raws) and frames.parameters["depth_units_topic"] == RS_UNITS
        ours = [frames.load(i) for i in range(len(frames))]
    for cloud, sdk, raw in zip(ours, played, raws, strict=True):
        np.testing.assert_array_equal(sdk, raw)  # the SDK gives back what was pushed ...
        z = np.nan_to_num(cloud.points[:, 2].reshape(raw.shape))
        # ... and so does curvskel
        np.testing.assert_array_equal(np.rint(z * 1000).astype(np.uint16), sdk)
        # Metres: the SDK's float32 unit, 5e-8 apart
        np.testing.assert_allclose(z, sdk * units, rtol=1e-7)
    doc = _sequence(rec, tmp_path / "s", RS_DEPTH)
    assert doc["parameters"]["source"]["kind"] == "RealSense ROS 2 bag"
    assert doc["parameters"]["source"]["info_topic"] == RS_INFO
    assert _found(doc) == _found(json.loads((png_cli / "sequence.json").read_text()))
