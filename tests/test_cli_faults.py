"""The command line under faults: one line for every error, SIGTERM, two writers, noisy libraries."""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

from curvskel.cli import main
from curvskel.io import write_ply
from curvskel.simulate import Bump, dented_sheet


@pytest.fixture(scope="module")
def clouds(tmp_path_factory):
    d = tmp_path_factory.mktemp("clouds")
    np.savetxt(d / "small.xyz", dented_sheet(size=(0.08, 0.08), rng=1).cloud.points)
    np.savetxt(
        d / "large.xyz",
        dented_sheet([Bump((0, 0), -0.008, (0.015, 0.015))], size=(0.12, 0.12), rng=2).cloud.points,
    )
    frames = d / "frames"
    frames.mkdir()
    for i in range(4):
        write_ply(frames / f"f{i}.ply", dented_sheet(size=(0.08, 0.08), rng=20 + i).cloud.points)
    return d


def _env():
    return {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}


def test_a_malformed_tiff_gives_one_line_and_tifffiles_own_only_with_verbose(
    tmp_path, capfd, caplog
):
    tifffile = pytest.importorskip("tifffile")
    path = tmp_path / "bad.tif"
    tifffile.imwrite(path, np.full((8, 8), 1000, np.uint16))
    data = bytearray(path.read_bytes())
    ifd = struct.unpack("<I", data[4:8])[0]
    for k in range(2, struct.unpack("<H", data[ifd : ifd + 2])[0]):  # tags of an unknown type
        data[ifd + 2 + 12 * k + 2 : ifd + 2 + 12 * k + 4] = struct.pack("<H", 99)
    path.write_bytes(bytes(data))
    camera = ["--fx", "500", "--fy", "500", "--cx", "4", "--cy", "4"]
    assert main(["analyze", str(path), *camera]) == 2
    err = capfd.readouterr().err
    assert err.count("\n") == 1 and err.startswith("curvskel: error:"), err
    assert [
        r for r in caplog.records if r.name == "tifffile"
    ] == []  # not even made (8 lines before)
    assert main(["analyze", str(path), *camera, "--verbose"]) == 2
    # For who asks
    assert any("TiffTag" in r.getMessage() for r in caplog.records if r.name == "tifffile")


def test_a_name_over_the_limit_is_one_line(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / ("x" * 300 + ".ply"))]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "File name too long" in err


def test_memory_error_says_how_many_points_and_what_to_do(clouds, tmp_path, monkeypatch, capsys):
    import curvskel.core.pipeline as pipeline

    def exhausted(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(pipeline, "analyze", exhausted)
    out = tmp_path / "r"
    assert main(["analyze", str(clouds / "small.xyz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert (
        "curvskel: error: not enough memory for 1,681 points (needs about 1 MB); use --decimate N or --tile"
        in err
    )
    assert not out.exists()  # a failed analyze leaves no empty --out


def test_sigterm_is_an_interrupt_with_a_note(clouds, tmp_path, monkeypatch, capsys):
    import curvskel.core.pipeline as pipeline

    def terminated(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)  # the handler raises before this ends

    monkeypatch.setattr(pipeline, "analyze", terminated)
    out = tmp_path / "r"
    assert main(["analyze", str(clouds / "small.xyz"), "--out", str(out)]) == 143
    assert "curvskel: terminated (SIGTERM)" in capsys.readouterr().err
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL  # restored after the command


def test_sigterm_keeps_a_sequences_frames_for_resume(clouds, tmp_path):
    out = tmp_path / "r"
    args = ["sequence", str(clouds / "frames"), "--out", str(out), "--radius", "0.01"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "curvskel.cli", *args],
        stderr=subprocess.PIPE,
        stdout=subprocess.DEVNULL,
        env=_env(),
    )
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        journals = list(out.glob(".curvskel-tmp-*/frames.jsonl")) if out.is_dir() else []
        if journals and journals[0].read_text().count("\n") >= 1:
            break
        time.sleep(0.005)
    # Stopped first, so that a loaded machine cannot finish the run between the journal's first
    # line and the signal: SIGTERM is pending when it goes on.
    proc.send_signal(signal.SIGSTOP)
    proc.send_signal(signal.SIGTERM)
    proc.send_signal(signal.SIGCONT)
    err = proc.communicate(timeout=120)[1].decode()
    assert proc.returncode == 130 and "run the same command with --resume" in err, err
    assert main([*args, "--resume", "--quiet"]) == 0
    assert json.loads((out / "sequence.json").read_text())["n_frames"] == 4


def _holds_the_lock(folder, pid) -> bool:
    """Whether process ``pid`` has written its name into ``folder``'s lock file."""
    from curvskel.io._lock import LOCK_FILE

    try:
        return json.loads((folder / LOCK_FILE).read_text())["pid"] == pid
    except (OSError, ValueError, KeyError, TypeError):
        return False


def test_two_writers_started_together_never_mix(clouds, tmp_path):
    """Two sequences into one folder at once: the second is refused at once, naming the first; the
    folder holds the first's whole result. Two analyses: never one's analysis.json beside the other's points."""
    out = tmp_path / "r"
    args = ["sequence", str(clouds / "frames"), "--out", str(out), "--radius", "0.01", "--quiet"]
    command = [sys.executable, "-m", "curvskel.cli", *args]
    first = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, env=_env())
    # At once: the second starts while the first holds the folder. The first is stopped
    # (SIGSTOP) while it holds it, so that a loaded machine cannot run the two one after the other.
    deadline = time.monotonic() + 300
    while not _holds_the_lock(out, first.pid):
        assert first.poll() is None, first.communicate()[1].decode()
        assert time.monotonic() < deadline, "the first writer never took the folder"
        time.sleep(0.005)
    os.kill(first.pid, signal.SIGSTOP)
    try:
        second = subprocess.run(command, capture_output=True, env=_env(), timeout=600)
    finally:
        os.kill(first.pid, signal.SIGCONT)
    first_err = first.communicate(timeout=600)[1].decode()
    loser_err = second.stderr.decode()
    assert (first.returncode, second.returncode) == (0, 2), (first_err, loser_err)
    assert (
        f"is being written by process {first.pid} on " in loser_err and "wait for it" in loser_err
    )
    assert loser_err.count("\n") == 1
    assert json.loads((out / "sequence.json").read_text())["n_frames"] == 4
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["0000", "0001", "0002", "0003"]

    out = tmp_path / "a"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "curvskel.cli",
                "analyze",
                str(clouds / name),
                "--out",
                str(out),
                "--radius",
                "0.01",
                "--quiet",
            ],
            stderr=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            env=_env(),
        )
        for name in ("small.xyz", "large.xyz")
    ]
    for p in procs:
        p.communicate(timeout=600)
        assert p.returncode in (0, 2)
    doc = json.loads((out / "analysis.json").read_text())
    with np.load(out / "points.npz") as z:
        n = len(z["points"])
    from curvskel.io import read_ply

    assert doc["input"]["n_points"] == n == len(read_ply(out / "points.ply").points)


@pytest.mark.parametrize(
    "command",
    [
        ["sequence", "{long}", "--out", "{tmp}/o"],
        ["sequence", "{long}/*.ply", "--out", "{tmp}/o"],
        ["analyze", "{long}.ply"],
    ],
    ids=["folder", "glob", "file"],
)
def test_a_path_over_the_name_limit_is_one_line_whatever_the_command(tmp_path, capsys, command):
    long = str(tmp_path / ("y" * 300))
    assert main([a.format(long=long, tmp=tmp_path) for a in command]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("curvskel: error:") and "too long" in err, err


def test_an_interrupt_a_library_wrapped_is_still_an_interrupt(
    clouds, tmp_path, monkeypatch, capsys
):
    """SIGTERM raised inside numba's unpickling callback came out as numba's own error, with a
    traceback and the frames lost; the interrupt behind an error counts as the interrupt."""
    import curvskel.sequence._analyze as seqmod
    from curvskel._terminal import Terminated

    real, calls = seqmod.analyze, {"n": 0}

    def wrapped(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            try:
                raise Terminated()
            except Terminated as exc:
                raise RuntimeError("a callback failed") from exc
        return real(*args, **kwargs)

    monkeypatch.setattr(seqmod, "analyze", wrapped)
    out = tmp_path / "r"
    args = ["sequence", str(clouds / "frames"), "--out", str(out), "--radius", "0.01"]
    assert main(args) == 143
    err = capsys.readouterr().err
    assert (
        "the frames done are kept in" in err
        and "terminated (SIGTERM)" in err
        and "Traceback" not in err
    )
    monkeypatch.setattr(seqmod, "analyze", real)
    assert main([*args, "--resume"]) == 0
    assert "resuming: 2 of 4 frames were done" in capsys.readouterr().err


MEMORY_LIMITED = """
import resource, sys
import numpy as np
from curvskel.cli import main
small, big = sys.argv[1:3]
main(["analyze", small, "--quiet"])  # the kernels compiled before the limit
rng = np.random.default_rng(0)
n = 2_000_000
np.save(big, np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 10, n), rng.normal(0, 1e-3, n)]))
vm = int([x for x in open("/proc/self/status") if x.startswith("VmSize")][0].split()[1]) * 1024
resource.setrlimit(resource.RLIMIT_AS, (vm + 300_000_000, resource.RLIM_INFINITY))  # 300 MB more
sys.exit(main(["analyze", big, "--radius", "0.02"]))
"""


def test_a_real_memory_limit_is_one_line(clouds, tmp_path):
    """2 M points under an address-space limit 300 MB above the warmed-up process (as ulimit -v):
    the MemoryError from the analysis is the one-line estimate, not a traceback."""
    if not os.path.exists("/proc/self/status"):
        pytest.skip("needs /proc to set the limit relative to the process")
    proc = subprocess.run(
        [
            sys.executable,
            "-c",
            MEMORY_LIMITED,
            str(clouds / "small.xyz"),
            str(tmp_path / "big.npy"),
        ],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=600,
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert proc.stderr == (
        "curvskel: error: not enough memory for 2,000,000 points (needs about 0.6 GB); "
        "use --decimate N or --tile SIZE\n"
    )


def test_a_refused_resume_leaves_no_folder_behind(clouds, tmp_path, capsys):
    out = tmp_path / "new"
    assert main(["sequence", str(clouds / "frames"), "--out", str(out), "--resume"]) == 2
    assert "there is no interrupted sequence" in capsys.readouterr().err
    assert not out.exists()
