"""A sequence run under faults: killed at every step of its commit, a full disk, frames replaced before --resume."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import curvskel.sequence._analyze as seqmod
import curvskel.sequence._run as runmod
from curvskel.cli import main
from curvskel.io import write_ply
from curvskel.io._atomic import COMMIT_FILE, TMP_PREFIX, StagedResult
from curvskel.simulate import Bump, dented_sheet

DEPTHS = [0.0, -0.006, -0.010, -0.004]
MUTATING = (
    "replace",
    "rename",
    "mkdir",
    "rmdir",
    "unlink",
    "chmod",
    "fsync",
    "ftruncate",
    "write",
    "open",
)


@pytest.fixture(scope="module")
def frames_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("frames")
    for i, depth in enumerate(DEPTHS):
        bumps = [Bump((0.0, 0.0), depth, (0.015, 0.015))] if depth else []
        scene = dented_sheet(bumps, size=(0.08, 0.08), noise=0.0003, jitter=0.0, rng=60 + i)
        write_ply(folder / f"f{i}.ply", scene.cloud.points)
    return folder


def _args(frames: Path, out: Path) -> list[str]:
    return ["sequence", str(frames), "--out", str(out), "--radius", "0.006", "--quiet"]


def _result(out: Path) -> dict:
    """What a whole sequence result in ``out`` says, frame folders included (raises when not whole)."""
    doc = json.loads((out / "sequence.json").read_text())
    doc["parameters"]["source"]["acquisition"] = None
    regions = []
    for f in doc["frames"]:
        with np.load(out / "frames" / f"{f['index']:04d}" / "points.npz") as z:
            regions.append(z["region"].tolist())
    return {
        "frames": doc["frames"],
        "tracks": doc["tracks"],
        "events": doc["events"],
        "parameters": doc["parameters"],
        "regions": regions,
        "csv": (out / "sequence.csv").read_text(),
    }


@pytest.fixture(scope="module")
def uninterrupted(frames_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "r"
    assert main(_args(frames_dir, out)) == 0
    return _result(out)


def _snapshots_of_commit(monkeypatch, tmp_path: Path, out: Path) -> list[Path]:
    """Copy ``out`` after each mutating os call of the staging's commit: each copy is the disk as a
    SIGKILL right after that call would leave it."""
    snaps: list[Path] = []
    state = {"on": False}

    def counted(real):
        def call(*args, **kwargs):
            result = real(*args, **kwargs)
            if state["on"]:
                state["on"] = False  # the copy's own calls are not the commit's
                try:
                    snap = tmp_path / f"kill{len(snaps) + 1:03d}"
                    shutil.copytree(out, snap, symlinks=True)
                    snaps.append(snap)
                finally:
                    state["on"] = True
            return result

        return call

    for name in MUTATING:
        monkeypatch.setattr(os, name, counted(getattr(os, name)))
    real_commit = StagedResult.commit

    def commit(self):
        state["on"] = True
        try:
            return real_commit(self)
        finally:
            state["on"] = False

    monkeypatch.setattr(StagedResult, "commit", commit)
    return snaps


@pytest.mark.parametrize("earlier", [False, True], ids=["empty", "earlier-result"])
def test_killed_at_every_step_of_the_commit_then_resume_gives_the_uninterrupted_result(
    tmp_path, frames_dir, uninterrupted, monkeypatch, capsys, earlier
):
    out = tmp_path / "r"
    if earlier:  # a whole earlier result of other options in the folder
        assert main([*_args(frames_dir, out)[:-2], "0.008", "--quiet"]) == 0
        before = _result(out)
    with monkeypatch.context() as m:
        snaps = _snapshots_of_commit(m, tmp_path, out)
        assert main(_args(frames_dir, out)) == 0
    assert _result(out) == uninterrupted and len(snaps) > 10
    resumed = finished = 0
    for snap in snaps:
        staging = [p for p in snap.iterdir() if p.name.startswith(TMP_PREFIX)]
        planned = any((p / COMMIT_FILE).exists() for p in staging)
        unfinished = bool(staging) and not planned
        if (
            unfinished
        ):  # killed before the plan: the earlier result (or none) is whole in the folder
            assert (_result(snap) == before) if earlier else not (snap / "sequence.json").exists()
        code = main([*_args(frames_dir, snap), "--resume"])
        err = capsys.readouterr().err
        if unfinished:  # the frames are all in the journal: the resume only commits
            assert code == 0, err
            resumed += 1
        elif planned:  # the commit is finished by the next run: nothing is left to resume
            assert code == 2 and "nothing left to resume" in err, err
            finished += 1
        else:  # killed while the moved-in run's staging was being removed: that run had finished
            assert code == 2 and "no interrupted sequence" in err, err
        assert _result(snap) == uninterrupted  # never sequence.json without its frames
        assert [p.name for p in snap.iterdir() if p.name.startswith(".curvskel")] == []
    assert resumed >= 1 and finished >= 3  # the plan written, then each file moved in


def _interrupt_at(monkeypatch, n: int):
    real = seqmod.analyze
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == n:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(seqmod, "analyze", flaky)


def test_a_full_disk_keeps_the_frames_done_for_resume(
    tmp_path, frames_dir, uninterrupted, monkeypatch, capsys
):
    out = tmp_path / "r"
    real = runmod.write_result_files
    calls = {"n": 0}

    def full(result, folder, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(result, folder, **kwargs)

    monkeypatch.setattr(runmod, "write_result_files", full)
    assert main(_args(frames_dir, out)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("curvskel: error: cannot write results into")
    assert (
        "No space left on device" in err and "free there" in err and "more needed to finish" in err
    )
    assert "is kept in" in err and "run the same command with --resume" in err
    (stage,) = [p for p in out.iterdir() if p.name.startswith(TMP_PREFIX)]
    assert (stage / "frames.jsonl").read_text().count("\n") == 2
    monkeypatch.setattr(runmod, "write_result_files", real)
    assert main([*_args(frames_dir, out), "--resume"]) == 0
    assert _result(out) == uninterrupted


LIMITED = """
import resource, sys
resource.setrlimit(resource.RLIMIT_FSIZE, (int(sys.argv[1]), int(sys.argv[1])))
from curvskel.cli import main
sys.exit(main(sys.argv[2:]))
"""


def test_a_file_size_limit_keeps_the_frames_done_for_resume(
    tmp_path, frames_dir, uninterrupted, capsys
):
    """EFBIG from a real limit (RLIMIT_FSIZE, as ``ulimit -f``): the frame files grow past it."""
    out = tmp_path / "r"
    size = os.path.getsize(frames_dir / "f0.ply")  # a frame's points.npz is larger than its PLY
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run(
        [sys.executable, "-c", LIMITED, str(size // 4), *_args(frames_dir, out)],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 2, proc.stderr
    assert (
        "File too large" in proc.stderr
        and "file-size limit" in proc.stderr
        and "--resume" in proc.stderr
    )
    assert len([p for p in out.iterdir() if p.name.startswith(TMP_PREFIX)]) == 1
    assert main([*_args(frames_dir, out), "--resume"]) == 0
    assert _result(out) == uninterrupted
    capsys.readouterr()


def test_resume_analyses_again_a_frame_replaced_since(tmp_path, frames_dir, monkeypatch, capsys):
    folder = tmp_path / "frames"
    shutil.copytree(frames_dir, folder)
    out = tmp_path / "r"
    _interrupt_at(monkeypatch, 4)  # frames 0, 1, 2 done
    assert main(_args(folder, out)) == 130
    monkeypatch.undo()
    # Frame 2 replaced (size or mtime differs)
    shutil.copyfile(frames_dir / "f1.ply", folder / "f2.ply")
    os.utime(folder / "f2.ply", ns=(1_000_000_000, 1_000_000_000))
    capsys.readouterr()
    assert main([*_args(folder, out)[:-1], "--resume"]) == 0
    assert (
        "resuming: 2 of 4 frames were done (1 changed since: analysed again)"
        in capsys.readouterr().err
    )
    whole = tmp_path / "whole"
    assert main(_args(folder, whole)) == 0
    assert _result(out) == _result(whole)
    # the frame the scale comes from replaced: every frame is analysed again
    _interrupt_at(monkeypatch, 3)
    assert main(_args(folder, out)) == 130
    monkeypatch.undo()
    os.utime(folder / "f0.ply", ns=(2_000_000_000, 2_000_000_000))
    capsys.readouterr()
    assert main([*_args(folder, out)[:-1], "--resume"]) == 0
    assert "resuming: 0 of 4 frames were done (2 changed since" in capsys.readouterr().err


def test_a_sequence_written_into_its_own_folder_twice_reads_only_its_frames(
    tmp_path, frames_dir, capsys
):
    folder = tmp_path / "frames"
    shutil.copytree(frames_dir, folder)
    for _ in range(2):
        assert (
            main(["sequence", str(folder), "--out", str(folder), "--radius", "0.006", "--quiet"])
            == 0
        )
        assert json.loads((folder / "sequence.json").read_text())["n_frames"] == len(DEPTHS)


TMPFS = """
import json, os, shutil, subprocess, sys
mnt, frames, copied, report = sys.argv[1:5]
subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", mnt], check=True)
from curvskel.cli import main
free = shutil.disk_usage(mnt).free
with open(os.path.join(mnt, "ballast"), "wb") as fh:  # room for about two of the four frames
    fh.write(b"x" * (free - 160_000))
args = ["sequence", frames, "--out", os.path.join(mnt, "r"), "--radius", "0.006", "--quiet"]
full = main(args)
stages = [p for p in os.listdir(os.path.join(mnt, "r")) if p.startswith(".curvskel-tmp-")]
lines = [open(os.path.join(mnt, "r", s, "frames.jsonl")).read().count("\\n") for s in stages]
os.unlink(os.path.join(mnt, "ballast"))
resumed = main([*args, "--resume"])
shutil.copytree(os.path.join(mnt, "r"), copied)
json.dump({"full": full, "stages": len(stages), "lines": lines, "resumed": resumed}, open(report, "w"))
"""


def test_a_real_full_file_system_keeps_the_frames_done_for_resume(
    tmp_path, frames_dir, uninterrupted
):
    """ENOSPC from a 1 MB tmpfs (in a mount namespace of its own), filled but for ~160 KB."""
    if (
        shutil.which("unshare") is None
        or subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode != 0
    ):
        pytest.skip("no mount namespace here (unshare -m needs root or user namespaces)")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run(
        [
            "unshare",
            "-m",
            sys.executable,
            "-c",
            TMPFS,
            str(mnt),
            str(frames_dir),
            str(tmp_path / "copied"),
            str(tmp_path / "report.json"),
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    if proc.returncode != 0 and "mount" in proc.stderr and not (tmp_path / "report.json").exists():
        pytest.skip(f"tmpfs cannot be mounted here: {proc.stderr.strip().splitlines()[-1]}")
    report = json.loads((tmp_path / "report.json").read_text())
    assert (
        report["full"] == 2 and report["stages"] == 1 and 1 <= report["lines"][0] < len(DEPTHS)
    ), report
    assert "No space left on device" in proc.stderr and "--resume" in proc.stderr
    assert report["resumed"] == 0
    assert _result(tmp_path / "copied") == uninterrupted
    assert not any(mnt.iterdir())  # the tmpfs was the namespace's only


def test_resume_finds_a_staging_whose_pid_now_belongs_to_a_live_process(
    tmp_path, frames_dir, monkeypatch, uninterrupted, capsys
):
    out = tmp_path / "r"
    _interrupt_at(monkeypatch, 3)
    assert main(_args(frames_dir, out)) == 130
    monkeypatch.undo()
    (stage,) = [p for p in out.iterdir() if p.name.startswith(TMP_PREFIX)]
    # The pid is alive, its lock is free
    stage.rename(out / f"{TMP_PREFIX}otherhost-{os.getppid()}-abcdefgh")
    capsys.readouterr()
    assert main([*_args(frames_dir, out)[:-1], "--resume"]) == 0
    assert "resuming: 2 of 4 frames were done" in capsys.readouterr().err
    assert _result(out) == uninterrupted
