"""A batch's names and paths never leave ``--out``: ``..``, ``.``, long names, symlinks, killed runs' parts."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from curvskel.io._atomic import PART_PREFIX
from curvskel.sequence.batch import analyze_files, batch_names
from curvskel.simulate import dented_sheet


@pytest.fixture(scope="module")
def sheet():
    return dented_sheet(size=(0.08, 0.08), rng=5).cloud.points


def test_names_come_from_absolute_paths_and_stay_inside(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "frames" / "sub").mkdir(parents=True)
    names = batch_names(
        ["frames/sub/..", ".", "/", "tasks.ply", "batch.json.ply", ".curvskel-tmp-x.ply"]
    )
    assert names == [
        "frames",
        tmp_path.name,
        "input",
        "tasks-input",
        "batch.json-input",
        "_curvskel-tmp-x",
    ]
    assert all(n not in ("", ".", "..") and "/" not in n for n in names)


def test_a_long_name_fits_with_its_record_and_stays_unique():
    a, b = "a" * 300 + "1.ply", "a" * 300 + "2.ply"
    names = batch_names([a, b], limit=255)
    assert names[0] != names[1] and all(len((n + ".json").encode()) <= 255 for n in names)
    assert batch_names(["é" * 200 + ".ply"], limit=255)[
        0
    ].encode()  # cut on a character, not inside one


def test_dot_dot_writes_inside_out_and_leaves_the_parent_alone(tmp_path, sheet, monkeypatch):
    root = tmp_path / "w"
    (root / "frames" / "sub").mkdir(parents=True)
    np.save(root / "frames" / "sub" / "f0.npy", sheet)
    np.save(root / "frames" / "f1.npy", sheet)
    monkeypatch.chdir(root / "frames" / "sub")
    out = root / "frames" / "sub" / "bout"
    (root / "frames" / "analysis.json").write_text("the user's, beside the frames")
    result = analyze_files(["../../frames/sub/..", "."], "bout", workers=0, radius=0.01)
    # `..` is the frames folder, a sequence of f1.npy (and sub/ is a folder, not a frame)
    assert [r["name"] for r in result.records] == ["frames", "sub"]
    assert (root / "frames" / "analysis.json").read_text() == "the user's, beside the frames"
    assert sorted(p.name for p in out.iterdir()) == [
        "batch.csv",
        "batch.json",
        "frames",
        "sub",
        "tasks",
    ]
    assert not (out / "sequence.json").exists()  # `.` went into bout/sub, not into bout itself


def test_a_tasks_symlink_is_replaced_not_followed(tmp_path, sheet):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "bout"
    out.mkdir()
    (out / "tasks").symlink_to(elsewhere)
    np.save(tmp_path / "scan.npy", sheet)
    (out / "scan").symlink_to(elsewhere)
    analyze_files([tmp_path / "scan.npy"], out, workers=0, radius=0.01)
    assert list(elsewhere.iterdir()) == []
    assert (out / "tasks").is_dir() and not (out / "tasks").is_symlink()
    assert (out / "scan" / "analysis.json").is_file() and not (out / "scan").is_symlink()


def test_a_long_stem_is_done_not_failed_and_resume_skips_it(tmp_path, sheet):
    stem = "s" * 240
    np.save(tmp_path / f"{stem}.npy", sheet)
    out = tmp_path / "bout"
    first = analyze_files([tmp_path / f"{stem}.npy"], out, workers=0, radius=0.01)
    (rec,) = first.records
    assert rec["status"] == "done", rec["error"]
    assert (out / rec["name"] / "analysis.json").is_file()
    again = analyze_files([tmp_path / f"{stem}.npy"], out, workers=0, radius=0.01, resume=True)
    assert again.records[0]["status"] == "skipped"


def test_a_killed_batchs_record_parts_are_removed(tmp_path, sheet):
    np.save(tmp_path / "scan.npy", sheet)
    out = tmp_path / "bout"
    (out / "tasks").mkdir(parents=True)
    parts = [out / f"{PART_PREFIX}abc.tmp", out / "tasks" / f"{PART_PREFIX}def.tmp"]
    for p in parts:
        p.write_text("half a record")
    analyze_files([tmp_path / "scan.npy"], out, workers=0, radius=0.01)
    assert not any(p.exists() for p in parts)
    assert json.loads((out / "tasks" / "scan.json").read_text())["status"] == "done"
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
    assert os.listdir(out / "tasks") == ["scan.json"]
