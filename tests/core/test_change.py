"""A fixed camera against its undeformed frames: pixel against pixel along the ray."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cloud import PointCloud
from curvskel.core.change import depth_step, pixel_reference
from curvskel.io import read_cloud

H, W, F = 120, 160, 140.0
KINECT = 1.4e-3  # sigma = k z^2 along the ray


def _rays():
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    return np.column_stack(
        [((u - (W - 1) / 2) / F).ravel(), ((v - (H - 1) / 2) / F).ravel(), np.ones(H * W)]
    )


def _frame(z):
    """An organized frame of a camera at the origin looking down +z, depth ``z`` per pixel."""
    pts = _rays() * np.asarray(z, dtype=np.float64)[:, None]
    return PointCloud(pts, np.isfinite(pts).all(axis=1), shape=(H, W), viewpoint=np.zeros(3))


def _sheet_depth(dent=0.0, sigma_px=10.0, centre=(60, 80)):
    """A sheet 0.5 m ahead, pressed (away from the camera) by a Gaussian ``dent`` deep in depth."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    g = np.exp(-((v - centre[0]) ** 2 + (u - centre[1]) ** 2) / (2 * sigma_px**2)).ravel()
    return 0.5 + dent * g


def _noisy(cloud, seed):
    r = np.linalg.norm(cloud.points, axis=1)
    z = cloud.points[:, 2]
    r2 = r + KINECT * z * z * np.random.default_rng(seed).standard_normal(len(r))
    return dataclasses.replace(cloud, points=cloud.points * (r2 / r)[:, None])


def _analyze(cloud, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(cloud, **kw)


def _rounded(c, step=1e-3):
    z = c.points[:, 2]
    return dataclasses.replace(c, points=c.points * (np.round(z / step) * step / z)[:, None])


def test_a_frame_against_itself_finds_nothing():
    frame = _noisy(_frame(_sheet_depth(0.004)), 1)
    result = _analyze(frame, reference=frame)
    assert result.n_deformations == 0
    assert result.parameters["change"]["kind"] == "pixels"
    # quantized depth (every real camera's): the reference is the pixel itself, the difference exactly 0
    frame = _rounded(frame)
    result = _analyze(frame, reference=frame)
    assert result.n_deformations == 0
    assert np.all(result.displacement[frame.valid] == 0.0)


def test_displacement_is_the_normal_component_of_the_ray_difference():
    """A head-on flat sheet: the normal is the optical axis, so the displacement is the depth change."""
    ref = _frame(_sheet_depth())
    dent = _frame(_sheet_depth(0.006))
    result = _analyze(dent, reference=ref)
    truth = -(dent.points[:, 2] - ref.points[:, 2])  # away from the camera: negative
    np.testing.assert_allclose(result.displacement, truth, atol=2e-6)
    result = _analyze(_noisy(dent, 2), reference=_noisy(ref, 1))
    assert result.n_deformations == 1
    d = result.deformations[0].description
    assert d.kind == "dent" and d.depth == pytest.approx(-0.006, rel=0.05)


def test_self_plus_fresh_noise_finds_nothing():
    ref = _noisy(_frame(_sheet_depth()), 1)
    for seed in (2, 3):
        assert _analyze(_noisy(ref, seed), reference=ref).n_deformations == 0


def test_an_occluder_is_left_out_and_counted_a_bulge_is_measured():
    ref = _noisy(_frame(_sheet_depth()), 1)
    z = ref.points[:, 2].copy()
    v, u = np.mgrid[0:H, 0:W]
    finger = ((v - 60) ** 2 + (u - 50) ** 2 <= 12**2).ravel()
    z_f = np.where(finger, z - 0.03, z)  # a surface 3 cm in front of the sheet: a depth jump
    frame = dataclasses.replace(ref, points=ref.points * (z_f / z)[:, None])
    result = _analyze(frame, reference=ref)
    assert result.parameters["change"]["n_occluded"] == int(finger.sum())
    assert result.parameters["change"]["n_occluders"] == 1
    assert result.n_deformations == 0
    assert not result.cloud.valid[finger].any()
    # the same height rising smoothly from the sheet is a bulge, not an occluder
    bump = _frame(_sheet_depth(-0.01, sigma_px=8.0, centre=(60, 50)))
    bumped = _noisy(
        dataclasses.replace(ref, points=ref.points * (bump.points[:, 2] / 0.5)[:, None]), 4
    )
    result = _analyze(bumped, reference=ref)
    assert result.parameters["change"]["n_occluded"] == 0
    assert result.n_deformations == 1 and result.deformations[0].description.kind == "bulge"


def test_the_reference_surface_beside_another_surface_is_the_sheets_own():
    """A rod 14 cm in front of the sheet, static: a frame with fresh noise against the reference
    moves no sheet pixel beyond the noise of the difference. A pixel window beside the rod holds
    the rod's pixels; their centroid lay off the sheet by their depth, which read as 7 mm of
    displacement beside the rod (base fcc7f4d: 28-61 pixels past 6 sigma)."""
    v, u = np.mgrid[0:H, 0:W]
    sigma = KINECT * 0.5**2  # one pixel's range noise on the sheet
    for half in (8, 20):
        rod = ((np.abs(v - 60) <= half) & (np.abs(u - 80) <= half // 2)).ravel()
        z = np.where(rod, 0.36, _sheet_depth())
        result = _analyze(_noisy(_frame(z), 2), reference=_noisy(_frame(z), 1), window=9)
        d = result.displacement[np.isfinite(result.displacement) & ~rod]
        # the difference of two pixels' noise, sqrt(2) sigma, over ~19 000 pixels: within 6 sigma
        assert np.abs(d).max() < 6.0 * sigma, half
        assert result.n_deformations == 0


def _captures(z, seeds, smooth=0.0, scale_px=10.0):
    """Captures of the static depth ``z``: Kinect-class noise along the ray, plus a smooth part
    (Gaussian-filtered, ``smooth`` times the white sigma), new in every capture."""
    from scipy.ndimage import gaussian_filter

    out = []
    for seed in seeds:
        c = _frame(z)
        rng = np.random.default_rng(seed)
        field = gaussian_filter(rng.standard_normal((H, W)), scale_px).ravel()
        dr = (
            KINECT
            * c.points[:, 2] ** 2
            * (rng.standard_normal(H * W) + smooth * field / field.std())
        )
        r = np.linalg.norm(c.points, axis=1)
        out.append(dataclasses.replace(c, points=c.points * ((r + dr) / r)[:, None]))
    return out


def test_smoothing_excess_is_the_share_of_the_noise_smoothing_keeps():
    """``PixelReference.excess`` against its plain value: white noise of unit variance keeps g**2
    of it after the footprint's smoothing (g measured on white noise here), a smooth field of
    variance a**2 nearly all, and neighbouring pixels' differences see the white part only; the
    smoothed sigma over g times that one is then sqrt(g**2 + a**2) / g (the field's own
    smoothing loss and neighbour differences, a few per cent, left out)."""
    from scipy.ndimage import uniform_filter

    from curvskel.core.footprint import SMOOTHING_PASSES

    w = np.random.default_rng(3).standard_normal((H, W))
    s = w
    for _ in range(SMOOTHING_PASSES):
        s = uniform_filter(s, size=3, mode="nearest")
    g = s[8:-8, 8:-8].std() / w.std()
    z = _sheet_depth()
    white = pixel_reference(_captures(z, range(5)))
    assert 1.0 <= white.excess < 1.1
    for a in (0.5, 1.0):
        smooth = pixel_reference(_captures(z, range(5), smooth=a))
        want = np.sqrt(g * g + a * a) / g
        assert smooth.excess == pytest.approx(want, rel=0.15), a
    assert pixel_reference(_captures(z, [0])).excess is None


def test_a_press_that_moves_most_of_the_view_is_found_against_the_measured_noise():
    """A broad dent (a Gaussian 50 pixels wide on a 120 x 160 frame, its middle hidden by the
    tool) moves most of the sheet: the spread of its own displacement is the press's, not the
    noise's, and a candidate test against that spread finds none. Against the noise the
    camera's pixels measure, with what five undeformed frames show of its correlated part, it
    is one dent as deep as its deepest visible point, within two pixels' noise (base fcc7f4d: 0 of 4
    such dents, 1.5-4 mm deep). Captures whose noise has a smooth part as large as the white
    one show nothing against their reference, nor against one capture (whose own spread stands
    for that part)."""
    v, u = np.mgrid[0:H, 0:W]
    hidden = ((v - 60) ** 2 + (u - 80) ** 2 <= 15**2).ravel()
    ref = pixel_reference(_captures(_sheet_depth(), range(1, 6)))
    (dent,) = _captures(_sheet_depth(0.003, sigma_px=50.0), [9])
    pts = np.where(hidden[:, None], np.nan, dent.points)
    frame = dataclasses.replace(dent, points=pts, valid=dent.valid & ~hidden)
    result = _analyze(frame, reference=ref)
    assert result.n_deformations == 1
    d = result.deformations[0].description
    seen = 0.003 * np.exp(-(15.0**2) / (2 * 50.0**2))  # at the edge of the hidden disc
    sigma = KINECT * 0.5**2
    assert d.kind == "dent" and abs(-d.depth - seen) < 2.0 * sigma
    captures = _captures(_sheet_depth(), range(20, 27), smooth=1.0)
    smooth_ref = pixel_reference(captures[:5])
    for frame in captures[5:]:
        assert _analyze(frame, reference=smooth_ref).n_deformations == 0
        assert _analyze(frame, reference=captures[0]).n_deformations == 0


def test_depth_step_found_in_rounded_depth():
    z = 0.5 + 0.05 * np.random.default_rng(0).random(20_000)
    assert np.median(depth_step(np.round(z / 1e-3) * 1e-3)) == pytest.approx(1e-3, rel=1e-6)
    assert np.median(depth_step(z)) < 1e-5


def test_rounded_frame_against_its_rounded_reference_finds_nothing():
    ref = _noisy(_frame(_sheet_depth()), 1)
    rounded = _rounded
    assert _analyze(rounded(_noisy(ref, 2)), reference=rounded(ref)).n_deformations == 0
    # a 4 mm press on rounded depth is still found, its depth within a step
    pressed = dataclasses.replace(ref, points=ref.points * (_sheet_depth(0.004) / 0.5)[:, None])
    result = _analyze(rounded(_noisy(pressed, 3)), reference=rounded(ref))
    assert result.n_deformations == 1
    assert result.deformations[0].description.depth == pytest.approx(-0.004, abs=1e-3)


def test_pixel_reference_median_and_spread_over_frames_with_flicker():
    base = _frame(_sheet_depth())
    frames = [_noisy(base, s) for s in range(7)]
    flicker = np.zeros(H * W, dtype=bool)
    flicker[::37] = True
    frames[3] = dataclasses.replace(
        frames[3],
        points=np.where(flicker[:, None], np.nan, frames[3].points),
        valid=frames[3].valid & ~flicker,
    )
    # one frame reads another surface 5 cm nearer at some pixels: flicker, left out
    far = np.zeros(H * W, dtype=bool)
    far[5::41] = True
    frames[5] = dataclasses.replace(
        frames[5], points=frames[5].points * np.where(far, 0.9, 1.0)[:, None]
    )
    ref = pixel_reference(frames)
    r = np.stack([np.linalg.norm(f.points, axis=1) for f in frames])
    r[3, flicker] = np.nan
    med = np.nanmedian(r, axis=0)
    # Float depth: no step
    keep = np.abs(r - med) <= 4 * 1.4826 * np.nanmedian(np.abs(r - med), axis=0)
    assert not keep[5, far].any()  # the other surface is left out
    r = np.where(keep, r, np.nan)
    np.testing.assert_allclose(np.linalg.norm(ref.points, axis=1), np.nanmean(r, axis=0), rtol=1e-9)
    np.testing.assert_allclose(ref.spread, np.nanstd(r, axis=0, ddof=1), rtol=1e-6)
    assert ref.valid.all()  # a pixel missing from 1 of 7 frames is still seen
    # its scale: the noise added (k z^2 along the ray, z = 0.5), as the same trimmed deviation of 7
    # Gaussian readings gives it (Monte Carlo)
    x = np.random.default_rng(5).standard_normal((100_000, 7))
    m = np.median(x, axis=1, keepdims=True)
    x = np.where(
        np.abs(x - m) <= 4 * 1.4826 * np.median(np.abs(x - m), axis=1, keepdims=True), x, np.nan
    )
    expected = np.median(np.nanstd(x, axis=1, ddof=1))
    assert np.median(ref.spread) / (KINECT * 0.25) == pytest.approx(expected, rel=0.05)


def test_sequence_first_n_keeps_the_reference_frames_with_nothing_found(tmp_path):
    from curvskel.sequence import analyze_sequence

    base = _frame(_sheet_depth())
    frames = [_noisy(base, s) for s in range(5)]
    frames += [_noisy(_frame(_sheet_depth(d)), 10 + i) for i, d in enumerate((0.003, 0.006))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence(frames, reference="first:5")
        same = analyze_sequence(frames, reference=frames[:5])
    assert [f.n_deformations for f in seq.frames] == [0, 0, 0, 0, 0, 1, 1]
    assert seq.onset == 5 and seq.parameters["reference"] == "first:5"
    assert [f.n_deformations for f in same.frames] == [0, 0, 0, 0, 0, 1, 1]
    assert seq.frames[0].displacement["occluded"] == 0
    with pytest.raises(ValueError, match="first:N"):
        analyze_sequence(frames, reference="first:x")


@pytest.mark.parametrize(
    "name", ["pcl_data_mosd/test0.pcd", "pcl_test/table_scene_mug_stereo_textured.pcd"]
)
def test_real_frames_against_themselves_and_fresh_noise(shared_data, name):
    cloud = read_cloud(shared_data / name)
    assert _analyze(cloud, reference=cloud).n_deformations == 0
    noisy = _noisy(
        dataclasses.replace(cloud, points=np.where(cloud.valid[:, None], cloud.points, 1.0)), 1
    )
    noisy = dataclasses.replace(noisy, points=np.where(cloud.valid[:, None], noisy.points, np.nan))
    assert _analyze(noisy, reference=cloud).n_deformations == 0


def test_depth_tiff_is_its_own_reference_on_the_command_line(shared_data, tmp_path):
    from curvskel.cli import main

    folder = shared_data / "pcl_test" / "grabber_sequences"
    tiff = folder / "frame_20121214T142255.814212_depth.tiff"
    out = tmp_path / "r"
    code = main(
        [
            "analyze",
            str(tiff),
            "--intrinsics",
            str(folder / "frame_20121214T142255.814212.xml"),
            "--reference",
            str(tiff),
            "--decimate",
            "2",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["n_deformations"] == 0 if "n_deformations" in doc else doc["deformations"] == []
    assert doc["parameters"]["change"]["kind"] == "pixels"


def test_sequence_summary_line_says_why_there_is_no_onset():
    from curvskel._cli_reference import _events_line
    from curvskel.sequence import analyze_sequence

    frames = [_noisy(_frame(_sheet_depth(d)), s) for s, d in enumerate((0.0, 0.0, 0.006))]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = analyze_sequence(frames)
        against = analyze_sequence(frames, reference="first:2")
    line = _events_line(plain)
    assert line.startswith("no reference: no onset") and "None" not in line
    line = _events_line(against)
    assert (
        line.startswith("contact onset at frame 2") and "no release" in line and "None" not in line
    )


def _camera_moved(c, rotation, translation):
    """The frame a camera moved by ``(rotation, translation)`` sees of the scene of organized frame
    ``c``: its points re-projected into the pixel grid (nearest point per pixel), with the pinhole
    fitted to the frame's own pixels."""
    h, w = c.shape
    v, u = np.mgrid[0:h, 0:w]
    ok = c.valid
    p = c.points[ok]
    fx, cx = np.linalg.lstsq(
        np.column_stack([p[:, 0] / p[:, 2], np.ones(len(p))]), u.ravel()[ok], rcond=None
    )[0]
    fy, cy = np.linalg.lstsq(
        np.column_stack([p[:, 1] / p[:, 2], np.ones(len(p))]), v.ravel()[ok], rcond=None
    )[0]
    q = (p - translation) @ rotation
    uu = np.round(fx * q[:, 0] / q[:, 2] + cx).astype(int)
    vv = np.round(fy * q[:, 1] / q[:, 2] + cy).astype(int)
    inside = (uu >= 0) & (uu < w) & (vv >= 0) & (vv < h)
    depth = np.full(h * w, np.inf)
    np.minimum.at(depth, vv[inside] * w + uu[inside], q[inside, 2])
    z = np.where(np.isfinite(depth), depth, np.nan)
    rays = np.column_stack([(u.ravel() - cx) / fx, (v.ravel() - cy) / fy, np.ones(h * w)])
    return dataclasses.replace(c, points=rays * z[:, None], valid=np.isfinite(z))


def test_a_moved_camera_is_reported_and_aligned(shared_data):
    from scipy.spatial.transform import Rotation

    from curvskel.nominal import analyze_against

    cloud = read_cloud(shared_data / "pcl_data_mosd" / "test0.pcd")
    moved = _camera_moved(
        cloud, Rotation.from_euler("y", 1.0, degrees=True).as_matrix(), np.array([0.01, 0, 0])
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = analyze(moved, reference=cloud)
    motion = result.parameters["change"]["motion"]
    assert motion["rigid_motion_suspected"] and motion["moved_share"] > 0.25
    assert sum("moved against the reference" in str(w.message) for w in caught) == 1
    # the static frame is no motion
    assert not _analyze(cloud, reference=cloud).parameters["change"]["motion"][
        "rigid_motion_suspected"
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        aligned = analyze_against(moved, cloud, align=True)
    assert aligned.parameters["alignment"] is not None
    assert aligned.n_deformations == 0


def test_joint_graph_keeps_edges_within_one_surface_of_both_images_away_from_their_borders():
    """Brute force against :meth:`PixelReference.joint`: an edge is kept where both its pixels
    carry one label in the reference and one in the frame, and neither has a valid pixel of
    another label (or of none) within the crease probe's step, in either image."""
    from curvskel.core.adjacency import adjacency_grid
    from curvskel.core.surfaces import probe_step

    ref = _frame(_sheet_depth())
    pref = pixel_reference(ref)
    v, u = np.mgrid[0:H, 0:W]
    ref_labels = np.where(u < 70, 0, 1).ravel().astype(np.int32)  # two surfaces of the reference
    frame_labels = np.zeros(H * W, dtype=np.int32)
    frame_labels[
        ((v - 60) ** 2 + (u - 110) ** 2 <= 15**2).ravel()
    ] = -1  # an outlier patch in the frame
    pref.segment(lambda cloud: ref_labels)
    change = dataclasses.replace(pref.change(ref), surfaces=frame_labels)
    graph = adjacency_grid(ref.points, (H, W))
    joint = pref.joint(graph, change).tocoo()
    s = probe_step((H, W))

    def interior(lab):
        img = lab.reshape(H, W)
        out = np.ones((H, W), dtype=bool)
        for di in range(-s, s + 1):
            for dj in range(-s, s + 1):
                ii = np.clip(np.arange(H)[:, None] + di, 0, H - 1)
                jj = np.clip(np.arange(W)[None, :] + dj, 0, W - 1)
                out &= img[ii, jj] == img
        return (out & (img >= 0)).ravel()

    inside = interior(ref_labels) & interior(frame_labels)
    g = graph.tocoo()
    want = (
        inside[g.row]
        & inside[g.col]
        & (ref_labels[g.row] == ref_labels[g.col])
        & (frame_labels[g.row] == frame_labels[g.col])
    )
    assert want.sum() > 0.5 * g.nnz  # most of the frame stays connected
    expected = set(zip(g.row[want].tolist(), g.col[want].tolist(), strict=True))
    assert set(zip(joint.row.tolist(), joint.col.tolist(), strict=True)) == expected
    np.testing.assert_array_equal(np.sort(joint.data), np.sort(g.data[want]))


def test_the_pressing_tool_in_view_is_no_deformation_and_the_dent_is_measured_on_the_sheet():
    """A ball-ended tool (R 20 mm) drawn in a camera's frames, tilted 40 degrees, pressing a
    sheet 8 mm deep, against the first frame (the tool 5 mm above the sheet). The tool moving
    is no displacement of the sheet: before contact nothing is found (the tool's pixels are
    another surface in both images); at contact one dent, none of its points on the tool, its
    footprint overlapping the truth's on the sheet's pixels. Without the comparison within one
    surface of each image the moved tool was a 38 mm dent from the first frame on."""
    import math

    from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=8, approach=2, press=3, hold=2, release=1, max_depth=0.008)
    seq = simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        rng=1,
        camera=Camera(depth_noise=1.5e-3, tilt=math.radians(40)),
        show_indenter=True,
    )
    ref = pixel_reference(seq.frames[0].cloud)
    for k in (1, 4, 6):  # 2.5 mm above the sheet, 8 mm deep (twice)
        f = seq.frames[k]
        result = _analyze(f.cloud, reference=ref)
        if f.truth["depth_command"] <= 0:  # the tool above the sheet, moving down
            assert result.n_deformations == 0, k
            continue
        assert result.n_deformations == 1, k
        d = result.deformations[0]
        assert d.description.kind == "dent"
        found = np.zeros(len(f.labels), dtype=bool)
        found[d.region.indices] = True
        sheet = f.labels != -2
        assert not (found & ~sheet).any()
        truth = f.labels == 0
        assert (found & truth).sum() / (found | truth).sum() > 0.35, k
