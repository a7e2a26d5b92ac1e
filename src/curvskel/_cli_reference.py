"""The command line's reference options: a sequence's ``--reference first[:N] | INDEX`` and the
summary line of its events (onset, peak, release) that never prints None."""

from __future__ import annotations

from ._cli_options import _fail

__all__ = ["_sequence_reference", "_events_line"]


def _sequence_reference(reference):
    """``--reference`` of sequence and batch: None, "first", "first:N" or a frame index."""
    if reference is None:
        return None
    from .sequence import parse_reference

    try:
        parsed = parse_reference(reference)
    except ValueError:
        _fail(
            f"--reference must be 'first', 'first:N' (the per-pixel median of the first N frames) or a frame "
            f"index; got {reference!r}"
        )
    return reference if isinstance(parsed, (str, tuple)) else parsed


def _events_line(seq) -> str:
    """What happened over the sequence, in words: onset, peak and release, or why there is none.

    Without a reference the default method reports no onset (a cluttered first frame
    shows its objects' shapes, which no contact made); the paper mode keeps its Fig. 5
    onset, where the boundary points start to grow."""
    params = seq.parameters
    if params.get("reference") is None and params.get("method", "default") != "paper":
        onset = "no reference: no onset (give --reference first:N, the undeformed frames before contact)"
    elif seq.onset is None:
        onset = "no contact onset"
    else:
        onset = f"contact onset at frame {seq.onset}"
    peak = "no deformation found" if seq.peak is None else f"peak at {seq.peak}"
    release = (
        ""
        if seq.peak is None
        else ", no release"
        if seq.release is None
        else f", release at {seq.release}"
    )
    return f"{onset}; {peak}{release}{_stiffness(seq)}"


def _stiffness(seq) -> str:
    """The object's stiffness fitted over the frames with a force (``--force``), in words, or ''."""
    fit = (getattr(seq, "contact", None) or {}).get("stiffness")
    if not fit:
        return ""
    lo, hi = fit["modulus"]["interval"]
    return (
        f"; stiffness E* = {fit['modulus']['value'] / 1e6:.4g} MPa, 95 % interval [{lo / 1e6:.4g}, "
        f"{hi / 1e6:.4g}] MPa ({fit['shape']}, {len(fit['frames'])} frames with a force)"
    )
