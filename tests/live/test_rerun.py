"""--rerun FILE.rrd on sequence and watch, checked with Rerun's own CLI (rerun rrd verify / print)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import warnings
from collections import Counter

import pytest

from curvskel.cli import main

pytest.importorskip("rerun")  # curvskel[rerun]: the one reason to skip

ENTITIES = {
    "/cloud/displacement",
    "/cloud/curvature",
    "/deformations/outlines",
    "/deformations/paths",
    "/series/depth",
    "/series/area",
    "/series/boundary_points",
}


def _rerun(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "rerun", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
    )


def _rows(rrd) -> Counter:
    """Rows logged per entity, from ``rerun rrd print``."""
    out = _rerun("rrd", "print", rrd)
    assert out.returncode == 0, out.stderr
    rows = Counter()
    for n, entity in re.findall(r"with (\d+) rows \([^)]*\) - (/\S+)", out.stdout):
        rows[entity] += int(n)
    return rows


def test_sequence_writes_a_recording_rerun_reads(scene, tmp_path):
    rrd, out = tmp_path / "press.rrd", tmp_path / "out"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert (
            main(
                [
                    "sequence",
                    str(scene),
                    "--reference",
                    "first",
                    "--window",
                    "auto",
                    "--out",
                    str(out),
                    "--rerun",
                    str(rrd),
                    "--quiet",
                ]
            )
            == 0
        )
    verified = _rerun("rrd", "verify", rrd)
    assert verified.returncode == 0, verified.stderr
    rows = _rows(rrd)
    assert ENTITIES <= set(rows)
    doc = json.loads((out / "sequence.json").read_text())
    n = doc["n_frames"]
    # every frame: its points twice coloured, its three series; outlines and paths for each frame
    assert all(rows[e] == n for e in ENTITIES)
    assert any(f["n_deformations"] for f in doc["frames"])
    assert not list(tmp_path.glob(".curvskel-part-*"))


def test_watch_writes_one_too(scene, tmp_path):
    rrd = tmp_path / "live.rrd"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "curvskel.cli",
            "watch",
            str(scene),
            "--reference",
            "first:2",
            "--window",
            "auto",
            "--idle-exit",
            "1",
            "--rerun",
            str(rrd),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"wrote {rrd}" in proc.stdout
    assert _rerun("rrd", "verify", rrd).returncode == 0
    rows = _rows(rrd)
    # 8 frames; the first gathered the reference
    assert ENTITIES <= set(rows) and rows["/series/depth"] == 7


def test_not_an_rrd_name(scene, tmp_path):
    assert (
        main(
            [
                "sequence",
                str(scene),
                "--out",
                str(tmp_path / "o"),
                "--rerun",
                str(tmp_path / "x.txt"),
                "--quiet",
            ]
        )
        == 2
    )
