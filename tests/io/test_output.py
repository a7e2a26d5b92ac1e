"""Result folders (whole or absent, replaced whole, resumable sequences), the PLY contract, lean frames, the terminal."""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from curvskel import PointCloud, __version__
from curvskel.cli import main
from curvskel.io import read_ply, write_ply
from curvskel.io._atomic import TMP_PREFIX
from curvskel.io.output import LEAN_LENGTH_TOLERANCE, SEQUENCE_CSV_DTYPES
from curvskel.simulate import Bump, dented_sheet

DEPTHS = [0.0, 0.0, -0.008, -0.012, -0.006, 0.0]


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    for i, depth in enumerate(DEPTHS):
        bumps = [Bump((0.0, 0.0), depth, (0.015, 0.015))] if depth else []
        scene = dented_sheet(bumps, size=(0.1, 0.1), noise=0.0003, jitter=0.0, rng=40 + i)
        write_ply(folder / f"f{i}.ply", scene.cloud.points)
    return folder


@pytest.fixture(scope="module")
def xyz(tmp_path_factory):
    path = tmp_path_factory.mktemp("in") / "sheet.xyz"
    np.savetxt(path, dented_sheet(size=(0.1, 0.1), rng=3).cloud.points)
    return path


def _stages(out: Path) -> list[Path]:
    return [p for p in out.iterdir() if p.name.startswith(TMP_PREFIX)]


# --- whole or absent ---------------------------------------------------------------------------


def test_dead_runs_staging_is_removed_once_superseded(tmp_path, xyz, capsys):
    out = tmp_path / "r"
    dead = out / f"{TMP_PREFIX}999999999-abc"  # an older version's name, no lock held
    # Its pid is alive now, but no lock is held
    reused = out / f"{TMP_PREFIX}host-{os.getppid()}-def"
    for p in (dead, reused):
        p.mkdir(parents=True)
        (p / "points.npz").write_bytes(b"half")
    assert main(["analyze", str(xyz), "--radius", "0.01", "--out", str(out)]) == 0
    assert not dead.exists() and not reused.exists()
    err = capsys.readouterr().err
    assert f"removed {dead}, left by an interrupted run" in err and f"removed {reused}" in err
    assert {p.name for p in out.iterdir()} == {
        "analysis.json",
        "points.npz",
        "points.ply",
        "deformations.geojson",
        "outlines.csv",
    }


def test_a_new_result_replaces_the_whole_earlier_one_and_says_so(tmp_path, xyz, capsys):
    out = tmp_path / "r"
    (out / "frames" / "0000").mkdir(parents=True)
    for name in ("analysis.json", "report.html", "sequence.json", "sequence.csv"):
        (out / name).write_text("old")
    (out / "notes.txt").write_text("the user's")
    assert main(["analyze", str(xyz), "--radius", "0.01", "--up", "0,0,1", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "replaced the earlier result in" in err and "report.html" in err
    # no stale report.html or sequence beside the new result; the user's own file is left alone
    assert sorted(p.name for p in out.iterdir()) == [
        "analysis.json",
        "deformations.geojson",
        "notes.txt",
        "outlines.csv",
        "points.npz",
        "points.ply",
    ]
    assert json.loads((out / "analysis.json").read_text())["curvskel_version"]
    (out / "report.html").write_text("old")
    assert (
        main(
            ["analyze", str(xyz), "--radius", "0.01", "--up", "0,0,1", "--out", str(out), "--quiet"]
        )
        == 0
    )
    assert capsys.readouterr().err == "" and not (out / "report.html").exists()


def test_sequence_refuses_to_replace_its_own_input(tmp_path, frames_dir, capsys):
    out = tmp_path / "r"
    shutil.copytree(frames_dir, out / "frames")
    assert main(["sequence", str(out / "frames" / "*.ply"), "--out", str(out)]) == 2
    assert "would replace the input" in capsys.readouterr().err
    assert len(list((out / "frames").iterdir())) == len(DEPTHS)


def _killed_after_first_frame(args: list[str], out: Path) -> None:
    """Run the CLI in a subprocess and SIGKILL it once its first frame is done."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "curvskel.cli", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            journals = list(out.glob(f"{TMP_PREFIX}*/frames.jsonl")) if out.is_dir() else []
            if journals and journals[0].read_text().count("\n") >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def test_killed_sequence_leaves_nothing_then_resumes_or_restarts(tmp_path, frames_dir, capsys):
    out = tmp_path / "r"
    args = [
        "sequence",
        str(frames_dir),
        "--out",
        str(out),
        "--reference",
        "first",
        "--radius",
        "0.006",
    ]
    _killed_after_first_frame(args, out)
    (stage,) = _stages(out)
    # Nothing moved in
    assert sorted(p.name for p in out.iterdir()) == sorted([".curvskel.lock", stage.name])
    # --resume refuses other parameters, naming the one that differs
    assert main([*args[:-1], "0.008", "--resume", "--quiet"]) == 2
    assert "options.radius = 0.006, this one 0.008" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    assert "resuming: " in capsys.readouterr().err
    resumed = json.loads((out / "sequence.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == ["frames", "sequence.csv", "sequence.json"]

    # the same run uninterrupted gives the same result, frame by frame
    whole = tmp_path / "whole"
    assert main([*args[:3], str(whole), *args[4:], "--quiet"]) == 0
    expected = json.loads((whole / "sequence.json").read_text())
    for doc in (resumed, expected):
        doc["parameters"]["source"]["acquisition"] = None
    assert resumed["frames"] == expected["frames"] and resumed["tracks"] == expected["tracks"]
    assert (
        resumed["events"] == expected["events"] and resumed["parameters"] == expected["parameters"]
    )
    for i in range(len(DEPTHS)):
        a, b = (np.load(d / "frames" / f"{i:04d}" / "points.npz") for d in (out, whole))
        np.testing.assert_array_equal(a["region"], b["region"])
        np.testing.assert_array_equal(a["curvature"], b["curvature"])

    # killed again, and run without --resume: the next run removes the leftovers and starts over
    _killed_after_first_frame(args, out)
    # The earlier result is whole
    assert len(_stages(out)) == 1 and (out / "sequence.json").is_file()
    assert main([*args]) == 0
    assert "left by an interrupted run" in capsys.readouterr().err
    assert _stages(out) == []


def test_unreadable_frame_is_skipped_and_listed(tmp_path, frames_dir, capsys):
    folder = tmp_path / "frames"
    shutil.copytree(frames_dir, folder)
    (folder / "f3.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 99\n")
    out = tmp_path / "r"
    assert main(["sequence", str(folder), "--out", str(out), "--radius", "0.006"]) == 0
    captured = capsys.readouterr()
    (line,) = [x for x in captured.err.splitlines() if "warning" in x]
    assert line.startswith("curvskel: warning: frame 3 (f3.ply) skipped: ")
    doc = json.loads((out / "sequence.json").read_text())
    assert (
        doc["n_skipped"] == 1
        and doc["skipped"][0]["index"] == 3
        and "f3.ply" in doc["skipped"][0]["error"]
    )
    assert [f["index"] for f in doc["frames"]] == [0, 1, 2, 4, 5]
    assert sorted(p.name for p in (out / "frames").iterdir()) == [
        "0000",
        "0001",
        "0002",
        "0004",
        "0005",
    ]
    assert "(1 unreadable, skipped)" in captured.out


# --- lean frames and the CSV -------------------------------------------------------------------


def test_sequence_frames_are_lean_and_csv_has_units_and_integers(tmp_path, frames_dir, capsys):
    out = tmp_path / "r"
    assert (
        main(
            [
                "sequence",
                str(frames_dir),
                "--out",
                str(out),
                "--reference",
                "first",
                "--radius",
                "0.006",
                "--json",
            ]
        )
        == 0
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["n_frames"] == len(DEPTHS) and "deformations" not in summary["frames"][0]
    frame = out / "frames" / "0003"
    # No PLY without --ply
    assert sorted(p.name for p in frame.iterdir()) == [
        "analysis.json",
        "points.npz",
    ]
    arrays = np.load(frame / "points.npz")
    for name in ("points", "curvature", "normals", "eigenvalues", "height", "displacement"):
        assert arrays[name].dtype == np.float32, name
    # float32 is exact to the tolerance: compare with the source frame's float64 coordinates
    source = read_ply(frames_dir / "f3.ply").points
    reach = json.loads((frame / "analysis.json").read_text())["parameters"]["neighborhood"]["reach"]
    assert np.abs(arrays["points"] - source).max() <= LEAN_LENGTH_TOLERANCE * reach

    with open(out / "sequence.csv", newline="") as fh:
        reader = csv.DictReader(fh)
        rows = list(reader)
    assert {
        "stamp_s",
        "depth_m",
        "area_m2",
        "volume_m3",
        "centroid_x_m",
        "displacement_rms_m",
    } <= set(reader.fieldnames)
    for column, kind in SEQUENCE_CSV_DTYPES.items():
        if kind == "Int64":
            assert all(r[column] == "" or r[column].lstrip("-").isdigit() for r in rows), column
    assert any(r["track"] == "" for r in rows) and any(r["track"] == "0" for r in rows)
    again = tmp_path / "with_ply"
    assert (
        main(
            [
                "sequence",
                str(frames_dir),
                "--out",
                str(again),
                "--radius",
                "0.006",
                "--ply",
                "--quiet",
            ]
        )
        == 0
    )
    assert (again / "frames" / "0003" / "points.ply").is_file()

    pd = pytest.importorskip("pandas")
    doc = json.loads((out / "sequence.json").read_text())
    table = pd.read_csv(out / "sequence.csv", dtype=doc["csv_dtypes"])
    assert str(table["track"].dtype) == "Int64" and table["track"].isna().any()


# --- points.ply: CloudCompare's fields, no invalid points, input fields kept ---------------------


def _organized_with_label(tmp_path):
    scene = dented_sheet(
        [Bump((0.0, 0.0), -0.01, (0.015, 0.015))], size=(0.1, 0.1), jitter=0.0, noise=0.0003, rng=5
    )
    side = int(round(np.sqrt(scene.cloud.n_points)))
    grid = scene.cloud.points.reshape(side, side, 3).copy()
    grid[:3] = np.nan  # three rows of invalid pixels
    label = np.arange(side * side, dtype=np.int32) % 7
    cloud = PointCloud.from_grid(grid, fields={"label": label})
    from curvskel import analyze
    from curvskel.io.output import write_results

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze(cloud, radius=0.006)
    out = tmp_path / "r"
    write_results(result, out)
    return cloud, out


def test_ply_holds_valid_points_only_with_our_and_the_inputs_fields(tmp_path):
    cloud, out = _organized_with_label(tmp_path)
    ply = read_ply(out / "points.ply")
    arrays = np.load(out / "points.npz")
    assert ply.n_points == cloud.n_valid < cloud.n_points
    assert np.isfinite(ply.points).all() and not (ply.points == 0).all(axis=1).any()
    index = ply.fields["scalar_index"]
    np.testing.assert_array_equal(index, np.flatnonzero(cloud.valid))
    np.testing.assert_array_equal(ply.points, cloud.points[index])
    np.testing.assert_array_equal(ply.fields["scalar_label"], cloud.fields["label"][index])
    np.testing.assert_array_equal(ply.fields["scalar_region"], arrays["region"][index])
    np.testing.assert_array_equal(ply.fields["nx"], arrays["normals"][index, 0])


CLOUDCOMPARE = shutil.which("CloudCompare") or shutil.which("cloudcompare")


@pytest.mark.skipif(
    CLOUDCOMPARE is None, reason="CloudCompare is not installed (apt-get install cloudcompare)"
)
def test_cloudcompare_loads_every_field(tmp_path):
    cloud, out = _organized_with_label(tmp_path)
    asc = tmp_path / "export.asc"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    subprocess.run(
        [
            CLOUDCOMPARE,
            "-SILENT",
            "-AUTO_SAVE",
            "OFF",
            "-O",
            str(out / "points.ply"),
            "-C_EXPORT_FMT",
            "ASC",
            "-ADD_HEADER",
            "-SAVE_CLOUDS",
            "FILE",
            str(asc),
        ],
        check=True,
        env=env,
        capture_output=True,
        timeout=120,
    )
    header = asc.read_text().splitlines()[0].lstrip("/").split()
    for name in (
        "X",
        "Y",
        "Z",
        "Nx",
        "Ny",
        "Nz",
        "curvature",
        "level",
        "region",
        "boundary",
        "height",
        "index",
        "label",
    ):
        assert name in header, (name, header)
    table = np.loadtxt(asc, comments="//")
    assert len(table) == cloud.n_valid
    assert not (table[:, :3] == 0).all(axis=1).any()  # no invalid pixel at the origin
    arrays = np.load(out / "points.npz")
    col = {name: table[:, header.index(name)] for name in header}
    index = col["index"].astype(int)
    np.testing.assert_array_equal(col["region"], arrays["region"][index])
    np.testing.assert_array_equal(col["label"], cloud.fields["label"][index])
    np.testing.assert_allclose(col["curvature"], arrays["curvature"][index], rtol=1e-5, atol=1e-9)


# --- the terminal ------------------------------------------------------------------------------


def test_warnings_are_one_line_and_quiet_silences_them(xyz, monkeypatch, capsys):
    import curvskel.core.pipeline

    real = curvskel.core.pipeline.analyze

    def warns(*args, **kwargs):
        warnings.warn("something looks odd\nover two lines", UserWarning, stacklevel=2)
        return real(*args, **kwargs)

    monkeypatch.setattr(curvskel.core.pipeline, "analyze", warns)
    assert main(["analyze", str(xyz), "--radius", "0.01", "--up", "0,0,1"]) == 0
    err = capsys.readouterr().err
    assert err.splitlines() == ["curvskel: warning: something looks odd over two lines"]
    assert main(["analyze", str(xyz), "--radius", "0.01", "--up", "0,0,1", "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert (
        main(["analyze", str(xyz), "--radius", "0.01", "--up", "0,0,1", "--verbose", "--json"]) == 0
    )
    assert "curvskel: analysed " in capsys.readouterr().err


def test_version_loads_neither_numba_nor_scipy():
    code = (
        "import sys; from curvskel.cli import main; rc = main(['--version']); "
        "print(rc, [m for m in ('numba', 'scipy', 'numpy') if m in sys.modules])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.splitlines() == [f"curvskel, version {__version__}", "0 []"]


class _Tty:
    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, s):
        self.text += s

    def flush(self):
        pass


def test_progress_on_a_terminal_only(monkeypatch, frames_dir, tmp_path, capsys):
    import curvskel._terminal as term

    monkeypatch.setattr(term, "PROGRESS_DELAY_S", 0.0)
    tty = _Tty()
    with term.Progress(10, stream=tty) as p:
        p.set("analysing frames", 0)
        time.sleep(0.01)
        p.set(done=3)
    assert "analysing frames · 3/10 frames (30%)" in tty.text and "left" in tty.text
    assert tty.text.endswith("\r\x1b[K")  # the line is cleared at the end
    # stderr is not a terminal here: not a character of progress
    assert (
        main(["sequence", str(frames_dir), "--out", str(tmp_path / "r"), "--radius", "0.006"]) == 0
    )
    err = capsys.readouterr().err
    assert err == "" and "\r" not in err


def test_sweep_json_and_units(tmp_path, xyz, capsys):
    out = tmp_path / "s"
    assert (
        main(
            [
                "sweep",
                str(xyz),
                "--radii",
                "0.008,0.012",
                "--out",
                str(out),
                "--units",
                "mm",
                "--json",
            ]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc["units"] == "mm" and [r["radius"] for r in doc["sweep"]] == [0.008, 0.012]
    header = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert "radius_mm" in header and "total_area_mm2" in header
