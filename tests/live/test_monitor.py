"""Monitor: a recording replayed frame by frame gives what analyze_sequence gives, causally, in flat memory."""

from __future__ import annotations

import gc
import warnings

import numpy as np
import pytest

import curvskel
from curvskel.live import Monitor
from curvskel.sequence import analyze_sequence
from curvskel.sequence.tracking import ONSET_PERSISTENCE, RELEASE_PERSISTENCE, ContactEvents
from curvskel.simulate import (
    Bump,
    Camera,
    Sheet,
    Sphere,
    Trajectory,
    dented_sheet,
    simulate_sequence,
)

N_REF = 3


@pytest.fixture(scope="module")
def press():
    traj = Trajectory(n_frames=24, approach=4, press=8, hold=6, release=4, max_depth=0.008)
    return simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        camera=Camera(depth_noise=1.5e-3),
    )


def _region_mask(analysis, d):
    mask = np.zeros(analysis.cloud.n_points, dtype=bool)
    mask[analysis.deformations[d["id"]].region.indices] = True
    return mask


def _arrays_held(root) -> tuple[int, int]:
    """(number, bytes) of the numpy arrays reachable from ``root`` (modules, classes and functions not followed)."""
    seen, stack, n, size = set(), [root], 0, 0
    skip = (type, type(np), type(len), type(_arrays_held))
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(obj, skip):
            continue
        seen.add(id(obj))
        if isinstance(obj, np.ndarray):
            n, size = n + 1, size + obj.nbytes
            if obj.base is not None:
                stack.append(obj.base)
            continue
        stack.extend(gc.get_referents(obj))
    return n, size


@pytest.fixture(scope="module")
def replayed(press):
    clouds = [f.cloud for f in press.frames]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        offline = analyze_sequence(clouds, reference=f"first:{N_REF}", keep_analyses=True)
        m = Monitor(reference=f"first:{N_REF}")
        updates, held = [], []
        for c in clouds:
            r = m.update(c)
            updates.append(r)
            held.append(_arrays_held(m))
    return offline, m, updates, held


def test_the_top_level_name():
    assert curvskel.Monitor is Monitor
    assert "Monitor" in curvskel.__all__


def test_frames_match_the_offline_sequence(replayed):
    offline, m, updates, _ = replayed
    # the reference frames: no analysis until the N-th, which analyses them all (the backlog)
    assert [u.pending for u in updates[: N_REF - 1]] == [True] * (N_REF - 1)
    assert [b.index for b in updates[N_REF - 1].backlog] == list(range(N_REF - 1))
    summaries = [s for u in updates for s in u.backlog + ([u.summary] if u.summary else [])]
    assert [s.index for s in summaries] == list(range(len(updates)))
    analyses = {u.index: u.analysis for u in updates if u.analysis is not None}
    n_compared = 0
    for f, a_off in zip(offline.frames, offline.analyses, strict=True):
        s = summaries[f.index]
        assert s.n_deformations == f.n_deformations
        assert [d["track"] for d in s.deformations] == [d["track"] for d in f.deformations]
        for d_on, d_off in zip(s.deformations, f.deformations, strict=True):
            assert d_on["depth"] == pytest.approx(d_off["depth"], rel=1e-9)
            assert d_on["area"] == pytest.approx(d_off["area"], rel=1e-9)
            if f.index in analyses:
                a, b = _region_mask(analyses[f.index], d_on), _region_mask(a_off, d_off)
                assert (a & b).sum() / (a | b).sum() >= 0.99
                n_compared += 1
    assert n_compared >= 5  # the press was found and compared point by point
    assert m.tracks == offline.tracks
    assert all(u.deformations == (u.summary.deformations if u.summary else []) for u in updates)
    assert m.summary().to_dict()["frames"] == offline.to_dict()["frames"]
    assert m.summary().onset == offline.onset and m.summary().release == offline.release


def test_causal_onset_and_release(replayed, press):
    offline, m, updates, _ = replayed
    truth = press.truth["onset_frame"]
    onsets = [e for e in m.events if e.kind == "onset"]
    assert onsets and onsets[0].frame == offline.onset  # the frame the offline onset names ...
    # ... decided one frame later
    assert onsets[0].decided_at == onsets[0].frame + ONSET_PERSISTENCE - 1
    assert truth <= onsets[0].frame <= truth + 3
    assert onsets[0].decided_at <= truth + 3 + ONSET_PERSISTENCE - 1
    # each event comes with the update of the frame that decided it
    assert all(e in updates[e.decided_at].events for e in m.events)
    releases = [e for e in m.events if e.kind == "release"]
    present = [f.n_deformations > 0 for f in offline.frames]
    for e in releases:  # the first of RELEASE_PERSISTENCE frames without a deformation
        assert not any(present[e.frame : e.frame + RELEASE_PERSISTENCE])
        assert present[e.frame - 1]


def test_memory_stays_flat(replayed):
    _, _, updates, held = replayed
    # once the reference is built and the first frames analysed, nothing per point accumulates
    start = N_REF + 1
    assert len({n for n, _ in held[start:]}) == 1
    assert len({b for _, b in held[start:]}) == 1
    # what is held is the reference (its points and spread, its normals and tangent planes at the
    # analysis scale: some 4.4 frames' worth) and the change gate's idle-frame arrays (the
    # reference's analysis against itself: its curvature, normals, eigenvalues, levels and
    # heights, some 3.5 frames' worth): a few frames' worth, not the 24 frames seen
    assert held[-1][1] < 9 * updates[-1].analysis.cloud.points.nbytes


def test_events_rule_on_a_pattern():
    causal = ContactEvents()
    pattern = [0, 1, 0, 1, 1, 1, 0, 1, 1, 0, 0, 0, 1, 1]
    got = [
        (e.kind, e.frame, e.decided_at)
        for i, p in enumerate(pattern)
        for e in causal.push(i, bool(p))
    ]
    # a one-frame blip is no onset, a one-frame drop-out no release
    assert got == [("onset", 3, 4), ("release", 9, 10), ("onset", 12, 13)]


def test_an_unstructured_reference_cloud_too():
    depths = [0.0, 0.0, -0.006, -0.010, -0.010, 0.0, 0.0]
    scenes = [
        dented_sheet(
            [Bump((0.0, 0.0), d, (0.015, 0.015))] if d else [],
            size=(0.16, 0.16),
            noise=0.0003,
            jitter=0.0,
            rng=100 + i,
        )
        for i, d in enumerate(depths)
    ]
    ref = scenes[0].cloud
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        offline = analyze_sequence([s.cloud for s in scenes], reference=ref)
        m = Monitor(reference=ref)
        ups = [m.update(s.cloud) for s in scenes]
    assert (
        [u.summary.n_deformations for u in ups]
        == [f.n_deformations for f in offline.frames]
        == [0, 0, 1, 1, 1, 0, 0]
    )
    assert [(e.kind, e.frame) for e in m.events] == [("onset", 2), ("release", 5)]
    assert all(u.latency_ms > 0 for u in ups)
    # without a reference the dents are still found, but no contact is claimed ("no reference: no onset")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bare = Monitor()
        found = [bare.update(s.cloud).summary.n_deformations for s in scenes]
    assert sum(found) >= 3 and bare.events == []


def test_bad_reference_says_what_to_give():
    with pytest.raises(ValueError, match="frame index"):
        Monitor(reference=3)
    with pytest.raises(ValueError, match="first:N"):
        Monitor(reference="last")
