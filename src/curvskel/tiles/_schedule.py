"""The tiles of a survey analysed as tasks (here or on Dask), each tile's record written as it
finishes (its manifest), and on resume a finished tile kept when its key is the run's."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .._version import __version__
from ..core.plan import SurveyPlan
from ..io._atomic import atomic_write
from ..io.output import _json_default, json_ready
from ._cut import TileGrid
from ._points import POINTS_DIR, tile_points_path
from ._task import analyze_tile

__all__ = ["run_tiles", "tiles_key", "write_json"]


def tiles_key(plan: SurveyPlan, grid: TileGrid, options: dict, identity: dict) -> str:
    """What every tile's result depends on (the plan, the grid, the options, the input, the
    version), hashed: a finished tile is kept on resume only under the same key."""
    text = json.dumps(
        json_ready(
            {
                "plan": plan.to_dict(),
                "grid": grid.to_dict(),
                "options": options,
                "input": identity,
                "version": __version__,
            }
        ),
        default=_json_default,
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_json(path: Path, doc) -> None:
    """``doc`` as JSON into ``path``, whole or not at all."""
    text = json.dumps(json_ready(doc), default=_json_default, indent=1, allow_nan=False)
    atomic_write(path, lambda fh: fh.write(text), text=True)


def _finished(path: Path, key: str):
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if doc.get("key") == key else None


def run_tiles(
    cells,
    grid,
    counts,
    plan,
    options,
    key,
    work: Path,
    *,
    client,
    workers,
    scheduler,
    resume,
    progress,
    reference=None,
    per_point=True,
):
    """Every tile's record (taken from a finished run's files when resuming), in (i, j) order."""
    from ..sequence._distributed import dask_client, ordered_map

    def ij(name) -> tuple[int, int]:
        i, j = map(int, name.split("_"))
        return i, j

    names = sorted(counts, key=lambda k: tuple(map(int, k.split("_"))))
    records: dict[str, dict] = {}
    todo = []
    points = work / POINTS_DIR if per_point else None
    folder = None if points is None else str(points)
    for name in names:
        doc = _finished(work / f"tile_{name}.json", key) if resume else None
        if (
            doc is not None
            and points is not None
            and doc.get("n_core")
            and not tile_points_path(points, *ij(name)).exists()
        ):
            doc = None  # its per-point file is gone: analysed again
        if doc is not None:
            records[name] = doc
        else:
            todo.append(name)
    n_reused = len(records)
    total = len(names)

    def finish(name, rec):
        rec["key"] = key
        write_json(work / f"tile_{name}.json", rec)  # as it finishes: the manifest of this tile
        records[name] = rec
        if progress is not None:
            progress(len(records), total)

    if client is None and scheduler is None and not workers:
        for name in todo:
            finish(
                name,
                analyze_tile(
                    str(cells), grid, *ij(name), plan, options, points=folder, reference=reference
                ),
            )
    else:
        with dask_client(client, scheduler, workers, len(todo)) as c:
            for k, _, rec in ordered_map(
                c,
                analyze_tile,
                range(len(todo)),
                lambda k: (str(cells), grid, *ij(todo[k])),
                shared={"plan": plan},
                options=options,
                points=folder,
                reference=reference,
            ):
                finish(todo[k], rec)
    return [records[n] for n in names], len(todo), n_reused
