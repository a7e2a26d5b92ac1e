"""Figures: each one draws what it claims, where it claims (thresholds, paths, critical points, units)."""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402

from curvskel import PointCloud, analyze  # noqa: E402
from curvskel.io.output import write_results  # noqa: E402
from curvskel.simulate import Bump, dented_sheet  # noqa: E402
from curvskel.viz._plot_data import as_view  # noqa: E402
from curvskel.viz._plot_style import level_colors  # noqa: E402
from curvskel.viz.plot import (  # noqa: E402
    plot_curvature,
    plot_deformations,
    plot_histogram,
    plot_levels,
    plot_paths,
    plot_radius_sweep,
    plot_sequence,
    plot_strip,
)


@pytest.fixture(scope="module")
def two_dents():
    scene = dented_sheet(
        [
            Bump((-0.035, 0.0), -0.008, (0.01, 0.01)),
            Bump((0.035, 0.0), -0.008, (0.013, 0.007), angle=0.4),
        ],
        size=(0.14, 0.08),
        rng=3,
    )
    result = analyze(scene.cloud)
    assert result.n_deformations == 2
    return result


@pytest.fixture(scope="module")
def flat():
    result = analyze(dented_sheet([], size=(0.08, 0.08), rng=2).cloud)
    assert result.n_deformations == 0
    return result


@pytest.fixture(scope="module")
def folder(analysis, tmp_path_factory):
    out = tmp_path_factory.mktemp("result")
    write_results(analysis, out)
    return out


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _lines(ax, prefix):
    return [ln for ln in ax.lines if (ln.get_gid() or "").startswith(prefix)]


def _threshold_line(ax, key):
    hits = [ln for ln in ax.lines if key in (ln.get_gid() or "").split("+")]
    assert len(hits) == 1, f"expected one line for {key}, got {[ln.get_gid() for ln in ax.lines]}"
    return hits[0]


# --- histogram (Fig. 2c) ---------------------------------------------------------------------


def test_histogram_threshold_lines_at_their_values(analysis):
    ax = plot_histogram(analysis)
    th = analysis.thresholds.to_dict()
    for key in ("otsu", "noise_floor", "seed", "boundary"):
        line = _threshold_line(ax, key)
        np.testing.assert_allclose(line.get_xdata(), [th[key], th[key]])
        assert f"{th[key]:.3g}" in line.get_label()
    assert "Otsu ε" in _threshold_line(ax, "otsu").get_label()
    # coincident thresholds share one line (here boundary = noise floor) rather than hiding each other
    assert len({ln.get_gid() for ln in ax.lines}) == len(ax.lines)


def test_histogram_draws_eq7_density(analysis):
    ax = plot_histogram(analysis)
    (step,) = [p for p in ax.patches if type(p).__name__ == "StepPatch"]
    values, edges = step.get_data()[:2]
    np.testing.assert_allclose(values, analysis.histogram.density)
    np.testing.assert_allclose(edges, analysis.histogram.edges)
    # Eq. (7): counts / size(P), so the drawn fractions sum to one
    assert values.sum() == pytest.approx(1.0)
    assert "curvature" in ax.get_xlabel() and "H_P" in ax.get_ylabel()
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("Otsu" in t for t in texts)


def test_histogram_log_scale(analysis):
    ax = plot_histogram(analysis, log=True)
    assert ax.get_yscale() == "log"
    assert ax.get_ylim()[0] > 0


# --- curvature map ---------------------------------------------------------------------------


def test_curvature_map_pixels_are_the_nearest_points(analysis):
    ax = plot_curvature(analysis)
    image = ax.images[-1]
    assert image.colorbar is not None
    label = image.colorbar.ax.get_ylabel()
    assert "curvature" in label and "λ0/(λ0+λ1+λ2)" in label
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]"
    assert image.get_cmap().name == "viridis"
    # oracle: every painted pixel shows the curvature of the point nearest to its centre
    img = np.ma.filled(image.get_array(), np.nan)
    x0, x1, y0, y1 = image.get_extent()
    ny, nx = img.shape
    cx = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    cy = y0 + (np.arange(ny) + 0.5) * (y1 - y0) / ny
    centres = np.column_stack([np.tile(cx, ny), np.repeat(cy, nx)])
    painted = np.isfinite(img.ravel())
    assert painted.mean() > 0.9  # a filled map, not scattered dots
    _, nearest = cKDTree(analysis.cloud.points[:, :2]).query(centres[painted])
    np.testing.assert_array_equal(img.ravel()[painted], analysis.curvature.curvature[nearest])
    assert image.get_clim() == (0.0, pytest.approx(np.nanmax(analysis.curvature.curvature)))


def test_curvature_3d_view(analysis):
    ax = plot_curvature(analysis, view="3d")
    assert ax.name == "3d"
    assert ax.get_zlabel().startswith("z [m]")
    (points,) = ax.collections
    assert points.colorbar is not None
    assert len(points.get_offsets()) == analysis.cloud.n_valid


def test_curvature_view_errors(analysis):
    with pytest.raises(ValueError, match="`view` must be 'top', '3d' or 'image'; got 'side'"):
        plot_curvature(analysis, view="side")
    with pytest.raises(ValueError, match="needs an organized cloud"):
        plot_curvature(analysis, view="image")
    fig, ax = plt.subplots()
    with pytest.raises(ValueError, match="needs a 3-D axes"):
        plot_curvature(analysis, view="3d", ax=ax)


def test_organized_cloud_as_image():
    scene = dented_sheet(size=(0.08, 0.06), jitter=0.0, offset=(0.0, 0.0, -0.5), rng=4)
    nx, ny = 41, 31  # 8 cm / 2 mm + 1, 6 cm / 2 mm + 1, row-major like a sensor grid
    grid = scene.cloud.points.reshape(ny, nx, 3).copy()
    grid[0, :5] = np.nan  # a few invalid pixels
    result = analyze(PointCloud.from_grid(grid))
    ax = plot_curvature(result, view="image")
    img = ax.images[-1].get_array()
    assert img.shape == (ny, nx)
    assert np.ma.is_masked(img[0, 0]) or np.isnan(img[0, 0])
    assert ax.get_xlabel() == "column [pixel]" and ax.get_ylabel() == "row [pixel]"
    plot_levels(result)  # the plan view also works on grids


# --- levels (Figs. 1, 2b) --------------------------------------------------------------------


def test_levels_one_legend_entry_and_colour_per_level(analysis):
    ax = plot_levels(analysis)
    n = analysis.parameters["n_levels"]
    texts = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len([t for t in texts if t.startswith("level ")]) == n
    assert texts[0].startswith("level 0 (flat)")
    edges = list(analysis.thresholds.levels)
    assert f"{edges[0]:.3g}" in texts[0] and f"{edges[-1]:.3g}" in texts[n - 1]
    # every painted pixel has the colour of its nearest point's level
    rgba = ax.images[-1].get_array()
    palette = matplotlib.colors.to_rgba_array(level_colors(n))
    painted = rgba[..., 3] > 0
    colours = np.unique(rgba[painted].reshape(-1, 4).round(6), axis=0)
    assert all(np.isclose(palette, c, atol=1e-5).all(axis=1).any() for c in colours)
    assert len(colours) == len(np.unique(analysis.levels))
    assert ax.get_xlabel() == "x [m]"


# --- deformations and skeleton (Fig. 3 left) -------------------------------------------------


def test_deformations_critical_point_paths_and_boundary(analysis):
    ax = plot_deformations(analysis)
    d = analysis.deformations[0]
    pts = analysis.cloud.points
    (star,) = _lines(ax, "critical-0")
    np.testing.assert_allclose(
        np.c_[star.get_xdata(), star.get_ydata()], pts[[d.region.critical], :2]
    )
    paths = _lines(ax, "path-0-")
    assert len(paths) == len(d.description.paths) == 12
    for line, p in zip(paths, d.description.paths, strict=True):
        np.testing.assert_allclose(np.c_[line.get_xdata(), line.get_ydata()], pts[p.indices, :2])
    (dots,) = [c for c in ax.collections if c.get_gid() == "boundary"]
    np.testing.assert_allclose(
        np.sort(dots.get_offsets()[:, 0]), np.sort(pts[d.region.boundary_indices, 0])
    )
    assert [t.get_text() for t in ax.texts] == ["0: dent"]
    assert "deformation 0 (dent)" in [t.get_text() for t in ax.get_legend().get_texts()]


def test_deformations_two_regions_labelled(two_dents):
    ax = plot_deformations(two_dents)
    assert sorted(t.get_text() for t in ax.texts) == ["0: dent", "1: dent"]
    for d in two_dents.deformations:
        assert len(_lines(ax, f"path-{d.id}-")) == len(d.description.paths)
        assert len(_lines(ax, f"critical-{d.id}")) == 1
    # region pixels take their deformation's (lightened) colour: two fills plus the background
    rgba = ax.images[-1].get_array()
    assert len(np.unique(rgba[rgba[..., 3] > 0].reshape(-1, 4).round(6), axis=0)) == 3


def test_deformations_zoom(two_dents):
    ax = plot_deformations(two_dents, deformation=1)
    d = two_dents.deformations[1]
    xy = two_dents.cloud.points[d.region.indices, :2]
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    assert (
        x0 < xy[:, 0].min() and x1 > xy[:, 0].max() and y0 < xy[:, 1].min() and y1 > xy[:, 1].max()
    )
    assert x1 - x0 < 0.8 * np.ptp(two_dents.cloud.points[:, 0])  # zoomed in
    assert _lines(ax, "path-0-") == [] and len(_lines(ax, "path-1-")) == len(d.description.paths)


def test_no_deformation(flat):
    ax = plot_deformations(flat)
    assert ax.get_title() == "No deformation found"
    assert _lines(ax, "path-") == []
    with pytest.raises(ValueError, match="found no deformation"):
        plot_paths(flat)


# --- path charts (Fig. 3 right, Fig. 6) ------------------------------------------------------


def test_paths_curvature_profiles(analysis):
    ax = plot_paths(analysis, 0)
    desc = analysis.deformations[0].description
    lines = _lines(ax, "path-")
    assert len(lines) == len(desc.paths)
    for line, p in zip(lines, desc.paths, strict=True):
        np.testing.assert_allclose(line.get_xdata(), p.distance * 1e3)  # metres shown in mm
        np.testing.assert_allclose(line.get_ydata(), p.curvature)
        assert f"group {p.group}" in line.get_label() and p.slope_class in line.get_label()
        assert line.get_linewidth() == (2.8 if p.dominant else 1.4)
    (ref,) = _lines(ax, "boundary-level")
    np.testing.assert_allclose(ref.get_ydata(), analysis.thresholds.boundary)
    assert ax.get_xlabel() == "distance from the critical point [mm]"
    assert "curvature" in ax.get_ylabel()
    assert len(ax.get_legend().get_texts()) == len(desc.paths) + 1
    assert "homogeneous" in ax.get_title()


def test_paths_groups_and_dominant_styles(analysis):
    # the round test dent has one group and no dominant path: mark some, as Fig. 3 / Fig. 6 show
    view = as_view(analysis)
    d = view.deformations[0]
    paths = [replace(p, group=j % 2, dominant=j == 3) for j, p in enumerate(d.paths)]
    ax = plot_paths(replace(view, deformations=[replace(d, paths=paths)]), 0)
    lines = _lines(ax, "path-")
    assert [ln.get_linestyle() for ln in lines] == ["-", "--"] * 6
    assert [ln.get_linewidth() for ln in lines] == [2.8 if j == 3 else 1.4 for j in range(12)]
    assert [("dominant" in ln.get_label()) for ln in lines] == [j == 3 for j in range(12)]
    assert len({ln.get_color() for ln in lines}) == 12  # each path its own colour
    title = ax.get_legend().get_title().get_text()
    assert "solid: group 0" in title and "dashed: group 1" in title


def test_paths_height_profiles(analysis):
    ax = plot_paths(analysis, 0, quantity="height")
    desc = analysis.deformations[0].description
    for line, p in zip(_lines(ax, "path-"), desc.paths, strict=True):
        np.testing.assert_allclose(line.get_ydata(), p.height * 1e3)
    assert ax.get_ylabel() == "height above the reference plane [mm]"
    # a 10 mm dent: the profiles start near -10 mm at the critical point
    assert -12 < min(line.get_ydata()[0] for line in _lines(ax, "path-")) < -8


def test_paths_errors(analysis):
    with pytest.raises(ValueError, match="`quantity` must be 'curvature' or 'height'; got 'depth'"):
        plot_paths(analysis, 0, quantity="depth")
    with pytest.raises(ValueError, match=r"`deformation` must be one of \[0\]; got 3"):
        plot_paths(analysis, 3)
    with pytest.raises(TypeError, match="`deformation` must be an int"):
        plot_paths(analysis, 0.5)


# --- from a result folder --------------------------------------------------------------------


def test_same_figures_from_a_result_folder(analysis, folder):
    a, b = plot_paths(analysis, 0), plot_paths(folder, 0)
    for la, lb in zip(_lines(a, "path-"), _lines(b, "path-"), strict=True):
        np.testing.assert_allclose(la.get_xydata(), lb.get_xydata())
    ha, hb = plot_histogram(analysis), plot_histogram(folder / "analysis.json")
    assert [ln.get_label() for ln in ha.lines] == [ln.get_label() for ln in hb.lines]
    da, db = plot_deformations(analysis), plot_deformations(folder)
    np.testing.assert_array_equal(da.images[-1].get_array(), db.images[-1].get_array())


def test_result_folder_errors(tmp_path, analysis):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        plot_histogram(tmp_path / "nothing")
    with pytest.raises(FileNotFoundError, match="has no analysis.json or points.npz"):
        plot_histogram(tmp_path)
    with pytest.raises(
        TypeError, match="expected a curvskel Analysis or the path of a result folder"
    ):
        plot_histogram(analysis.cloud.points)


# --- sequences (Figs. 4, 5) ------------------------------------------------------------------


def test_sequence_chart_marks_events():
    frames = np.arange(10)
    bp = [0, 0, 0, 30, 80, 120, 150, 160, 100, 0]
    depth = np.array([0, 0, 0, 2, 4, 6, 8, 9, 5, 0]) * 1e-3
    area = np.array([0, 0, 0, 1, 3, 5, 6, 7, 4, 0]) * 1e-4
    fig = plot_sequence(
        frames, boundary_points=bp, depth=depth, area=area, onset=3, peak=7, release=9
    )
    axes = fig.axes
    assert [ax.get_ylabel() for ax in axes] == ["boundary points", "depth [mm]", "area [cm²]"]
    assert axes[-1].get_xlabel() == "frame"
    for ax in axes:
        for name, frame in (("onset", 3), ("peak", 7), ("release", 9)):
            (line,) = _lines(ax, name)
            np.testing.assert_allclose(line.get_xdata(), [frame, frame])
    data = [ln for ln in axes[1].lines if not ln.get_gid()]
    np.testing.assert_allclose(data[0].get_ydata(), depth * 1e3)
    assert "onset: frame 3" in [t.get_text() for t in axes[0].get_legend().get_texts()]


def test_sequence_chart_without_events_and_errors():
    fig = plot_sequence(
        [0, 1, 2], boundary_points=[0, 5, 9], depth=[0, 1, 2], area=[0, 1, 2], units="mm"
    )
    assert fig.axes[1].get_ylabel() == "depth [mm]" and fig.axes[2].get_ylabel() == "area [mm²]"
    assert not any(ln.get_gid() for ax in fig.axes for ln in ax.lines)
    with pytest.raises(ValueError, match=r"`depth` must have one value per frame \(3\); got 2"):
        plot_sequence([0, 1, 2], boundary_points=[0, 1, 2], depth=[0, 1], area=[0, 1, 2])


def test_strip_shares_one_colour_scale(analysis, two_dents, folder):
    fig = plot_strip([analysis, two_dents, folder], [0, 12, 30])
    panels = [ax for ax in fig.axes if ax.images]
    assert len(panels) == 3
    top = max(np.nanmax(analysis.curvature.curvature), np.nanmax(two_dents.curvature.curvature))
    assert {ax.images[-1].get_clim() for ax in panels} == {(0.0, top)}
    assert [ax.get_title() for ax in panels] == [
        "frame 0 · 1 def.",
        "frame 12 · 2 def.",
        "frame 30 · 1 def.",
    ]
    colorbars = [ax for ax in fig.axes if not ax.images and "curvature" in ax.get_ylabel()]
    assert len(colorbars) == 1
    assert len(_lines(panels[1], "critical-")) == 2
    with pytest.raises(ValueError, match="one label per analysis"):
        plot_strip([analysis], [0, 1])


def test_radius_sweep():
    ax = plot_radius_sweep([0.02, 0.005, 0.01], [1, 3, 2], label="deformations found", chosen=0.01)
    (line,) = [ln for ln in ax.lines if not ln.get_gid()]
    np.testing.assert_allclose(line.get_xdata(), [5, 10, 20])  # sorted, in mm
    np.testing.assert_allclose(line.get_ydata(), [3, 2, 1])
    np.testing.assert_allclose(_lines(ax, "chosen")[0].get_xdata(), [10, 10])
    assert (
        ax.get_xlabel() == "neighbourhood radius [mm]" and ax.get_ylabel() == "deformations found"
    )


def test_labels_follow_the_cloud_units(analysis):
    # the same sheet in millimetres: lengths are shown as they are, with "mm" units
    mm = analyze(PointCloud.from_points(analysis.cloud.points * 1000.0, units="mm"))
    assert mm.n_deformations == 1
    ax = plot_paths(mm, 0, quantity="height")
    p = mm.deformations[0].description.paths[0]
    np.testing.assert_allclose(_lines(ax, "path-")[0].get_xdata(), p.distance)
    assert ax.get_xlabel() == "distance from the critical point [mm]"
    assert plot_curvature(mm).get_xlabel() == "x [mm]"
    fig = plot_sequence([0, 1], boundary_points=[0, 1], depth=[0, 1], area=[0, 1], units="mm")
    assert fig.axes[2].get_ylabel() == "area [mm²]"


def test_missing_matplotlib_names_the_extra(analysis, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(ImportError, match=r"pip install 'curvskel\[plot\]'"):
        plot_histogram(analysis)
