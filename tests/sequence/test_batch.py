"""``curvskel batch`` / :func:`curvskel.sequence.batch.analyze_files` against ``curvskel analyze`` run on each input alone.

One 2-worker LocalCluster (``dask_client`` in conftest) serves every test.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel.cli import main
from curvskel.io import write_ply
from curvskel.sequence.batch import analyze_files, batch_names
from curvskel.simulate import Bump, dented_sheet

distributed = pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")


@pytest.fixture(scope="module")
def client(dask_client):
    return dask_client


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Three clouds (PLY, NPY, and a PLY with two dents), a 3-frame sequence folder, and a broken file."""
    d = tmp_path_factory.mktemp("inputs")
    write_ply(d / "one.ply", dented_sheet(size=(0.12, 0.12), rng=1).cloud.points)
    np.save(d / "plain.npy", dented_sheet(size=(0.1, 0.1), rng=2).cloud.points)
    two = dented_sheet(
        [Bump((-0.04, 0.0), -0.010, (0.012, 0.012)), Bump((0.04, 0.0), 0.008, (0.012, 0.012))],
        size=(0.18, 0.12),
        rng=3,
    )
    write_ply(d / "two.ply", two.cloud.points)
    seq = d / "press"
    seq.mkdir()
    for i, depth in enumerate((-0.002, -0.006, -0.010)):
        scene = dented_sheet([Bump((0.0, 0.0), depth, (0.012, 0.012))], size=(0.1, 0.1), rng=10 + i)
        write_ply(seq / f"frame_{i:04d}.ply", scene.cloud.points)
    (d / "broken.ply").write_text("ply\nformat ascii 1.0\nelement vertex 5\n")
    return d


def _paths(d):
    return [d / "one.ply", d / "plain.npy", d / "broken.ply", d / "two.ply", d / "press"]


def _same_analysis(a, b):
    """analysis.json equal but for the stage timings and compile time; points.npz arrays bit for bit."""
    ja, jb = (json.loads((p / "analysis.json").read_text()) for p in (a, b))
    ja.pop("timings_s"), jb.pop("timings_s"), ja.pop("compile_s"), jb.pop("compile_s")
    assert ja == jb
    na, nb = np.load(a / "points.npz"), np.load(b / "points.npz")
    assert sorted(na.files) == sorted(nb.files)
    for key in na.files:
        assert np.array_equal(na[key], nb[key], equal_nan=True), key


def test_names_are_unique_and_readable():
    assert batch_names(["a/scan.ply", "b/other.pcd", "c/frames"]) == ["scan", "other", "frames"]
    assert batch_names(["scan.ply", "scan.pcd"]) == ["scan.ply", "scan.pcd"]
    assert batch_names(["a/scan.ply", "b/scan.ply"]) == ["scan.ply", "scan.ply-2"]


def test_batch_on_a_cluster_equals_analyze_on_each_alone(client, inputs, tmp_path):
    progress = []
    result = analyze_files(
        _paths(inputs),
        tmp_path / "batch",
        client=client,
        on_done=lambda n, total, r: progress.append((n, total, r["name"])),
    )
    assert [n for n, _, _ in progress] == [1, 2, 3, 4, 5] and {t for _, t, _ in progress} == {5}
    status = {r["name"]: r["status"] for r in result.records}
    assert status == {
        "one": "done",
        "plain": "done",
        "broken": "failed",
        "two": "done",
        "press": "done",
    }
    assert len({r["worker"] for r in result.records}) == 2  # both workers took tasks
    for name in ("one", "plain", "two"):
        src = next(p for p in _paths(inputs) if p.stem == name)
        assert main(["analyze", str(src), "--out", str(tmp_path / "alone" / name), "--quiet"]) == 0
        _same_analysis(tmp_path / "batch" / name, tmp_path / "alone" / name)
    assert (
        main(
            [
                "sequence",
                str(inputs / "press"),
                "--out",
                str(tmp_path / "alone" / "press"),
                "--quiet",
            ]
        )
        == 0
    )
    sa, sb = (
        json.loads((d / "press" / "sequence.json").read_text())
        for d in (tmp_path / "batch", tmp_path / "alone")
    )
    # the command line records every option with its default; the API call only the scale chosen
    oa, ob = sa["parameters"].pop("options"), sb["parameters"].pop("options")
    assert oa == {k: v for k, v in ob.items() if k == "radius"}
    sa.pop("compile_s"), sb.pop("compile_s")  # numba's compilation, where it happened: a timing
    assert sa == sb
    for i in range(3):
        _same_analysis(
            tmp_path / "batch" / "press" / "frames" / f"{i:04d}",
            tmp_path / "alone" / "press" / "frames" / f"{i:04d}",
        )

    broken = next(r for r in result.records if r["name"] == "broken")
    assert (
        broken["error"].startswith("'") and "broken.ply' is not a valid PLY file" in broken["error"]
    )
    assert "\n" not in broken["error"]

    table = pd.read_csv(tmp_path / "batch" / "batch.csv")
    n_defs = {
        n: len(json.loads((tmp_path / "alone" / n / "analysis.json").read_text())["deformations"])
        for n in ("one", "plain", "two")
    }
    n_seq = sum(f["n_deformations"] for f in sb["frames"])
    assert n_defs["two"] == 2
    assert len(table) == sum(n_defs.values()) + n_seq + 1  # + the failed input's row
    for col in (
        "depth_m",
        "area_m2",
        "volume_m3",
        "centroid_x_m",
        "critical_z_m",
        "mean_path_length_m",
    ):
        assert col in table.columns
    two = json.loads((tmp_path / "alone" / "two" / "analysis.json").read_text())["deformations"]
    rows = table[table["name"] == "two"].sort_values("deformation")
    # The numbers, not rounded
    assert rows["depth_m"].tolist() == [d["depth"]["value"] for d in two]
    assert table.loc[table["name"] == "broken", "status"].tolist() == ["failed"]
    doc = json.loads((tmp_path / "batch" / "batch.json").read_text())
    assert doc["n_failed"] == 1 and doc["parameters"]["curvskel_version"] == sa["curvskel_version"]


def test_resume_skips_what_was_done_with_the_same_parameters(inputs, tmp_path):
    paths = [inputs / "one.ply", inputs / "broken.ply"]
    first = analyze_files(paths, tmp_path, workers=0)
    before = (tmp_path / "one" / "analysis.json").stat().st_mtime_ns
    again = analyze_files(paths, tmp_path, workers=0, resume=True)
    # The failure is tried again
    assert [r["status"] for r in again.records] == [
        "skipped",
        "failed",
    ]
    assert (tmp_path / "one" / "analysis.json").stat().st_mtime_ns == before
    assert again.records[0]["rows"] == first.records[0]["rows"]
    assert len(pd.read_csv(tmp_path / "batch.csv")) == 2
    # Other parameters: redone
    other = analyze_files(paths, tmp_path, workers=0, resume=True, n_paths=6)
    assert [r["status"] for r in other.records] == ["done", "failed"]


def test_cli_batch_on_a_scheduler_address(client, inputs, tmp_path, capsys):
    out = tmp_path / "b"
    code = main(
        [
            "batch",
            str(inputs / "one.ply"),
            str(inputs / "broken.ply"),
            "--out",
            str(out),
            "--scheduler",
            client.scheduler.address,
        ]
    )
    captured = capsys.readouterr()
    assert code == 1  # an input failed; the others are done
    assert (
        "batch: 2/2 done" in captured.err
        and "2 input(s): 1 analysed, 0 skipped (done before), 1 failed" in captured.out
    )
    assert (out / "one" / "points.ply").is_file() and (out / "batch.csv").is_file()
    assert (
        main(
            [
                "batch",
                str(inputs / "one.ply"),
                "--out",
                str(out),
                "--resume",
                "--workers",
                "0",
                "--quiet",
            ]
        )
        == 0
    )


def test_cli_batch_refuses_workers_with_scheduler(inputs, tmp_path, capsys):
    assert (
        main(
            [
                "batch",
                str(inputs / "one.ply"),
                "--out",
                str(tmp_path),
                "--workers",
                "2",
                "--scheduler",
                "tcp://127.0.0.1:1",
            ]
        )
        == 2
    )
    assert capsys.readouterr().err.strip() == (
        "curvskel: error: give either --workers N (a local cluster) or "
        "--scheduler ADDRESS, not both"
    )
