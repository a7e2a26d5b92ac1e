"""The contact of every frame of a sequence, and the stiffness over it (what analyze_sequence calls)."""

from __future__ import annotations

from ._stiffness import ForceFileError, fit_stiffness

__all__ = ["check_forces", "frame_contact", "sequence_stiffness"]


def check_forces(model, source) -> None:
    """Refuse, before any frame is analysed, a force record that can match no frame of ``source``."""
    rec = None if model is None else model.forces
    if rec is None:
        return
    n = len(source)
    if rec.key == "frame":
        if not ((rec.at >= 0) & (rec.at < n) & (rec.at == rec.at.round())).any():
            raise ForceFileError(
                f"the force file {rec.source!r} names frames {rec.at[0]:g}..{rec.at[-1]:g}, none of "
                f"this sequence's 0..{n - 1}; number its rows by the frames analysed"
            )
        return
    times = [t for t in source.times if t is not None]
    if not times:
        raise ForceFileError(
            f"the force file {rec.source!r} gives time stamps, but these frames have none "
            f"(files, not a bag); give a frame,force CSV instead"
        )
    if rec.at[-1] < min(times) - 1.0 or rec.at[0] > max(times) + 1.0:
        raise ForceFileError(
            f"the force file {rec.source!r} spans {rec.at[0]:.3f}..{rec.at[-1]:.3f} s and the "
            f"frames {min(times):.3f}..{max(times):.3f} s: no overlap; are they the same clock?"
        )


def frame_contact(result, model, index: int, stamp):
    """``result`` with its contacts (:func:`~curvskel.contact.with_contact`): the model's modulus, or the
    force the record holds for this frame."""
    from . import with_contact

    force = None if model.forces is None else model.forces.force(index, stamp)
    return with_contact(result, modulus=model.modulus, force=force, indenter=model.indenter)


def sequence_stiffness(summaries, model) -> dict | None:
    """The ``contact`` block of ``sequence.json``: the force of each frame and the stiffness fit."""
    if model is None:
        return None
    out: dict = {"model": model.describe()}
    if model.forces is None:
        return out
    points, forces = [], []
    for f in summaries:
        force = model.forces.force(f.index, f.stamp)
        forces.append({"frame": f.index, "force": force})
        contacts = [
            d["contact"]["fit"] for d in f.deformations if d.get("contact") and d["contact"]["fit"]
        ]
        if force is None or not contacts:
            continue
        c = max(contacts, key=lambda c: c["load_per_modulus"])
        points.append(dict(c, frame=f.index, force=force))
    if not any(p["force"] is not None for p in forces):
        raise ForceFileError(
            f"no frame of this sequence has a force in {model.forces.source!r}; check its "
            f"frame numbers or stamps against the sequence's"
        )
    out["forces"] = forces
    try:
        out["stiffness"] = fit_stiffness(points).to_dict()
    except ForceFileError as exc:
        out["stiffness"] = None
        out["why_no_stiffness"] = str(exc)
    return out
