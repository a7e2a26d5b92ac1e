"""The reference of a sequence: one undeformed frame or several (``"first:N"``, ``frames[:N]``).

Organized frames of one camera are compared pixel by pixel against the per-pixel
median and spread of the reference frames (:mod:`curvskel.core.change`);
unstructured ones against the local surface of one reference frame.
"""

from __future__ import annotations

import os

import numpy as np

from ..cloud import PointCloud
from ..core.change import PixelReference, pixel_reference
from ..core.reference import ReferenceSurface
from ..io import as_cloud
from ..io.frames import open_frames

__all__ = ["parse_reference", "reference_frames", "reference_record", "sequence_surface"]


def parse_reference(reference):
    """``"first"``, ``"first:N"``, a frame index or anything else as given; ``"first:N"`` becomes
    ``("first", N)``. An error names what is accepted."""
    if isinstance(reference, str):
        if reference == "first":
            return reference
        head, _, tail = reference.partition(":")
        if head == "first" and tail:
            try:
                n = int(tail)
            except ValueError:
                n = 0
            if n >= 1:
                return ("first", n)
        try:
            return int(reference)
        except ValueError:
            pass
        raise ValueError(
            f"`reference` must be 'first', 'first:N' (the per-pixel mean of the first N "
            f"frames), a frame index or a cloud; got {reference!r}"
        )
    return reference


def reference_frames(reference, loader, reading=None) -> list[PointCloud] | None:
    """The undeformed frames ``reference`` names (None: no reference); files given are read as
    the sequence's frames are (``reading``: intrinsics, depth scale, maximum depth)."""
    reference = parse_reference(reference)
    n_frames = len(loader.source)
    if reference is None:
        return None
    if reference == "first":
        return [loader.load(0)]
    if isinstance(reference, tuple):
        n = reference[1]
        if n > n_frames:
            raise ValueError(
                f"`reference` 'first:{n}' asks for {n} frames; the sequence has {n_frames}"
            )
        return [loader.load(i) for i in range(n)]
    if isinstance(reference, (int, np.integer)) and not isinstance(reference, bool):
        if not 0 <= reference < n_frames:
            raise ValueError(
                f"`reference` frame {reference} is outside the sequence (0..{n_frames - 1})"
            )
        return [loader.load(int(reference))]
    if isinstance(reference, (list, tuple)):
        if not reference:
            raise ValueError(
                "`reference` is an empty list; give the undeformed frames (e.g. frames[:5])"
            )
        return [_one(r, loader, reading) for r in reference]
    return [_one(reference, loader, reading)]


def _one(item, loader, reading) -> PointCloud:
    if isinstance(item, (str, os.PathLike)):
        source = open_frames([item], **{k: v for k, v in (reading or {}).items() if v is not None})
        return source.load(0).decimate(loader.decimate)
    return as_cloud(item).decimate(loader.decimate)


def sequence_surface(frames: list[PointCloud]):
    """A :class:`~curvskel.core.change.PixelReference` of organized frames; None for
    unstructured ones (measured against the local surface of the one frame)."""
    if all(f.organized for f in frames):
        return pixel_reference(frames)
    if len(frames) > 1:
        raise ValueError(
            f"{len(frames)} reference frames are averaged pixel by pixel, which needs organized "
            "frames (depth images, organized PCD or PointCloud2); these are unstructured: give one "
            "reference frame ('first' or an index)"
        )
    return None


def reference_record(reference):
    """How ``sequence.json`` records the reference."""
    reference = parse_reference(reference)
    if reference is None or isinstance(reference, (str, int)):
        return reference
    if isinstance(reference, tuple) and len(reference) == 2 and reference[0] == "first":
        return f"first:{reference[1]}"
    if isinstance(reference, (list, tuple)):
        return f"{len(reference)} frames"
    if isinstance(reference, (PixelReference, ReferenceSurface)):
        return "surface"  # built beforehand
    return "cloud"
