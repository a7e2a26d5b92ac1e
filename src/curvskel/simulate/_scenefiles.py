"""Writing simulated sequences to disk and reading their ground truth back.

Layout of a sequence folder::

    frame_0000.ply | frame_0000.pcd   the cloud (PLY: unstructured; PCD: organized)
    frame_0000_truth.npz              per-point truth, aligned with the cloud's points
    ...
    truth.json                        scene parameters, seed and per-frame truth

Every file is written to a temporary file in the folder and then renamed, so
an interrupted run never leaves a half-written file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CloudFormatError, OutputError
from ..io._atomic import atomic_write

__all__ = ["SequenceTruth", "read_truth", "write_sequence", "TRUTH_ARRAYS"]

#: Arrays of every ``frame_XXXX_truth.npz``.
TRUTH_ARRAYS = ("displacement", "labels", "contact", "valid", "contributions", "noise_sigma")


@dataclass(frozen=True, eq=False)
class SequenceTruth:
    """The ground truth of a sequence folder.

    Attributes
    ----------
    truth : dict
        The content of ``truth.json`` (equal to ``SimSequence.truth``).
    frames : list of dict of str to ndarray
        Per frame, the arrays of ``frame_XXXX_truth.npz``: ``displacement``
        (N,) float64, ``labels`` (N,) int32, ``contact`` (N,) bool, ``valid``
        (N,) bool, ``contributions`` (N, K) float64, ``noise_sigma`` (N,)
        float64, aligned with the points of the frame's cloud file.
    """

    truth: dict
    frames: list[dict[str, np.ndarray]]


def _atomic_write(path: Path, write) -> None:
    atomic_write(path, write)


def _write_pcd(path: Path, grid: np.ndarray) -> None:
    """Binary PCD v0.7, organized (WIDTH x HEIGHT), float32 x y z, NaN for invalid pixels."""
    h, w = grid.shape[:2]
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\n"
        "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
        f"WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {w * h}\nDATA binary\n"
    )
    body = np.ascontiguousarray(grid.reshape(-1, 3), dtype="<f4").tobytes()
    _atomic_write(path, lambda fh: (fh.write(header.encode("ascii")), fh.write(body)))


def write_sequence(sequence, out_dir) -> Path:
    """Write every frame's cloud and truth, and ``truth.json``, to ``out_dir``.

    Parameters
    ----------
    sequence : SimSequence
        From :func:`~curvskel.simulate.simulate_sequence`.
    out_dir : str or os.PathLike
        Folder, created if needed; existing frame files are overwritten.

    Returns
    -------
    pathlib.Path
        The folder.

    Raises
    ------
    OutputError
        If the folder or a file cannot be written.

    Notes
    -----
    Unstructured frames are PLY files (binary, double coordinates) written by
    :func:`curvskel.io.write_ply`; organized (camera) frames are binary PCD
    ``VERSION 0.7`` files with ``WIDTH``/``HEIGHT`` of the image, float32
    ``x y z`` in the camera frame, NaN for invalid pixels and ``VIEWPOINT 0
    0 0 1 0 0 0`` (read them with :func:`curvskel.io.read_pcd` or PCL).
    """
    from ..io import write_ply

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        for frame in sequence.frames:
            info = frame.truth
            path = out / info["file"]
            if frame.cloud.organized:
                _write_pcd(path, frame.cloud.grid)
            else:
                write_ply(
                    path, frame.cloud.points, comments=[f"curvskel.simulate frame {info['index']}"]
                )
            arrays = {
                "displacement": frame.displacement,
                "labels": frame.labels,
                "contact": frame.contact,
                "valid": frame.cloud.valid,
                "contributions": frame.contributions,
                "noise_sigma": frame.noise_sigma,
            }
            _atomic_write(
                out / f"frame_{info['index']:04d}_truth.npz",
                lambda fh, arrays=arrays: np.savez(fh, **arrays),
            )
        text = json.dumps(sequence.truth, indent=1, allow_nan=False)
        _atomic_write(out / "truth.json", lambda fh: fh.write(text.encode("utf-8")))
    except OSError as exc:
        raise OutputError(f"cannot write the sequence to {str(out)!r}: {exc}") from exc
    return out


def read_truth(out_dir) -> SequenceTruth:
    """Read ``truth.json`` and every ``frame_XXXX_truth.npz`` of a folder written by :func:`write_sequence`.

    Raises
    ------
    CloudFormatError
        If the folder, ``truth.json`` or a frame's truth file is missing or
        malformed.
    """
    folder = Path(out_dir)
    path = folder / "truth.json"
    if not path.is_file():
        raise CloudFormatError(
            f"{str(path)!r}: no such file; is {str(folder)!r} a folder written by write_sequence?"
        )
    try:
        truth = json.loads(path.read_text(encoding="utf-8"))
        entries = truth["frames"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CloudFormatError(f"{str(path)!r} is not a sequence truth file: {exc}") from exc
    frames = []
    for entry in entries:
        npz = folder / f"frame_{entry['index']:04d}_truth.npz"
        try:
            with np.load(npz) as data:
                frames.append({name: data[name] for name in TRUTH_ARRAYS})
        except (OSError, ValueError, KeyError) as exc:
            raise CloudFormatError(f"{str(npz)!r}: cannot read the frame's truth: {exc}") from exc
    return SequenceTruth(truth, frames)
