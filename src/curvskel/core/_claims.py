"""Each candidate of :func:`~curvskel.core.regions.find_regions` in turn: measured by the footprint
stage, then accepted as a new deformation, merged into one accepted before (the same
deformation seen at another scale, or its bottom and its rim), or rejected with why; and last
every accepted footprint split into the lobes of several contacts."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .._kernels.graph import largest_component
from .footprint import CURVED_RIM_SIGMAS, DEPTH_SIGMAS, MERGE_OVERLAP, Footprint, Rejection
from .lobes import split_lobes

#: A finer scale's ring is outside a coarser footprint with at most this fraction in it (a noisy edge).
RING_INSIDE_FRACTION = 0.1


@dataclass(eq=False)
class _Accepted:
    """A deformation accepted so far: its footprint, the seed it grew from, the scale that
    measured it (a candidate's radius) and the significance of the candidate that found it."""

    footprint: Footprint
    seed: int
    scale: float
    significance: float


def _reject(rejected: dict, reason: Rejection) -> None:
    rejected[reason.value] = rejected.get(reason.value, 0) + 1


def _measure_all(queue, surface, footprint, rejected, *, min_points, min_depth, noise):
    """Each candidate in turn measured by the ``footprint`` stage and accepted, merged or
    rejected; returns the owner of every point (-1: none) and the accepted deformations."""
    # Per point its accepted deformation's number
    claimed = np.full(len(surface.points), -1, dtype=np.int32)
    accepted: list[_Accepted] = []
    for significance, members, r, at, smallest in queue:
        if members.size < smallest:
            _reject(rejected, Rejection.TOO_SMALL)
            continue
        owner = _owner(claimed, members)
        if (
            owner >= 0
            and accepted[owner].scale < r
            and np.count_nonzero(claimed[members] == owner)
            >= MERGE_OVERLAP * min(members.size, np.asarray(accepted[owner].footprint.indices).size)
        ):
            # A deformation measured at a finer scale and seen again at a coarser one would only
            # be merged into it, so it is not measured again; a finer scale is measured, since its
            # nearer ring may measure the deformation better.
            _reject(rejected, Rejection.MERGED)
            continue
        seed = int(members[np.argmax(np.where(np.isfinite(at), at, -np.inf))])
        measured = footprint(surface, members, r)
        if isinstance(measured, Rejection):
            _reject(rejected, measured)
            continue
        reason = _claim(
            claimed,
            accepted,
            measured,
            seed,
            r,
            significance,
            surface.graph,
            min_points=min_points,
            min_depth=min_depth,
            noise=noise,
        )
        if reason is not None:
            _reject(rejected, reason)
    return claimed, accepted


def _claim(
    claimed, accepted, fp: Footprint, seed, r, significance, graph, *, min_points, min_depth, noise
):
    """Accept ``fp`` (its points no other deformation's), or merge it into the accepted
    deformation it mostly overlaps; returns why it is no new deformation, or None."""
    foot = fp.indices
    if foot.size < min_points:
        return Rejection.TOO_SMALL
    overlap = claimed[foot]
    taken = overlap >= 0
    owner = _owner(claimed, foot)
    # Two footprints are one deformation when either lies mostly inside the other (the bottom
    # and the rim of one dent, or one dent seen at two scales).
    if owner >= 0 and np.count_nonzero(overlap == owner) >= MERGE_OVERLAP * min(
        foot.size, np.asarray(accepted[owner].footprint.indices).size
    ):
        acc = accepted[owner]
        # A merge never takes another deformation's points
        mine = foot[(overlap < 0) | (overlap == owner)]
        if r == acc.scale:
            # One scale's partial views of one deformation (its bottom and its rim) add up.
            acc.footprint = replace(acc.footprint, indices=np.union1d(acc.footprint.indices, mine))
            claimed[acc.footprint.indices] = owner
        elif (
            np.isfinite(significance)
            and r < acc.scale
            and np.count_nonzero(claimed[fp.rim] == owner) <= RING_INSIDE_FRACTION * fp.rim.size
            and (
                fp.plane.quadric is None
                or acc.footprint.plane.quadric is not None
                or acc.footprint.plane.residual > CURVED_RIM_SIGMAS * noise
            )
        ):
            # A finer scale measures the same deformation from a ring nearer to it, less bent by
            # the shape of the surface around; its footprint and depth replace the coarser ones
            # when that ring lies outside the coarser footprint (so outside the deformation) and
            # is not curved where the farther ring is flat. A height patch has no curvature
            # scale and only confirms what a scale measured.
            claimed[acc.footprint.indices] = -1
            acc.footprint = replace(fp, indices=mine)
            acc.scale = r
            claimed[mine] = owner
        return Rejection.MERGED
    foot = foot[~taken]
    depth = fp.depth
    if taken.any():
        mask = np.zeros(len(claimed), dtype=bool)
        mask[foot] = True
        foot = largest_component(mask, graph)
        if foot.size < min_points:
            return Rejection.TOO_SMALL
        # What is left beside another deformation is a deformation only if it is deep itself,
        # since its bottom may be the other's.
        own = float(np.nanmax(fp.displacement[foot]))
        if not own >= (min_depth if min_depth is not None else DEPTH_SIGMAS * fp.noise):
            return Rejection.TOO_SHALLOW
        if own < abs(depth):
            depth = fp.sign * own
    claimed[foot] = len(accepted)
    accepted.append(_Accepted(replace(fp, indices=foot, depth=depth), seed, r, significance))
    return None


def _split_all(accepted, surface, c, claimed, rejected, *, min_points, fraction):
    """Several contacts close together (a grasp) displace one connected patch: each accepted
    footprint split into its prominent lobes, one deformation per pressing finger."""
    lobes = []
    for acc in accepted:
        parts = split_lobes(
            acc.footprint,
            surface.points,
            surface.graph,
            min_points=min_points,
            fraction=fraction,
            claimed=claimed,
        )
        if len(parts) == 1:
            lobes.append(acc)
            continue
        rejected[Rejection.SPLIT.value] = rejected.get(Rejection.SPLIT.value, 0) + len(parts) - 1
        for part in parts:
            idx = part.indices
            seed = int(idx[np.nanargmax(np.where(np.isfinite(c[idx]), c[idx], -np.inf))])
            lobes.append(_Accepted(part, seed, acc.scale, acc.significance))
    return lobes


def _owner(claimed, points):
    """The accepted deformation holding most of ``points``, or -1."""
    taken = claimed[points]
    taken = taken[taken >= 0]
    return int(np.bincount(taken).argmax()) if taken.size else -1
