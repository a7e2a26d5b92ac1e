"""The public live names a loop of one's own is written with (issue 31): a source, the monitor,
a recorder that checkpoints from the monitor given to it, and the sinks' shared calls."""

from __future__ import annotations

import itertools
import json
import warnings

import curvskel.live as live
from curvskel.live import Monitor, Recorder, folder_frames


def _ticks(step: float):
    """A clock that moves ``step`` seconds at every reading."""
    return itertools.count(0.0, step).__next__


def test_the_sinks_and_sources_are_public():
    assert {"Recorder", "RerunSink", "RosBagSink", "folder_frames", "bag_frames"} <= set(
        live.__all__
    )
    for sink in (
        live.Recorder,
        live.RerunSink,
        live.RosBagSink,
    ):  # the calls watch makes of every sink
        assert all(
            callable(getattr(sink, name, None)) for name in ("frame", "close", "abandon", "wrote")
        )


def test_a_loop_of_ones_own_records_what_watch_records(scene, tmp_path):
    n_frames = len(list(scene.glob("frame_*.pcd")))  # the shared press of conftest.py: 8
    monitor = Monitor(reference="first:2", window="auto")
    # the clock moves 1 s a reading against checkpoints 2.5 s apart: due every third frame or so
    with_monitor = Recorder(tmp_path / "a", checkpoint_s=2.5, clock=_ticks(1.0))
    without = Recorder(tmp_path / "b", checkpoint_s=2.5, clock=_ticks(1.0))
    checkpoints = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            for label, frame in folder_frames(scene, idle_exit=0.5, poll=0.01):
                update = monitor.update(frame, label=label)
                with_monitor.frame(update, monitor)
                without.frame(update)
                doc = tmp_path / "a" / "sequence.json"
                checkpoints.append(
                    len(json.loads(doc.read_text())["frames"]) if doc.exists() else 0
                )
            assert not (
                tmp_path / "b" / "sequence.json"
            ).exists()  # no monitor given: only at close
        finally:
            seq = monitor.summary()
            with_monitor.close(seq)
            without.close(seq)
    assert len(seq.frames) == n_frames
    # checkpointed during the loop, each with the frames so far, fewer than at the end
    assert 0 < max(checkpoints) < n_frames and checkpoints == sorted(checkpoints)
    final = [json.loads((tmp_path / f / "sequence.json").read_text()) for f in ("a", "b")]
    assert final[0]["frames"] == final[1]["frames"]
    assert [f["index"] for f in final[0]["frames"]] == list(range(n_frames))
    assert [f["n_deformations"] for f in final[0]["frames"]] == [
        f.n_deformations for f in seq.frames
    ]
    lines = (tmp_path / "a" / "frames.jsonl").read_text().splitlines()
    assert [json.loads(line)["index"] for line in lines] == list(range(n_frames))
    written = sorted(p.name for p in (tmp_path / "a" / "frames").iterdir())
    assert written == [f"{f.index:04d}" for f in seq.frames if f.n_deformations] and written
    assert with_monitor.wrote() == (
        f"wrote {tmp_path / 'a'}: {n_frames} frame summaries, {len(written)} frame "
        f"result folder(s), {with_monitor.bytes_written / len(written) / 1e6:.2f} MB each"
    )
