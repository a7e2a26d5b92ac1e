"""The band beside an occluding edge where a depth camera misreads depth (core/_edge_band.py).

References: frames built here with a known misreading (none, or one of a known width beside
a box and its shadow), and the real mOSD frame whose table pixels beside a box read a
thin "dent" (test9).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import curvskel
from curvskel.cloud import PointCloud
from curvskel.core._edge_band import BAND_MAX_PX, edge_band
from curvskel.core._shadow import shadows

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data"
H, W, F = 240, 320, 300.0
SIGMA = 1e-3  # 1 mm along the ray at 1 m


def _frame(misread=(), seed=0, dent=None):
    """A table 1 m away, a box 0.8 m away in front of it and the box's shadow (6 invalid
    pixels to its right) on it; the table's pixels ``k`` pixels from the box or the shadow
    (chessboard, from 0) read ``misread[k]`` noise deviations too far. ``dent``: ``(u, v,
    depth, radius_px)`` of a Gaussian dent in the table."""
    gen = np.random.default_rng(seed)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    box = (u >= 100) & (u < 180) & (v >= 60) & (v < 160)
    shadow = (u >= 180) & (u < 186) & (v >= 60) & (v < 160)
    z = np.where(box, 0.8, 1.0)
    if dent is not None:
        du, dv, depth, r = dent
        z = z + np.where(box, 0.0, depth * np.exp(-((u - du) ** 2 + (v - dv) ** 2) / (2 * r * r)))
    # distance of each table pixel from the box and the shadow (chessboard, 0 beside them)
    gu = np.maximum(np.maximum(100 - 1 - u, u - 186), 0)
    gv = np.maximum(np.maximum(60 - 1 - v, v - 160), 0)
    k = np.maximum(gu, gv).astype(int)
    for i, m in enumerate(misread):
        z = np.where(~box & ~shadow & (k == i), z + m * SIGMA, z)
    rays = np.stack([(u - W / 2 + 0.5) / F, (v - H / 2 + 0.5) / F, np.ones_like(u)], axis=-1)
    pts = rays * z[..., None]
    r = np.linalg.norm(pts, axis=-1, keepdims=True)
    pts = pts * (1 + gen.normal(0, SIGMA, (H, W, 1)) / r)
    pts = pts.reshape(-1, 3)
    invalid = shadow.reshape(-1)
    pts[invalid] = np.nan
    labels = np.where(box, 1, 0).reshape(-1).astype(np.int32)
    labels[invalid] = -1
    return PointCloud(pts, ~invalid, shape=(H, W), viewpoint=np.zeros(3)), labels


def _band(cloud, labels):
    return edge_band(cloud, labels, *shadows(cloud, labels))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_frame_with_independent_pixel_noise_has_no_band(seed):
    band, width = _band(*_frame(seed=seed))
    assert band is None and width == 0


@pytest.mark.parametrize("misread", [(4.0, 2.5, 1.5), (-3.0, -2.0), (6.0, 4.0, 3.0, 2.0, 1.5)])
def test_the_band_is_as_wide_as_the_misreading(misread):
    cloud, labels = _frame(misread)
    band, width = _band(cloud, labels)
    assert width == len(misread)
    assert band is not None and not band[labels == 1].any()  # the box's own pixels are not in it
    # the table's pixels beside the box and beside its shadow are (the first ring of each)
    v, u = np.divmod(np.arange(H * W), W)
    assert band[(u == 99) & (v >= 60) & (v < 160)].all()
    assert band[(u == 186) & (v >= 60) & (v < 160)].all()
    assert not band[(u == 99 - len(misread)) & (v >= 70) & (v < 150)].any()


def test_a_noiseless_frame_has_no_band_a_misread_one_has():
    """Without noise the interior fit's residuals are rounding (1e-13 of the range): no band;
    a misreading of 0.1 mm over 2 pixels is one."""
    import dataclasses

    cloud, labels = _frame()
    v, u = np.divmod(np.arange(H * W), W)
    box = (labels == 1).reshape(H, W)
    z = np.where(box, 0.8, 1.0).reshape(-1)
    rays = np.column_stack([(u - W / 2 + 0.5) / F, (v - H / 2 + 0.5) / F, np.ones(H * W)])
    clean = rays * z[:, None]
    clean[~cloud.valid] = np.nan
    noiseless = dataclasses.replace(cloud, points=clean)
    assert _band(noiseless, labels) == (None, 0)
    beside = (labels == 0) & (u >= 98) & (u < 100) & (v >= 60) & (v < 160)
    misread = clean.copy()
    misread[beside] *= 1 + 1e-4 / np.linalg.norm(clean[beside], axis=1, keepdims=True)
    assert _band(dataclasses.replace(cloud, points=misread), labels)[1] == 2


def test_a_misreading_within_the_noise_makes_no_band():
    band, width = _band(*_frame((0.5, 0.3)))
    assert band is None and width == 0
    assert BAND_MAX_PX >= 5  # Kinect-class correlation windows: half of 7-11 pixels


def test_no_band_without_an_organized_grid():
    import dataclasses

    cloud, labels = _frame((4.0, 2.5, 1.5))
    assert edge_band(dataclasses.replace(cloud, shape=None), labels, None, None) == (None, 0)


@pytest.mark.parametrize("window", [None, "auto"])
def test_a_misreading_wider_than_the_noise_is_no_dent_a_dent_beside_it_is(window):
    """Table pixels misread 6, 4 and 3 deviations too far over the first 3 pixels beside the
    box and its shadow: read as 3 dents without the band, none with it. A 6 mm dent 30
    pixels wide just beside the box is still found, on its own points, with its depth (the
    dent's deepest point lies 20 pixels from the box, beyond the band)."""
    import curvskel.core.scene as scene

    misread = (6.0, 4.0, 3.0)
    a = curvskel.analyze(_frame(misread)[0], window=window)
    assert a.parameters["scene"]["edge_band_px"] == 3
    assert a.n_deformations == 0
    cloud, _ = _frame(misread, dent=(80, 110, 0.006, 15))
    found = curvskel.analyze(cloud, window=window)
    assert found.n_deformations >= 1
    assert all(d.description.kind == "dent" for d in found.deformations)
    v, u = np.divmod(np.arange(H * W), W)
    inside = (u - 80) ** 2 + (v - 110) ** 2 < (3 * 15) ** 2
    assert all(inside[d.region.indices].mean() > 0.9 for d in found.deformations)
    deepest = min(d.description.depth for d in found.deformations)
    assert -0.0069 < deepest < -0.0051
    # the same frames without the band: the misreading is reported
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scene, "edge_band", lambda *args, **kwargs: (None, 0))
        assert curvskel.analyze(_frame(misread)[0], window=window).n_deformations >= 1


@pytest.mark.skipif(not (DATA / "pcl_data_mosd").is_dir(), reason="../shared/data absent")
def test_the_mosd_table_misread_beside_a_box_is_no_dent():
    """mOSD test9: the table's pixels beside the back box's corner and its shadow read up to
    8 mm too far over 3 pixels; before the band that was reported as an 8.2 mm dent."""
    from curvskel.io import read_cloud

    cloud = read_cloud(DATA / "pcl_data_mosd" / "test9.pcd")
    a = curvskel.analyze(cloud)
    assert 2 <= a.parameters["scene"]["edge_band_px"] <= 5
    assert a.n_deformations == 0
