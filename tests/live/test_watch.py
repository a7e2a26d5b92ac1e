"""curvskel watch in real subprocesses: a folder being filled, a bag replayed, Ctrl-C, kill -9."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
from live_press import write_press

from curvskel.sequence import analyze_sequence
from curvskel.simulate import Trajectory

OPTS = ["--reference", "first:2", "--window", "auto"]
#: Header stamp of frame i: T0 + i / 30 s.
T0_NS, PERIOD_NS = 1_700_000_000_000_000_000, 33_333_333


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


def _interruptible():  # a child of a background job starts with SIGINT ignored: give it Ctrl-C back
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _watch(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "-m", "curvskel.cli", "watch", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=_env(),
        preexec_fn=_interruptible,
        **kw,
    )


@pytest.fixture(scope="module")
def press(tmp_path_factory):
    traj = Trajectory(n_frames=10, approach=2, press=4, hold=2, release=2, max_depth=0.008)
    scene = tmp_path_factory.mktemp("scene")
    sim = write_press(scene, traj)
    files = sorted(scene.glob("frame_*.pcd"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        offline = analyze_sequence(files, reference="first:2", window="auto")
    assert offline.onset is not None and sum(f.n_deformations > 0 for f in offline.frames) >= 3
    return {"files": files, "offline": offline, "grids": [f.cloud.grid for f in sim.frames]}


def _land(files, folder, pause=0.05):
    """Each file written under a hidden name, then renamed: it lands whole."""
    for f in files:
        tmp = folder / f".{f.name}.part"
        shutil.copyfile(f, tmp)
        os.replace(tmp, folder / f.name)
        time.sleep(pause)


def _same_as_offline(out, press):
    offline = press["offline"]
    doc = json.loads((out / "sequence.json").read_text())
    assert [f["deformations"] for f in doc["frames"]] == [f.deformations for f in offline.frames]
    written = (
        sorted(int(p.name) for p in (out / "frames").iterdir()) if (out / "frames").exists() else []
    )
    # Lean: only where a deformation is
    assert written == [f.index for f in offline.frames if f.n_deformations]
    for i in (
        written
    ):  # the per-point arrays only at the deformations' points, with their rows in the frame
        folder = out / "frames" / f"{i:04d}"
        assert {p.name for p in folder.iterdir()} == {"analysis.json", "deformation_points.npz"}
        z = np.load(folder / "deformation_points.npz")
        assert z["n_points"] == 120 * 160 and tuple(z["shape"]) == (120, 160)
        assert np.all((z["region"] >= 0) | z["boundary"])
        n = sum(d["n_points"] for d in offline.frames[i].deformations)
        assert n <= z["index"].size < 120 * 160 // 4
        assert np.allclose(z["points"], press["grids"][i].reshape(-1, 3)[z["index"]], atol=1e-6)
    lines = (out / "frames.jsonl").read_text().splitlines()
    assert [json.loads(line)["index"] for line in lines] == list(range(len(offline.frames)))
    return doc


def test_a_folder_being_filled(press, tmp_path):
    folder, out = tmp_path / "incoming", tmp_path / "out"
    folder.mkdir()
    proc = _watch(folder, *OPTS, "--idle-exit", 4, "--out", out)
    _land(press["files"], folder)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    offline = press["offline"]
    events = [
        line for line in stdout.splitlines() if "contact" in line and line.startswith("frame")
    ]
    assert events and events[0].startswith(f"frame {offline.onset} (frame_{offline.onset:04d}.pcd)")
    assert "contact onset" in events[0] and "decided 1 frame(s) later" in events[0]
    assert f"{len(offline.frames)} frame(s) watched" in stdout
    doc = _same_as_offline(out, press)
    assert [e["frame"] for e in doc["parameters"]["live_events"] if e["kind"] == "onset"][
        0
    ] == offline.onset


def _pointcloud2_bag(path, grids):
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    Field, Cloud = ts.types["sensor_msgs/msg/PointField"], ts.types["sensor_msgs/msg/PointCloud2"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9) as writer:
        conn = writer.add_connection(
            "/camera/depth/points", "sensor_msgs/msg/PointCloud2", typestore=ts
        )
        for i, grid in enumerate(grids):
            h, w = grid.shape[:2]
            t = T0_NS + i * PERIOD_NS
            xyz = np.ascontiguousarray(grid.reshape(-1, 3), dtype="<f4")
            msg = Cloud(
                header=Header(
                    stamp=Time(sec=t // 10**9, nanosec=t % 10**9),
                    frame_id="camera_depth_optical_frame",
                ),
                height=h,
                width=w,
                is_bigendian=False,
                point_step=12,
                row_step=12 * w,
                is_dense=False,
                fields=[
                    Field(name=c, offset=4 * j, datatype=7, count=1) for j, c in enumerate("xyz")
                ],
                data=xyz.view(np.uint8).reshape(-1),
            )
            writer.write(conn, t, ts.serialize_cdr(msg, "sensor_msgs/msg/PointCloud2"))
    return path


def test_a_bag_replayed_in_real_time(press, tmp_path):
    pytest.importorskip("rosbags")
    bag = _pointcloud2_bag(tmp_path / "bag", press["grids"])
    out = tmp_path / "out"
    t0 = time.monotonic()
    results = tmp_path / "results_bag"
    proc = _watch(
        bag,
        "--topic",
        "/camera/depth/points",
        *OPTS,
        "--realtime",
        "--out",
        out,
        "--ros-out",
        results,
    )
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    # Paced by the record times
    assert time.monotonic() - t0 >= (len(press["grids"]) - 1) * PERIOD_NS / 1e9
    offline = press["offline"]
    doc = _same_as_offline(out, press)
    stamps = [f["stamp"] for f in doc["frames"]]
    assert stamps == pytest.approx([(T0_NS + i * PERIOD_NS) / 1e9 for i in range(len(stamps))])
    onset_line = next(line for line in stdout.splitlines() if "contact onset" in line)
    assert onset_line.startswith(f"frame {offline.onset} (/camera/depth/points#{offline.onset}, t=")
    _results_bag_read_back(results, doc, offline)


def _results_bag_read_back(results, doc, offline):
    """The --ros-out bag, read with rosbags: per analysed frame a MarkerArray and a String, at the input's stamps."""
    from rosbags.highlevel import AnyReader

    with AnyReader([results]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            "/curvskel/markers": "visualization_msgs/msg/MarkerArray",
            "/curvskel/frame": "std_msgs/msg/String",
        }
        got = {"/curvskel/markers": [], "/curvskel/frame": []}
        for conn, t, raw in reader.messages():
            got[conn.topic].append((t, reader.deserialize(raw, conn.msgtype)))
    analysed = doc["frames"][1:]  # the first frame only gathered the reference (first:2)
    for topic in got:
        assert [t for t, _ in got[topic]] == [T0_NS + f["index"] * PERIOD_NS for f in analysed]
    for (_, text), f in zip(got["/curvskel/frame"], analysed, strict=True):
        assert json.loads(text.data)["deformations"] == f["deformations"]
    for (_, arr), f in zip(got["/curvskel/markers"], analysed, strict=True):
        assert arr.markers[0].action == 3  # DELETEALL: the previous frame's markers go
        outlines = [m for m in arr.markers if m.ns == "outline"]
        paths = [m for m in arr.markers if m.ns == "paths"]
        tracks = sorted(d["track"] for d in f["deformations"])
        assert (
            sorted({m.id // 1000 for m in outlines}) == tracks
            and sorted(m.id for m in paths) == tracks
        )
        for m in outlines:
            assert (
                m.type == 4
                and m.header.frame_id == "camera_depth_optical_frame"
                and len(m.points) >= 4
            )
            xyz = np.array([[p.x, p.y, p.z] for p in m.points])
            assert np.allclose(xyz[0], xyz[-1])  # closed
            # On the sheet, 0.3 m from the camera
            assert np.all((xyz[:, 2] > 0.2) & (xyz[:, 2] < 0.4))
        assert all(
            m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == T0_NS + f["index"] * PERIOD_NS
            for m in arr.markers
        )
    assert any(f["deformations"] for f in analysed)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_ends_cleanly(press, tmp_path, sig):
    folder, out = tmp_path / "incoming", tmp_path / "out"
    folder.mkdir()
    proc = _watch(folder, *OPTS, "--out", out)  # no end condition: runs until Ctrl-C
    _land(press["files"][:6], folder)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:  # until the 6 frames are in the journal
        journal = out / "frames.jsonl"
        if journal.exists() and len(journal.read_text().splitlines()) == 6:
            break
        time.sleep(0.2)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 0, stderr
    assert "6 frame(s) watched (stopped)" in stdout
    doc = json.loads((out / "sequence.json").read_text())
    assert [f["deformations"] for f in doc["frames"]] == [
        f.deformations for f in press["offline"].frames[:6]
    ]
    assert not [p for p in out.rglob(".curvskel-*")]  # no staging left behind


def test_a_kill_keeps_what_was_recorded(press, tmp_path):
    folder, out = tmp_path / "incoming", tmp_path / "out"
    folder.mkdir()
    proc = _watch(folder, *OPTS, "--out", out, "--checkpoint", 0)  # checkpoint at every frame
    _land(press["files"][:7], folder)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        if (out / "frames.jsonl").exists() and len(
            (out / "frames.jsonl").read_text().splitlines()
        ) >= 5:
            break
        time.sleep(0.1)
    proc.kill()  # kill -9: no clean-up at all
    proc.communicate(timeout=60)
    doc = json.loads((out / "sequence.json").read_text())  # whole, never a part
    n = len(doc["frames"])
    assert n >= 4
    assert [f["deformations"] for f in doc["frames"]] == [
        f.deformations for f in press["offline"].frames[:n]
    ]
    folders = [d for d in (out / "frames").iterdir() if not d.name.startswith(".")]
    assert folders  # frames 2.. have a deformation
    for d in folders:  # each whole (a frame being written when killed is a hidden part folder)
        assert json.loads((d / "analysis.json").read_text())["n_deformations"] >= 1
        assert np.load(d / "deformation_points.npz")["index"].size > 0


def test_usage_errors_are_one_line(tmp_path):
    proc = _watch(tmp_path / "missing", "--idle-exit", 1)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "is not a folder" in stderr and "Traceback" not in stderr
    proc = _watch(tmp_path, "--realtime")
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 2 and "apply to bags" in stderr


def _gate_records(out):
    return [
        json.loads(p.read_text())["parameters"]["change"]["gate"]
        for p in sorted((out / "frames").glob("*/analysis.json"))
    ]


def test_no_gate_analyses_every_frame_whole(press, tmp_path):
    """`--no-gate` on `sequence` and `watch`: the same deformations as with the gate, every frame
    recorded as analysed whole (``gate=False``); the default gates (its idle frames applied)."""
    folder = press["files"][0].parent
    runs = {}
    for name, extra in (("gated", []), ("whole", ["--no-gate"])):
        out = tmp_path / name
        proc = subprocess.run(
            [sys.executable, "-m", "curvskel.cli", "sequence", str(folder / "frame_*.pcd")]
            + OPTS
            + ["--out", str(out), "--quiet", *extra],
            capture_output=True,
            text=True,
            env=_env(),
            timeout=300,
        )
        assert proc.returncode == 0, proc.stderr
        runs[name] = out
    docs = {k: json.loads((v / "sequence.json").read_text()) for k, v in runs.items()}
    assert [f["deformations"] for f in docs["whole"]["frames"]] == [
        f["deformations"] for f in docs["gated"]["frames"]
    ]
    assert docs["whole"]["parameters"]["options"]["gate"] is False
    whole = _gate_records(runs["whole"])
    assert whole and all(g == {"applied": False, "why": "gate=False"} for g in whole)
    assert any(g["applied"] for g in _gate_records(runs["gated"]))
    # watch: the monitor's options say it, and its frames are analysed whole too
    incoming, out = tmp_path / "incoming", tmp_path / "watched"
    incoming.mkdir()
    proc = _watch(incoming, *OPTS, "--idle-exit", 4, "--out", out, "--full", "--no-gate")
    _land(press["files"], incoming)
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    watched = _gate_records(out)
    assert watched and all(g == {"applied": False, "why": "gate=False"} for g in watched)
