"""The change gate (curvskel.core._gate): a fixed camera's frame analysed only where it changed."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from curvskel import Monitor, analyze
from curvskel._kernels.changetiles import ABS_DIFF, COUNT, NEW, PAIRS, SUM, UNMATCHED, tile_sums
from curvskel._kernels.changetiles_numpy import tile_sums_numpy
from curvskel.core.change import pixel_reference
from curvskel.core.scale import choose_radius, choose_window
from curvskel.simulate import Camera, FlatPunch, Sheet, Sphere, Trajectory, simulate_sequence

N_REF = 3


def _press(depth, indenter=None, frames=8):
    """Frames of a 320 x 240 camera over a 20 cm sheet (depth noise 1.5e-3 z^2), pressed ``depth``
    deep; frames 0-2 are before contact, 5-6 at the full depth."""
    traj = Trajectory(
        n_frames=frames, approach=3, press=2, hold=2, release=frames - 7, max_depth=depth
    )
    return simulate_sequence(
        [indenter or Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        camera=Camera(depth_noise=1.5e-3),
    )


@pytest.fixture(scope="module")
def press():
    sim = _press(0.006)
    ref = pixel_reference([f.cloud for f in sim.frames[:N_REF]])
    base = sim.frames[0].cloud
    return sim, ref, base


def _both(cloud, ref, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(cloud, reference=ref, **kw), analyze(cloud, reference=ref, gate=False, **kw)


def _iou(a, b):
    a, b = a >= 0, b >= 0
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


def test_tile_sums_is_numpy():
    rng = np.random.default_rng(3)
    h, w, tile = 23, 31, 4
    pts = rng.normal(size=(h * w, 3))
    fv, rv = rng.random(h * w) > 0.1, rng.random(h * w) > 0.1
    n = rng.normal(size=(h * w, 3))
    off = rng.normal(size=h * w)
    disp, sums = np.empty(h * w), np.empty((-(-h // tile), -(-w // tile), 6))
    tile_sums(pts, fv, rv, n, off, h, w, tile, disp, sums)
    both = fv & rv
    ref = np.where(both, np.einsum("ij,ij->i", pts, n) - off, np.nan)
    np.testing.assert_allclose(disp, ref, rtol=0, atol=1e-12)
    d = ref.reshape(h, w)
    dx = np.abs(np.diff(d, axis=1))  # the pair is counted at its right pixel
    dy = np.abs(np.diff(d, axis=0))  # ... and at its lower one
    adx, ady = np.zeros((h, w)), np.zeros((h, w))
    adx[:, 1:], ady[1:, :] = np.nan_to_num(dx), np.nan_to_num(dy)
    pairs = np.zeros((h, w))
    pairs[:, 1:] += np.isfinite(dx)
    pairs[1:, :] += np.isfinite(dy)
    for i in range(sums.shape[0]):
        for j in range(sums.shape[1]):
            sl = np.s_[i * tile : (i + 1) * tile, j * tile : (j + 1) * tile]
            assert sums[i, j, SUM] == pytest.approx(np.nansum(d[sl]), abs=1e-12)
            assert sums[i, j, COUNT] == np.count_nonzero(both.reshape(h, w)[sl])
            assert sums[i, j, ABS_DIFF] == pytest.approx((adx + ady)[sl].sum(), abs=1e-12)
            assert sums[i, j, PAIRS] == pairs[sl].sum()
            assert sums[i, j, UNMATCHED] == np.count_nonzero((fv != rv).reshape(h, w)[sl])
            assert sums[i, j, NEW] == np.count_nonzero((fv & ~rv).reshape(h, w)[sl])


def _tile_inputs(kind, h, w, seed):
    """Inputs of :func:`tile_sums`: a frame and a reference of ``h`` x ``w`` pixels."""
    rng = np.random.default_rng(seed)
    pts, n, off = rng.normal(size=(h * w, 3)), rng.normal(size=(h * w, 3)), rng.normal(size=h * w)
    fv, rv = rng.random(h * w) > 0.1, rng.random(h * w) > 0.1
    if kind == "sheet":  # a valid blob (the sheet in view), small depth changes and dropouts
        ii, jj = np.divmod(np.arange(h * w), w)
        inside = (ii - h / 2) ** 2 + (jj - w / 3) ** 2 < (min(h, w) / 2.5) ** 2
        fv, rv = inside & (rng.random(h * w) > 0.02), inside & (rng.random(h * w) > 0.02)
        pts = np.c_[jj * 1e-3, ii * 1e-3, 0.5 + rng.normal(0, 1e-3, h * w)]
        n = np.tile([0.01, -0.02, 1.0], (h * w, 1)) / np.sqrt(1.0005)
        off = pts @ n[0] + rng.normal(0, 1e-4, h * w)
    elif kind == "quantized":  # ties: displacements on a coarse grid, exact zeros and -0.0
        pts, n = np.round(pts * 4) / 4, np.round(n * 2) / 2
        off = np.round(off * 2) / 2
        off[::7] = -0.0
    elif kind == "all":
        fv[:], rv[:] = True, True
    elif kind == "none":
        fv[:] = False
    return pts, fv, rv, n, off


@pytest.mark.parametrize(
    "kind,h,w,tile",
    [
        ("random", 23, 31, 4),
        ("random", 40, 40, 8),
        ("random", 7, 5, 9),  # one tile larger than the image
        ("sheet", 60, 80, 7),
        ("sheet", 97, 130, 17),
        ("quantized", 33, 29, 5),
        ("all", 24, 36, 6),
        ("none", 16, 16, 4),
    ],
)
def test_tile_sums_is_its_numpy_peer_exactly(kind, h, w, tile):
    """The kernel and its numpy peer: the same floats, on several images."""
    for seed in range(3):
        args = _tile_inputs(kind, h, w, seed) + (h, w, tile)
        shape = (-(-h // tile), -(-w // tile), 6)
        disp, sums = np.empty(h * w), np.empty(shape)
        disp_np, sums_np = np.full(h * w, 7.0), np.full(shape, 7.0)
        tile_sums(*args, disp, sums)
        tile_sums_numpy(*args, disp_np, sums_np)
        assert np.array_equal(disp, disp_np, equal_nan=True)
        assert np.array_equal(sums, sums_np)
        assert np.array_equal(np.signbit(sums), np.signbit(sums_np))


def test_tile_sums_is_its_numpy_peer_on_a_frame(press):
    """The same on the simulated press: a reference's normals and offsets, a frame pressed."""
    from curvskel.core._gate import _model

    sim, ref, _ = press
    h, w = ref.shape
    for window in (7, 17):
        m = _model(ref, {"window": window}, window)
        shape = (-(-h // m.tile), -(-w // m.tile), 6)
        for k in (2, 6):
            cloud = sim.frames[k].cloud
            args = (cloud.points, cloud.valid, m.valid, m.normals, m.offset, h, w, m.tile)
            disp, sums, disp_np, sums_np = (
                np.empty(h * w),
                np.empty(shape),
                np.empty(h * w),
                np.empty(shape),
            )
            tile_sums(*args, disp, sums)
            tile_sums_numpy(*args, disp_np, sums_np)
            assert np.array_equal(disp, disp_np, equal_nan=True)
            assert np.array_equal(sums, sums_np)


@pytest.mark.parametrize("scale", ["radius", "window"])
def test_gated_press_is_the_ungated_analysis(press, scale):
    sim, ref, base = press
    choose = choose_radius if scale == "radius" else choose_window
    ch = choose(base.points, valid=base.valid, rng=0, shape=base.shape)
    for k in (4, 6):  # pressing, and at the full depth
        g, u = _both(sim.frames[k].cloud, ref, scale=ch)
        gate = g.parameters["change"]["gate"]
        assert gate["applied"] and not gate["idle"] and gate["crops"]
        assert u.parameters["change"]["gate"] == {"applied": False, "why": "gate=False"}
        assert g.n_deformations == u.n_deformations >= 1
        assert _iou(g.region, u.region) >= 0.95
        for a, b in zip(g.deformations, u.deformations, strict=True):
            assert a.description.depth == pytest.approx(b.description.depth, rel=0.02)
            assert a.description.area == pytest.approx(b.description.area, rel=0.05)
            spacing = g.parameters["spacing"]
            assert np.linalg.norm(np.subtract(a.critical_xyz, b.critical_xyz)) <= 3 * spacing
        # the displacement is the ungated one wherever both compared the pixel
        both = np.isfinite(g.displacement) & np.isfinite(u.displacement)
        assert both.sum() >= 0.95 * np.isfinite(u.displacement).sum()
        np.testing.assert_allclose(g.displacement[both], u.displacement[both], atol=1e-12)
        # and against the truth: the deepest point within the depth noise of the simulated press
        truth = abs(sim.frames[k].truth["deformations"][0]["depth"])
        assert abs(g.deformations[0].description.depth) == pytest.approx(truth, rel=0.1)


def test_idle_frame_is_gated_and_cheap_arrays(press):
    sim, _, base = press
    ref = pixel_reference([f.cloud for f in sim.frames[:2]])
    ch = choose_window(base.points, valid=base.valid, rng=0, shape=base.shape)
    assert not sim.frames[2].truth["deformations"]
    g, u = _both(sim.frames[2].cloud, ref, scale=ch)  # no contact yet: noise only
    gate = g.parameters["change"]["gate"]
    assert (
        gate["applied"]
        and gate["idle"]
        and gate["crops"] == []
        and gate["max_sigmas"] < gate["threshold_sigmas"]
    )
    assert g.n_deformations == 0 == u.n_deformations
    assert (g.region < 0).all() and not g.boundary.any()
    # the frame's own displacement (as the ungated analysis measures it), the reference's curvature
    both = np.isfinite(g.displacement) & np.isfinite(u.displacement)
    np.testing.assert_allclose(g.displacement[both], u.displacement[both], atol=1e-12)
    np.testing.assert_array_equal(g.cloud.points, sim.frames[2].cloud.points)
    assert g.curvature.curvature.shape == (g.cloud.n_points,)


def test_reference_against_itself_is_idle(press):
    _, ref, base = press
    ch = choose_radius(base.points, valid=base.valid, rng=0, shape=base.shape)
    g, u = _both(ref.cloud(), ref, scale=ch)
    assert g.parameters["change"]["gate"]["idle"]
    assert g.n_deformations == 0 == u.n_deformations
    np.testing.assert_allclose(
        np.nan_to_num(g.displacement), np.nan_to_num(u.displacement), atol=1e-12
    )


@pytest.mark.parametrize(
    "indenter,depths",
    [
        (Sphere(0.02), (0.0008, 0.0013, 0.0016, 0.002)),
        (Sphere(0.08), (0.0005, 0.0008, 0.0012)),
        (FlatPunch(0.03), (0.0005, 0.0008, 0.0012)),
    ],
)
def test_gate_keeps_what_the_analysis_finds_at_its_limit(indenter, depths):
    """Presses from below the ungated analysis's detection limit to just above it: wherever the
    ungated analysis finds the press the gate does too, the same; and the gate opens before the
    analysis can find anything (it is the more sensitive test)."""
    found, opened_below = [], False
    for depth in depths:
        sim = _press(depth, indenter)
        ref = pixel_reference([f.cloud for f in sim.frames[:N_REF]])
        base = sim.frames[0].cloud
        ch = choose_radius(base.points, valid=base.valid, rng=0, shape=base.shape)
        g, u = _both(sim.frames[6].cloud, ref, scale=ch)
        gate = g.parameters["change"]["gate"]
        if u.n_deformations:
            assert not gate["idle"]
            assert g.n_deformations == u.n_deformations
            assert _iou(g.region, u.region) >= 0.95
            assert g.deformations[0].description.depth == pytest.approx(
                u.deformations[0].description.depth, rel=0.02
            )
            found.append(depth)
        elif not gate["idle"]:
            opened_below = True
    assert found and found[0] > depths[0]  # the limit is inside the range tested
    assert opened_below


def test_monitor_gate_off_is_recorded(press):
    sim, _, _ = press
    for gate in (True, False):
        m = Monitor(reference=f"first:{N_REF}", window="auto", gate=gate)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for f in sim.frames[: N_REF + 1]:
                r = m.update(f.cloud)
        rec = r.analysis.parameters["change"]["gate"]
        assert rec["applied"] is gate
        assert m.parameters["options"]["gate"] is gate


def test_tool_in_view_gated_is_the_ungated_analysis():
    """The reference shows the tool above the sheet (two surfaces): the crop is the whole view,
    with invalid pixels around it, and the frame's segmentation is the whole frame's."""
    import math

    from curvskel.simulate import Fingertip

    traj = Trajectory(n_frames=16, approach=2, press=6, hold=4, release=4, max_depth=0.008)
    sim = simulate_sequence(
        [Fingertip(0.008, 0.04)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        show_indenter=True,
        camera=Camera(depth_noise=1.5e-3, tilt=math.radians(40)),
    )
    ref = pixel_reference([sim.frames[0].cloud])
    base = sim.frames[0].cloud
    ch = choose_radius(base.points, valid=base.valid, rng=0, shape=base.shape)
    found = 0
    for k in (8, 10):
        g, u = _both(sim.frames[k].cloud, ref, scale=ch)
        found += u.n_deformations
        gate = g.parameters["change"]["gate"]
        assert "whole_view" in gate and not gate["idle"]
        assert g.n_deformations == u.n_deformations
        assert g.rejected == u.rejected
        np.testing.assert_array_equal(g.region, u.region)
    assert found >= 1
