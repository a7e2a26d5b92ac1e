"""The commit protocol under faults: SIGKILL after every file-system call of a commit, two writers, a full disk."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from curvskel.errors import OutputError
from curvskel.io._atomic import COMMIT_FILE, TMP_PREFIX, StagedResult, hold
from curvskel.io._lock import LOCK_FILE

#: The os calls that change a folder: a kill is tried after each of them.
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

OLD = {
    "analysis.json": "old manifest",
    "points.npz": "old npz",
    "points.ply": "old ply",
    "report.html": "old html",
}
NEW_ANALYSIS = {
    "analysis.json": "new manifest",
    "points.npz": "new npz",
    "points.ply": "new ply",
    "outlines.csv": "new csv",
}
NEW_SEQUENCE = {
    "sequence.json": "new manifest",
    "sequence.csv": "new csv",
    **{
        f"frames/{i:04d}/{n}": f"new {i} {n}"
        for i in range(3)
        for n in ("analysis.json", "points.npz")
    },
}


def _tree(folder: Path) -> dict[str, str]:
    """The result files of ``folder`` (its staging, lock and user files left out) and their text."""
    found = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        if p.is_file() and not rel.startswith((".curvskel", "user")):
            found[rel] = p.read_text()
    return found


def _write(folder: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        (folder / rel).parent.mkdir(parents=True, exist_ok=True)
        (folder / rel).write_text(text)


def _commit_in_child(out: Path, new: dict[str, str], kill_after: int | None) -> tuple[int, int]:
    """Fork; the child stages ``new`` into ``out`` and commits, SIGKILLed right after its
    ``kill_after``-th mutating os call of the commit. Returns (the child's wait status, the calls made)."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no pytest, no cleanup, only the commit
        try:
            os.close(r)
            stage = StagedResult(out)
            _write(stage.path, new)
            count = [0]
            tell = os.write  # the parent counts the calls reached through the pipe (not counted)

            def counted(real):
                def call(*args, **kwargs):
                    result = real(*args, **kwargs)
                    count[0] += 1
                    tell(w, b".")
                    if count[0] == kill_after:
                        os.kill(os.getpid(), signal.SIGKILL)
                    return result

                return call

            for name in MUTATING:
                setattr(os, name, counted(getattr(os, name)))
            stage.commit()
            os._exit(0)
        except BaseException:  # noqa: BLE001 - any failure of the child is a failed run
            os._exit(3)
    os.close(w)
    reached = b""
    while chunk := os.read(r, 4096):
        reached += chunk
    os.close(r)
    _, status = os.waitpid(pid, 0)
    return status, len(reached)


def _assert_whole(out: Path, old: dict, new: dict) -> str:
    """``out`` holds exactly the earlier result (maybe none) or exactly the new one; which. Nothing of
    curvskel's is left beside it but, before the commit's plan was written, the unfinished staging."""
    now = _tree(out)
    assert now in (old, new), f"neither result in {out}: {sorted(now)}"
    which = "new" if now == new else "old"
    left = [p for p in out.iterdir() if p.name.startswith(".curvskel")]
    assert left == [] or (
        which == "old"
        and len(left) == 1
        and left[0].name.startswith(TMP_PREFIX)
        and not (left[0] / COMMIT_FILE).exists()
    ), left
    return which


@pytest.mark.parametrize("new", [NEW_ANALYSIS, NEW_SEQUENCE], ids=["analysis", "sequence"])
@pytest.mark.parametrize("earlier", [True, False], ids=["earlier-result", "empty"])
def test_sigkill_after_every_call_of_a_commit_leaves_one_whole_result(tmp_path, new, earlier):
    old = OLD if earlier else {}
    # how many calls an uninterrupted commit makes
    whole = tmp_path / "whole"
    whole.mkdir()
    _write(whole, old)
    status, n_calls = _commit_in_child(whole, new, None)
    assert os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0
    assert _tree(whole) == new and n_calls > 8
    outcomes = []
    for k in range(1, n_calls + 1):
        out = tmp_path / f"k{k}"
        out.mkdir()
        _write(out, old)
        (out / "user.txt").write_text("the user's")
        status, reached = _commit_in_child(out, new, k)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, k
        assert reached == k  # the k-th call was made, and the kill came right after it
        # the next writer to take the lock finishes or undoes the commit
        hold(out).release()
        outcomes.append(_assert_whole(out, old, new))
        assert (out / "user.txt").read_text() == "the user's"
    # once the commit's plan is on disk the new result wins; before it, the old one stays
    assert outcomes[-1] == "new" and outcomes[0] == "old"
    assert outcomes == sorted(outcomes, key=lambda o: o == "new")  # never back from new to old


def test_a_commit_that_fails_after_its_plan_is_written_still_moves_the_new_result_in(
    tmp_path, monkeypatch
):
    out = tmp_path / "r"
    out.mkdir()
    _write(out, OLD)
    real = os.replace
    calls = []

    def failing(src, dst):
        calls.append(dst)
        if len(calls) == 3:  # an old file moved out, then the disk fails
            raise OSError(5, "Input/output error")
        return real(src, dst)

    stage = StagedResult(out)
    _write(stage.path, NEW_ANALYSIS)
    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match="Input/output"):
        with stage:
            pass
    monkeypatch.setattr(os, "replace", real)
    hold(out).release()  # the next run
    assert _tree(out) == NEW_ANALYSIS


def test_an_unfinished_staging_with_a_live_pid_is_stale_once_its_lock_is_free(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    # the name's pid is alive (this test's parent) but no lock is held: the pid was reused
    leftover = out / f"{TMP_PREFIX}otherhost-{os.getppid()}-abcdefgh"
    leftover.mkdir()
    (leftover / "points.npz").write_text("half")
    with StagedResult(out) as stage:
        _write(stage.path, NEW_ANALYSIS)
        assert leftover.is_dir()  # kept while nothing replaces what it would have given
    assert stage.removed_stale == [leftover] and not leftover.exists()
    assert _tree(out) == NEW_ANALYSIS


HOLDER = textwrap.dedent("""
    import sys, time
    from curvskel.io._atomic import hold
    lock = hold(sys.argv[1])
    print("held", flush=True)
    time.sleep(600)
""")


def _holder(out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(out)], stdout=subprocess.PIPE, env=env
    )
    assert proc.stdout.readline() == b"held\n"
    return proc


def test_a_second_writer_is_refused_naming_the_first_and_goes_on_once_it_dies(tmp_path, capsys):
    from curvskel.cli import main

    out = tmp_path / "r"
    out.mkdir()
    _write(out, OLD)
    proc = _holder(out)
    try:
        with pytest.raises(
            OutputError, match=rf"is being written by process {proc.pid} on .*wait for it"
        ):
            StagedResult(out)
        assert (
            main(["sweep", str(tmp_path / "none.xyz"), "--radii", "0.01", "--out", str(out)]) == 2
        )
        with pytest.raises(OutputError, match="being written by process"):
            hold(out)
        assert _tree(out) == OLD and (out / LOCK_FILE).exists()
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
    # the kernel released the dead holder's lock: the next writer goes on, and cleans the lock file up
    with StagedResult(out) as stage:
        _write(stage.path, NEW_ANALYSIS)
    assert _tree(out) == NEW_ANALYSIS and not (out / LOCK_FILE).exists()
    capsys.readouterr()


def test_another_thread_is_another_writer(tmp_path):
    import threading

    out = tmp_path / "r"
    stage = StagedResult(out)
    errors = []
    t = threading.Thread(
        target=lambda: errors.append(pytest.raises(OutputError, StagedResult, out))
    )
    t.start()
    t.join()
    assert "another thread of this process" in str(errors[0].value)
    stage.discard()
    assert not out.exists()  # a run that wrote nothing leaves no empty folder behind


def test_plan_is_written_before_any_move(tmp_path, monkeypatch):
    out = tmp_path / "r"
    out.mkdir()
    _write(out, OLD)
    seen = []
    real = os.replace

    def spy(src, dst):
        seen.append(
            (
                Path(dst).name,
                (Path(src).parent / COMMIT_FILE).exists() or Path(dst).name == COMMIT_FILE,
            )
        )
        return real(src, dst)

    stage = StagedResult(out)
    _write(stage.path, NEW_ANALYSIS)
    monkeypatch.setattr(os, "replace", spy)
    stage.commit()
    assert seen[0][0] == COMMIT_FILE
    assert json.loads("[1]") == [1]


def test_a_symlink_in_place_of_a_result_file_is_replaced_not_followed(tmp_path):
    outside = tmp_path / "outside.ply"
    outside.write_text("not curvskel's")
    out = tmp_path / "r"
    out.mkdir()
    (out / "points.ply").symlink_to(outside)
    (out / "frames").symlink_to(tmp_path)
    with StagedResult(out) as stage:
        _write(stage.path, NEW_ANALYSIS)
    assert outside.read_text() == "not curvskel's" and (tmp_path / "r").is_dir()
    assert not (out / "points.ply").is_symlink() and (out / "points.ply").read_text() == "new ply"
    assert not (
        out / "frames"
    ).exists()  # an earlier result's name: the link goes, its target stays


def test_an_earlier_versions_half_commit_gets_its_old_result_back(tmp_path):
    """Issue 30, item 2, with the folders the earlier version left: the old result moved into
    .curvskel-tmp-PID-old-*, one new data file moved in, the new manifest still staged."""
    out = tmp_path / "r"
    out.mkdir()
    trash = out / f"{TMP_PREFIX}4242-old-k2j3h4"
    _write(trash, OLD)
    staging = out / f"{TMP_PREFIX}4242-x8y7z6"
    _write(staging, NEW_ANALYSIS)
    os.replace(staging / "points.npz", out / "points.npz")
    hold(out).release()  # the next run's first step
    assert _tree(out) == OLD and not trash.exists()
    with StagedResult(out) as stage:  # and its commit then supersedes the unfinished staging
        _write(stage.path, NEW_ANALYSIS)
    assert _tree(out) == NEW_ANALYSIS and [p for p in out.iterdir() if p.name.startswith(".")] == []
