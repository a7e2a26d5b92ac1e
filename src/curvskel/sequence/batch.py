"""Many inputs at once: every file or sequence analysed as its own task on Dask.

:func:`analyze_files` runs one task per input on a ``dask.distributed``
cluster — a :class:`~distributed.LocalCluster` on this machine by default, or
any scheduler (``client=`` / ``scheduler=``), e.g. a lab cluster started with
``dask scheduler`` and ``dask worker``. Each task reads its input, analyses it
with :func:`~curvskel.analyze` (a sequence folder or bag with
:func:`~curvskel.analyze_sequence`) and writes its results itself, so only a
small record (one row per deformation) travels back to the client. The
per-input results are the files ``curvskel analyze --out`` (``curvskel
sequence --out``) writes, with the same numbers: the task calls the same
functions with the same options.

Dask is optional (``pip install 'curvskel[dask]'``); ``workers=0`` runs the
tasks one after the other in this process without it.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from .._kernels.compiling import method_clock
from .._version import __version__
from ..io.frames import file_identity
from ._distributed import dask_client

__all__ = ["BatchResult", "analyze_files", "batch_names", "batch_rows", "TASKS_DIR"]

#: Folder of ``DIR`` holding one ``NAME.json`` per finished (or failed) input: the
#: record ``--resume`` reads to skip inputs already done with the same parameters.
TASKS_DIR = "tasks"
_READ_KEYS = ("format", "units", "intrinsics", "depth_scale", "max_depth", "max_points", "decimate")
_SEQUENCE_KEYS = ("reference", "topic", "info_topic", "per_frame_scale")


@dataclass(frozen=True, eq=False)
class BatchResult:
    """What :func:`analyze_files` did.

    Attributes
    ----------
    records : list of dict
        One per input, in input order: ``input``, ``name`` (its folder in
        ``out``), ``kind`` (``"cloud"`` or ``"sequence"``), ``status``
        (``"done"``, ``"failed"`` or ``"skipped"``: done before with the same
        parameters, with ``--resume``), ``error`` (one line, or None),
        ``seconds``, ``worker`` and ``rows`` (one per deformation).
    parameters : dict
        The options every input was analysed with, the version and the key
        that ``resume`` compares.
    out : pathlib.Path
    """

    records: list[dict]
    parameters: dict
    out: Path
    interrupted: bool = False
    files: list[Path] = field(default_factory=list)

    @property
    def n_failed(self) -> int:
        return sum(r["status"] == "failed" for r in self.records)

    def rows(self) -> list[dict]:
        """The rows of ``batch.csv``: one per deformation, one per input without any."""
        return batch_rows(self.records, self.parameters.get("units") or "m")


#: Names in a batch folder that are the batch's own: an input so named gets ``-input`` after it.
_RESERVED = (TASKS_DIR, "batch.json", "batch.csv")
_RECORD_SUFFIX = ".json"


def batch_names(paths: Sequence, *, limit: int = 255) -> list[str]:
    """The folder name of each input in ``out``: its stem, made unique and safe.

    ``scan.ply`` -> ``scan``; when two inputs share a stem, the extension is
    kept (``scan.ply``, ``scan.pcd``); when they still clash (``a/scan.ply``,
    ``b/scan.ply``), ``-2``, ``-3`` ... in input order. Names come from the
    absolute path (``../frames/sub/..`` is ``frames``, ``.`` the working
    folder's name), are never empty, ``.`` or ``..`` nor the batch's own
    (``tasks``, ``batch.json``, ``batch.csv``), and fit in ``limit`` bytes
    with the record's ``.json`` (:func:`curvskel.io._atomic.safe_name`).
    """
    from ..io._atomic import safe_name

    full = [Path(os.path.abspath(p)) for p in paths]
    stems = [p.stem if p.suffix else p.name for p in full]
    names = [s if stems.count(s) == 1 else p.name for s, p in zip(stems, full, strict=True)]
    names = [f"{n}-input" if n in _RESERVED else n for n in names]
    seen: dict[str, int] = {}
    out = []
    for n in names:
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n}-{seen[n]}")
    return [safe_name(n, limit=limit - len(_RECORD_SUFFIX)) for n in out]


def _parameters_key(parameters: dict) -> str:
    text = json.dumps(parameters, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def analyze_files(
    paths: Sequence,
    out,
    *,
    client=None,
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    las: bool | None = None,
    on_done: Callable[[int, int, dict], None] | None = None,
    **options,
) -> BatchResult:
    """Analyse every input as its own task and write ``out/NAME/``, ``batch.csv`` and ``batch.json``.

    Parameters
    ----------
    paths : sequence of str or os.PathLike
        Point-cloud files (any format :func:`~curvskel.io.read_cloud` reads),
        sequence folders of frame files, or ROS / RealSense bags (with
        ``topic=``).
    out : str or os.PathLike
        The batch folder.
    client : distributed.Client, optional
        Run the tasks on this client's cluster.
    workers : int, optional
        Without ``client`` / ``scheduler``: start a ``LocalCluster`` with this
        many single-threaded worker processes (default: the number of CPUs,
        at most the number of inputs) for the call. ``0``: run in this
        process, one input after the other, without Dask.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``). The
        workers must see ``out`` and the inputs at the same paths (a shared
        file system).
    resume : bool, optional
        Skip inputs whose record in ``out/tasks/`` says they were done with
        the same parameters (and the input has the same size and mtime);
        failed inputs are tried again.
    las : bool, optional
        Write ``points.las`` per cloud (see ``curvskel analyze --las``);
        default: for LAS, LAZ and E57 inputs.
    on_done : callable, optional
        ``on_done(n_done, n_total, record)`` on the client after each input
        (progress display).
    **options
        How inputs are read (``format``, ``units``, ``intrinsics``,
        ``depth_scale``, ``max_depth``, ``max_points``, ``decimate``), how
        sequences are analysed (``reference``, ``topic``, ``info_topic``,
        ``per_frame_scale``) and :func:`~curvskel.analyze`'s options.

    Returns
    -------
    BatchResult

    Raises
    ------
    ValueError
        If ``paths`` is empty, or both ``client`` and ``scheduler`` are given.
    OutputError
        If ``out`` is an existing file or cannot be written, or another run
        is writing into it (``out`` is locked for the whole batch).
    ImportError
        If Dask is needed and not installed.

    Notes
    -----
    An input that fails (unreadable, too few points ...) is recorded with its
    one-line error, in ``batch.json`` and as a row of ``batch.csv``, and does
    not stop the others. Each task writes its folder atomically (as
    ``analyze --out``) and then its record in ``out/tasks/NAME.json``; the
    client writes ``batch.json`` and ``batch.csv`` at the end, also after
    Ctrl-C (with ``interrupted: true``).
    """
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("`paths` is empty; give at least one input file or folder")
    if client is not None and scheduler is not None:
        raise ValueError("give either `client` or `scheduler`, not both")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 0
    ):
        raise ValueError(f"`workers` must be an integer >= 0; got {workers!r}")
    from ..io._atomic import child, name_limit, recover
    from ..io.output import held

    out = Path(out)
    lock = held(out)  # one batch at a time in a folder, from the first record read to batch.json
    try:
        return _locked_batch(
            paths,
            out,
            client,
            workers,
            scheduler,
            resume,
            las,
            on_done,
            options,
            limit=name_limit(out),
            child=child,
            recover=recover,
        )
    finally:
        lock.release()


def _locked_batch(
    paths, out, client, workers, scheduler, resume, las, on_done, options, *, limit, child, recover
) -> BatchResult:
    from ..errors import OutputError

    names = batch_names(paths, limit=limit)
    parameters = {
        "curvskel_version": __version__,
        "las": las,
        "options": {
            k: (str(v) if isinstance(v, os.PathLike) else v) for k, v in sorted(options.items())
        },
        "units": options.get("units") or "m",
    }
    parameters["key"] = _parameters_key({k: v for k, v in parameters.items() if k != "key"})
    try:
        tasks = child(out, TASKS_DIR)  # a symlink named tasks is replaced, not written through
        tasks.mkdir(parents=True, exist_ok=True)
        recover(tasks)  # the parts of records a killed run was writing
        for name in names:
            child(out, name)
    except OSError as exc:
        raise OutputError(
            f"cannot create the output folder {str(out)!r}: {exc.strerror or exc}"
        ) from exc

    records: list[dict | None] = [None] * len(paths)
    todo = []
    for i, (p, name) in enumerate(zip(paths, names, strict=True)):
        done = _finished(out, name, p, parameters["key"]) if resume else None
        if done is not None:
            records[i] = {**done, "status": "skipped"}
        else:
            todo.append(i)
    n_total = len(paths)
    n_done = n_total - len(todo)
    interrupted = False
    t0 = method_clock()

    def finish(i, record):
        nonlocal n_done
        records[i] = record
        n_done += 1
        if on_done is not None:
            on_done(n_done, n_total, record)

    try:
        if workers == 0 and client is None and scheduler is None:
            for i in todo:
                finish(i, _task(str(paths[i]), str(out), names[i], parameters, options, las))
        elif todo:
            with dask_client(client, scheduler, workers, len(todo)) as c:
                from distributed import as_completed

                futures = {
                    c.submit(
                        _task,
                        str(paths[i]),
                        str(out),
                        names[i],
                        parameters,
                        options,
                        las,
                        key=f"curvskel-{names[i]}-{parameters['key']}",
                        pure=False,
                    ): i
                    for i in todo
                }
                for fut in as_completed(futures):
                    i = futures[fut]
                    if fut.status == "error":  # the task itself never raises: the worker died
                        failure = fut.exception()
                        finish(
                            i, _record(paths[i], names[i], "failed", error=_one_line_error(failure))
                        )
                    else:
                        finish(i, fut.result())
    except KeyboardInterrupt:
        interrupted = True
    done_records = [
        r if r is not None else _record(paths[i], names[i], "not run")
        for i, r in enumerate(records)
    ]
    parameters = {**parameters, "seconds": method_clock() - t0}
    result = BatchResult(done_records, parameters, out, interrupted)
    files = _write_batch(result)
    return BatchResult(done_records, parameters, out, interrupted, files)


def _one_line_error(exc: BaseException) -> str:
    from ..io._common import one_line

    return one_line(f"{exc}") or type(exc).__name__


def _record(
    path,
    name,
    status,
    *,
    kind=None,
    error=None,
    rows=None,
    seconds=None,
    worker=None,
    key=None,
    identity=None,
) -> dict:
    return {
        "curvskel_version": __version__,
        "input": str(path),
        "resolved": str(Path(path).resolve()),
        "name": name,
        "kind": kind,
        "status": status,
        "error": error,
        "seconds": seconds,
        "worker": worker,
        "key": key,
        "identity": identity,
        "rows": rows or [],
    }


def _finished(out: Path, name: str, path: Path, key: str) -> dict | None:
    """The record of an input done before with the same parameters and unchanged, else None."""
    doc = out / TASKS_DIR / f"{name}.json"
    try:
        record = json.loads(doc.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if (
        record.get("status") != "done"
        or record.get("key") != key
        or record.get("resolved") != str(path.resolve())
    ):
        return None
    identity = file_identity(path)
    if identity is None or record.get("identity") != identity:
        return None
    return record


def _task(path: str, out: str, name: str, parameters: dict, options: dict, las) -> dict:
    """One input, on a worker: analyse, write ``out/name/`` and the task record. Never raises."""
    import socket
    import warnings

    from ..io.output import write_text_atomic

    t = method_clock()
    p = Path(path)
    worker = f"{socket.gethostname()}:{os.getpid()}"
    kind = None
    try:
        identity = file_identity(p) if p.exists() else None
        from ..io._bag import is_recording

        kind = "sequence" if p.is_dir() or is_recording(p) else "cloud"
        with warnings.catch_warnings():  # the warnings of many inputs would be noise on a worker
            warnings.simplefilter("ignore")
            rows = (_sequence_task if kind == "sequence" else _cloud_task)(
                p, Path(out) / name, options, las
            )
        record = _record(
            p,
            name,
            "done",
            kind=kind,
            rows=rows,
            seconds=method_clock() - t,
            worker=worker,
            key=parameters["key"],
            identity=identity,
        )
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # recorded: one input's failure does not stop the others
        record = _record(
            p,
            name,
            "failed",
            kind=kind,
            error=_one_line_error(exc),
            seconds=method_clock() - t,
            worker=worker,
            key=parameters["key"],
        )
    try:
        write_text_atomic(
            Path(out) / TASKS_DIR / f"{name}.json", json.dumps(record, indent=1, default=str)
        )
    except Exception as exc:  # noqa: BLE001 - reported in the record, which still reaches the client
        record = {**record, "status": "failed", "error": _one_line_error(exc)}
    return record


def _split(options: dict):
    read = {k: options[k] for k in _READ_KEYS if options.get(k) is not None}
    seq = {k: options[k] for k in _SEQUENCE_KEYS if options.get(k) is not None}
    rest = {k: v for k, v in options.items() if k not in _READ_KEYS and k not in _SEQUENCE_KEYS}
    return read, seq, rest


def _cloud_task(path: Path, out: Path, options: dict, las) -> list[dict]:
    """As ``curvskel analyze PATH --out OUT``: the same reading, analysis and files."""
    from ..core.pipeline import analyze
    from ..io import read_cloud
    from ..io._lasout import wants_las
    from ..io.output import write_results

    read, seq, rest = _split(options)
    if seq:
        raise ValueError(f"{', '.join(seq)} only apply to sequences; {str(path)!r} is one cloud")
    decimate = read.pop("decimate", 1)
    cloud = read_cloud(path, **read).decimate(decimate)
    result = analyze(cloud, **rest)
    write_results(result, out, las=wants_las(cloud, las))
    return _cloud_rows(result)


def _cloud_rows(result) -> list[dict]:
    pts = result.cloud.points
    rows = []
    for d in result.deformations:
        s = d.description
        rows.append(
            {
                "deformation": d.id,
                "kind": s.kind,
                "depth": s.depth,
                "area": s.area,
                "volume": s.volume,
                "n_points": int(d.region.indices.size),
                "n_boundary": int(d.region.boundary_indices.size),
                "centroid": s.centroid.tolist(),
                "critical_xyz": pts[d.region.critical].tolist(),
                "mean_path_length": float(s.path_lengths.mean()) if s.path_lengths.size else 0.0,
                "length_cv": s.length_cv,
                "homogeneous": s.homogeneous,
            }
        )
    return rows


def _sequence_task(path: Path, out: Path, options: dict, las) -> list[dict]:
    """As ``curvskel sequence PATH --out OUT``: frames/NNNN/, sequence.json and sequence.csv."""
    from ..io import DEFAULT_MAX_POINTS, point_budget
    from ..io.frames import open_frames
    from ._run import run_sequence

    read, seq, rest = _split(options)
    if read.get("format") is not None:
        raise ValueError(
            "`format` applies to single files; the frames of a sequence are read by extension"
        )
    frames = open_frames(
        path,
        topic=seq.get("topic"),
        info_topic=seq.get("info_topic"),
        intrinsics=read.get("intrinsics"),
        depth_scale=read.get("depth_scale"),
        max_depth=read.get("max_depth"),
        units=read.get("units"),
    )

    with frames, point_budget(read.get("max_points") or DEFAULT_MAX_POINTS):
        # the frames, sequence.json and sequence.csv exactly as `curvskel sequence` writes them
        result, _ = run_sequence(
            frames,
            out,
            reference=seq.get("reference"),
            per_frame_scale=bool(seq.get("per_frame_scale")),
            options={**rest, "decimate": read.get("decimate", 1)},
        )
    rows = []
    for f in result.frames:
        for d in f.deformations:
            rows.append(
                {
                    "frame": f.index,
                    "label": f.label,
                    "track": d["track"],
                    "deformation": d["id"],
                    **{
                        k: d[k]
                        for k in (
                            "kind",
                            "depth",
                            "area",
                            "volume",
                            "n_points",
                            "n_boundary",
                            "centroid",
                            "critical_xyz",
                            "mean_path_length",
                            "length_cv",
                            "homogeneous",
                        )
                    },
                }
            )
    return rows


_LENGTH_POWERS = {"depth": 1, "area": 2, "volume": 3, "mean_path_length": 1}


def batch_rows(records: list[dict], units: str = "m") -> list[dict]:
    """Tidy rows for ``batch.csv``: one per deformation (one per input without any), units in the names.

    Columns: ``input``, ``name``, ``kind_of_input``, ``status``, ``error``,
    then (sequences) ``frame``, ``label``, ``track``; ``deformation``, ``kind``,
    ``depth_<u>``, ``area_<u>2``, ``volume_<u>3``, ``n_points``, ``n_boundary``,
    ``centroid_x_<u>`` ... ``critical_z_<u>``, ``mean_path_length_<u>``,
    ``length_cv``, ``homogeneous``, where ``<u>`` is the inputs' length unit.
    """
    out = []
    for r in records:
        base = {
            "input": r["input"],
            "name": r["name"],
            "kind_of_input": r["kind"],
            "status": r["status"],
            "error": r["error"],
        }
        if not r["rows"]:
            out.append(dict(base, deformation=None))
        for d in r["rows"]:
            row = dict(base)
            for key in ("frame", "label", "track"):
                if key in d:
                    row[key] = d[key]
            row["deformation"], row["kind"] = d["deformation"], d["kind"]
            for key, power in (("depth", 1), ("area", 2), ("volume", 3)):
                row[f"{key}_{units}{power if power > 1 else ''}"] = d[key]
            row["n_points"], row["n_boundary"] = d["n_points"], d["n_boundary"]
            for what, values in (("centroid", d["centroid"]), ("critical", d["critical_xyz"])):
                for axis, v in zip("xyz", values, strict=True):
                    row[f"{what}_{axis}_{units}"] = v
            row[f"mean_path_length_{units}"] = d["mean_path_length"]
            row["length_cv"], row["homogeneous"] = d["length_cv"], d["homogeneous"]
            out.append(row)
    return out


def _write_batch(result: BatchResult) -> list[Path]:
    from ..io.output import _json_default, csv_text, json_ready, write_text_atomic

    doc = {
        "curvskel_version": __version__,
        "parameters": result.parameters,
        "interrupted": result.interrupted,
        "n_inputs": len(result.records),
        "n_failed": result.n_failed,
        "inputs": [{k: v for k, v in r.items()} for r in result.records],
    }
    text = json.dumps(json_ready(doc), default=_json_default, indent=1, allow_nan=False)
    return [
        write_text_atomic(result.out / "batch.json", text),
        write_text_atomic(result.out / "batch.csv", csv_text(json_ready(result.rows()))),
    ]
