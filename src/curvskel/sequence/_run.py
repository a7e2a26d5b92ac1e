"""A sequence run into a result folder, resumable: what ``curvskel sequence`` and a batch's
sequence inputs both do (no command-line parsing or printing here: the CLI reports the result).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from .._terminal import Progress, interrupted_by, log, note, note_replaced, warn
from .._version import __version__
from ..io._atomic import atomic_write, folder_bytes, recovered, stale_folders
from ..io.output import (
    _json_default,
    held,
    json_ready,
    output_errors,
    staged,
    write_result_files,
    write_sequence_results,
)
from ._analyze import FrameSummary, SkippedFrame, analyze_sequence

__all__ = ["run_sequence", "RUN_FILE", "JOURNAL_FILE", "EXIT_INTERRUPTED"]

#: Exit status after a Ctrl-C (128 + SIGINT), as the CLI's.
EXIT_INTERRUPTED = 130


RUN_FILE = "run.json"


JOURNAL_FILE = "frames.jsonl"


def _first_difference(earlier: dict, now: dict, prefix: str = ""):
    for key in sorted(set(earlier) | set(now)):
        a, b = earlier.get(key), now.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            found = _first_difference(a, b, f"{prefix}{key}.")
            if found:
                return found
        elif a != b:
            return f"{prefix}{key}", a, b
    return None


def _resumable(out: Path, record: dict, frames):
    """The interrupted run to continue: (its staging folder, the frames it completed that are unchanged,
    the journal's lines for them, the number of frames found changed)."""
    runs = [p for p in stale_folders(out) if (p / RUN_FILE).is_file()]
    if not runs:
        if recovered(out):
            raise ValueError(
                f"--resume: the interrupted run into {str(out)!r} had finished its frames; its "
                "result has now been moved in whole, so there is nothing left to resume"
            )
        raise ValueError(
            f"--resume: there is no interrupted sequence in {str(out)!r}; run without --resume"
        )
    folder = runs[-1]
    try:
        earlier = json.loads((folder / RUN_FILE).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ValueError(
            f"--resume: cannot read {str(folder / RUN_FILE)!r} ({exc}); run without --resume to start over"
        ) from exc
    diff = _first_difference(earlier, json.loads(json.dumps(record, default=str)))
    if diff:
        raise ValueError(
            f"--resume: the interrupted run in {str(out)!r} had {diff[0]} = {json.dumps(diff[1])}, this one "
            f"{json.dumps(diff[2])}; give the same options, or run without --resume to start over"
        )
    records = {}
    journal = folder / JOURNAL_FILE
    for line in journal.read_text(encoding="utf-8").splitlines() if journal.is_file() else []:
        try:
            rec = json.loads(line)
        except ValueError:  # the line being written when the run was killed (or the disk filled)
            break
        records[rec["index"]] = rec
    # a frame file replaced since is analysed again; the frame the scale and the reference come from
    # changes every frame's result
    changed = {i for i, rec in records.items() if rec.get("identity") != _identity(frames, i)}
    reference = record.get("reference")
    base = {0, reference if isinstance(reference, int) else 0}
    if changed & base:
        changed = set(records)
    kept = {i: rec for i, rec in records.items() if i not in changed}
    completed = {
        i: (
            SkippedFrame(rec["index"], rec["label"], rec["error"])
            if "error" in rec
            else FrameSummary.from_record(rec)
        )
        for i, rec in kept.items()
    }
    return folder, completed, [kept[i] for i in sorted(kept)], len(changed)


def _identity(frames, i: int):
    return json.loads(json.dumps(frames.identity(i))) if i < len(frames) else None


def run_sequence(
    frames,
    out,
    *,
    reference,
    per_frame_scale=False,
    no_frames=False,
    options=None,
    ply=False,
    resume=False,
    record=None,
    stage_report=None,
    observer=None,
):
    """Analyse ``frames`` into the result folder ``out`` as ``curvskel sequence`` does.

    The frames' folders, ``sequence.json`` and ``sequence.csv`` (and, with
    ``stage_report``, the report it writes into the staging folder) are moved
    into ``out`` only when every frame is done; each finished frame is kept in
    a journal, with its file's size and modification time, so that
    ``resume=True`` continues an interrupted run with the same ``record``
    (what a resume must match), analysing again the frames whose file has
    changed since. ``out`` is locked for the whole run (one writer at a time).
    ``observer(index, label, analysis, summary)``, if given, sees every frame analysed.

    Returns
    -------
    (SequenceAnalysis, Path or None)
        The analysis and the report written, if any.

    Raises
    ------
    ValueError
        If ``resume`` finds no interrupted run, or one with other options.
    OutputError
        If ``out`` cannot be written, another run is writing into it, or
        the disk fills (the frames done are then kept for ``resume``).
    SystemExit
        With status ``EXIT_INTERRUPTED`` after a Ctrl-C, the frames done kept
        for ``resume`` (the message says so on stderr).
    """
    record = json.loads(
        json.dumps(
            {
                "curvskel_version": __version__,
                "command": "sequence",
                "frames": list(frames.labels),
                **(record or {}),
            },
            default=str,
        )
    )
    lock = held(out)  # held from the choice of the run to resume to the commit
    try:
        return _locked_run(
            frames,
            out,
            reference=reference,
            per_frame_scale=per_frame_scale,
            no_frames=no_frames,
            options=options,
            ply=ply,
            resume=resume,
            record=record,
            stage_report=stage_report,
            observer=observer,
        )
    finally:
        lock.release()


def _locked_run(
    frames,
    out,
    *,
    reference,
    per_frame_scale,
    no_frames,
    options,
    ply,
    resume,
    record,
    stage_report,
    observer=None,
):
    adopt, completed, lines, n_changed = (
        _resumable(out, record, frames) if resume else (None, {}, [], 0)
    )
    stage = staged(out, adopt=adopt)
    try:
        journal_path = stage.path / JOURNAL_FILE
        if adopt is not None:
            note(
                f"resuming: {len(completed)} of {len(frames)} frames were done"
                + (f" ({n_changed} changed since: analysed again)" if n_changed else "")
            )
            # only the lines kept: a torn last line or a changed frame's would hide the lines after it
            atomic_write(
                journal_path,
                lambda fh: fh.write("".join(json.dumps(r) + "\n" for r in lines)),
                text=True,
            )
        journal = open(journal_path, "a", encoding="utf-8")
    except BaseException:
        stage.discard() if adopt is None else stage.release()
        raise

    def keep(rec) -> None:  # a frame is done once its line is in the journal
        rec = {**rec, "identity": frames.identity(rec["index"])}
        journal.write(json.dumps(json_ready(rec), default=_json_default) + "\n")
        journal.flush()
        os.fsync(journal.fileno())

    progress = Progress(len(frames))
    n_done = [len(completed)]

    def on_frame(i, label, result, summary, displacement):
        if observer is not None:  # a viewer's recording (--rerun), fed as the frames come
            observer(i, label, result, summary)
        if not no_frames:  # the displacement from the reference is part of the result
            folder = stage.path / "frames" / f"{i:04d}"
            folder.mkdir(parents=True, exist_ok=True)
            write_result_files(result, folder, ply=ply, lean=True)
        keep(summary.to_record())
        n_done[0] += 1
        log.info("frame %d (%s): %d deformation(s)", i, label, summary.n_deformations)
        progress.set(done=i + 1)

    def on_skip(skipped):
        warn(f"frame {skipped.index} ({skipped.label}) skipped: {skipped.error}")
        keep(skipped.to_record())
        n_done[0] += 1
        progress.set(done=skipped.index + 1)

    def needed() -> float | None:  # the rest of the frames, at the size of those written so far
        return (
            None
            if not n_done[0]
            else folder_bytes(stage.path) / n_done[0] * (len(frames) - n_done[0])
        )

    try:
        with output_errors(out, keep=stage, needed=needed), progress:
            (stage.path / RUN_FILE).write_text(json.dumps(record, indent=1), encoding="utf-8")
            progress.set("analysing frames", len(completed))
            seq = analyze_sequence(
                frames,
                reference=reference,
                per_frame_scale=per_frame_scale,
                on_frame=on_frame,
                on_skip=on_skip,
                skip_unreadable=True,
                completed=completed,
                **(options or {}),
            )
            journal.close()
            if seq.interrupted:  # kept for --resume; the next run without it removes it
                stage.keep = True
                stage.release()
                print(
                    f"curvskel: interrupted after {len(seq.frames) + len(seq.skipped)} of {len(frames)} "
                    f"frames; nothing was moved into {out}; run the same command with --resume to "
                    "continue",
                    file=sys.stderr,
                    flush=True,
                )
                sys.exit(EXIT_INTERRUPTED)
            write_sequence_results(seq, stage.path)
            report = None
            if stage_report is not None and not no_frames:
                progress.set("writing the report")
                report = stage_report(stage.path)
            stage.commit()
    except BaseException as exc:
        journal.close()
        if (
            interrupted_by(exc) is not None
        ):  # Ctrl-C or SIGTERM (maybe wrapped by a library): kept too
            stage.keep = True
            print(
                f"curvskel: interrupted; the frames done are kept in {stage.path}; run the same command "
                "with --resume to continue",
                file=sys.stderr,
                flush=True,
            )
        if stage.keep:
            stage.release()
        else:
            stage.discard()
        raise
    note_replaced(stage)
    return seq, report
