"""``analyze_sequence(..., client=)`` and ``curvskel sequence --scheduler``: the serial run's results."""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel.cli import main
from curvskel.io import write_ply
from curvskel.sequence import analyze_sequence
from curvskel.simulate import Bump, dented_sheet

pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def press(tmp_path_factory):
    """Five frames of a dent deepening from 0 to 10 mm on a 10 x 10 cm sheet (new noise each frame)."""
    d = tmp_path_factory.mktemp("press")
    for i, depth in enumerate((0.0, -0.0025, -0.005, -0.0075, -0.010)):
        bumps = [Bump((0.0, 0.0), depth, (0.012, 0.012))] if depth else []
        write_ply(
            d / f"frame_{i:04d}.ply", dented_sheet(bumps, size=(0.1, 0.1), rng=20 + i).cloud.points
        )
    return d


def test_frames_as_tasks_equal_the_serial_run(dask_client, press):
    serial = analyze_sequence(press, reference="first", keep_analyses=True)
    seen = []
    parallel = analyze_sequence(
        press,
        reference="first",
        keep_analyses=True,
        client=dask_client,
        on_frame=lambda i, *rest: seen.append(i),
    )
    assert seen == [0, 1, 2, 3, 4]  # on_frame in frame order, on this process
    a, b = serial.to_dict(), parallel.to_dict()
    a.pop("compile_s"), b.pop("compile_s")  # numba's compilation, where it happened: a timing
    assert a == b
    assert serial.onset is not None and len(serial.tracks) >= 1
    for a, b in zip(serial.analyses, parallel.analyses, strict=True):
        for x, y in (
            (a.curvature.curvature, b.curvature.curvature),
            (a.region, b.region),
            (a.displacement, b.displacement),
            (a.height, b.height),
        ):
            assert np.array_equal(x, y, equal_nan=True)
        assert a.thresholds == b.thresholds and a.parameters == b.parameters


def test_cli_sequence_on_a_scheduler_writes_the_serial_files(dask_client, press, tmp_path):
    assert main(["sequence", str(press), "--out", str(tmp_path / "serial"), "--quiet"]) == 0
    assert (
        main(
            [
                "sequence",
                str(press),
                "--out",
                str(tmp_path / "tasks"),
                "--quiet",
                "--scheduler",
                dask_client.scheduler.address,
            ]
        )
        == 0
    )
    a, b = (json.loads((tmp_path / d / "sequence.json").read_text()) for d in ("serial", "tasks"))
    assert a == b
    assert (tmp_path / "serial" / "sequence.csv").read_text() == (
        tmp_path / "tasks" / "sequence.csv"
    ).read_text()
    for i in range(5):
        na, nb = (
            np.load(tmp_path / d / "frames" / f"{i:04d}" / "points.npz")
            for d in ("serial", "tasks")
        )
        assert all(np.array_equal(na[k], nb[k], equal_nan=True) for k in na.files)


def test_cli_sequence_refuses_workers_with_scheduler(press, tmp_path, capsys):
    assert (
        main(
            [
                "sequence",
                str(press),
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
    assert (
        "give either --workers N (a local cluster) or --scheduler ADDRESS, not both"
        in capsys.readouterr().err
    )


def test_an_unreadable_frame_is_skipped_on_a_scheduler_as_in_the_serial_run(
    dask_client, press, tmp_path
):
    """A truncated frame among the tasks: listed with its error, the other frames the serial run's."""
    import shutil

    d = tmp_path / "frames"
    shutil.copytree(press, d)
    (d / "frame_0002.ply").write_bytes((press / "frame_0002.ply").read_bytes()[:300])
    assert main(["sequence", str(d), "--out", str(tmp_path / "serial"), "--quiet"]) == 0
    assert (
        main(
            [
                "sequence",
                str(d),
                "--out",
                str(tmp_path / "tasks"),
                "--quiet",
                "--scheduler",
                dask_client.scheduler.address,
            ]
        )
        == 0
    )
    a, b = (json.loads((tmp_path / r / "sequence.json").read_text()) for r in ("serial", "tasks"))
    assert a == b
    assert [s["index"] for s in a["skipped"]] == [2] and "frame_0002.ply" in a["skipped"][0][
        "label"
    ]
    assert sorted(p.name for p in (tmp_path / "tasks" / "frames").iterdir()) == [
        "0000",
        "0001",
        "0003",
        "0004",
    ]


def _worker_blas():
    import os

    from curvskel._threads import threads_record

    return os.environ.get("OPENBLAS_NUM_THREADS"), threads_record()["blas_threads"]


def test_a_dask_worker_records_blas_on_one_thread(dask_client):
    """Dask starts its workers with OPENBLAS_NUM_THREADS=1; the record said "user" (issue 30)."""
    for env, recorded in dask_client.run(_worker_blas).values():
        assert recorded == (1 if env in (None, "1") else int(env))
