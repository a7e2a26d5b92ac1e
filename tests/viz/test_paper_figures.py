"""The paper mode's figures: level-curve clusters (Figs. 1, 2b), gradient paths and their
curvature profiles (Fig. 3), drawn from an Analysis and from its result folder alike."""

from __future__ import annotations

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from curvskel import analyze  # noqa: E402
from curvskel.io.output import write_results  # noqa: E402
from curvskel.simulate import dented_sheet  # noqa: E402
from curvskel.viz._plot_data import as_view  # noqa: E402
from curvskel.viz.plot import plot_gradient_paths, plot_level_clusters  # noqa: E402


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    result = analyze(dented_sheet(size=(0.12, 0.12), rng=1).cloud, method="paper")
    assert result.n_deformations >= 1
    folder = tmp_path_factory.mktemp("paper") / "r"
    write_results(result, folder)
    return result, folder


def test_level_cluster_labels_travel_through_the_result_folder(paper):
    result, folder = paper
    v = as_view(folder)
    np.testing.assert_array_equal(v.level_cluster, result.level_clusters.labels)
    assert v.deformations[0].paper["n_branches"] == result.deformations[0].paper.branches.n_branches
    ax = plot_level_clusters(folder)
    assert f"{result.level_clusters.n_clusters} level-curve clusters" in ax.get_title()
    plt.close("all")


def test_gradient_paths_are_drawn_where_they_run(paper):
    result, folder = paper
    fig = plot_gradient_paths(result, 0)
    a1 = fig.axes[0]
    xy, _, _ = as_view(result).plan()
    d = result.deformations[0]
    for j, p in enumerate(d.paper.gradient.paths):
        (line,) = [ln for ln in a1.lines if ln.get_gid() == f"gradient-{j}"]
        np.testing.assert_allclose(np.column_stack(line.get_data()), xy[p])
    # the chart: curvature against distance along each path, and the level epsilon
    curves = [ln for ln in fig.axes[1].lines if ln.get_label().startswith("path ")]
    assert len(curves) == len(d.paper.profiles)
    np.testing.assert_allclose(curves[0].get_ydata(), d.paper.profiles[0].curvature)
    plt.close("all")


@pytest.mark.parametrize("source", ["result", "folder"])
def test_minimum_paths_are_drawn_with_their_own_reading(paper, source):
    result, folder = paper
    fig = plot_gradient_paths(result if source == "result" else folder, 0, paths="minimum")
    a1 = fig.axes[0]
    xy, _, _ = as_view(result).plan()
    d = result.deformations[0]
    for j, p in enumerate(d.skeleton.paths):  # the minimum paths, not the gradient ones
        (line,) = [ln for ln in a1.lines if ln.get_gid() == f"minimum-{j}"]
        np.testing.assert_allclose(np.column_stack(line.get_data()), xy[p])
    assert not [ln for ln in a1.lines if (ln.get_gid() or "").startswith("gradient-")]
    curves = [ln for ln in fig.axes[1].lines if ln.get_label().startswith("path ")]
    m = d.paper.minimum
    assert [c.get_label().rsplit(" · ", 1)[1] for c in curves] == [
        p.slope_class for p in m.profiles
    ]
    np.testing.assert_allclose(curves[0].get_ydata(), m.profiles[0].curvature)
    assert "minimum (Dijkstra) paths" in a1.get_title()
    assert f"{m.branches.n_branches} branch(es)" in a1.get_title()
    with pytest.raises(ValueError, match="`paths` must be 'gradient' or 'minimum'; got 'dijkstra'"):
        plot_gradient_paths(result, 0, paths="dijkstra")
    plt.close("all")


def test_default_results_have_no_paper_figures(analysis):
    with pytest.raises(ValueError, match="analyse with method='paper'"):
        plot_level_clusters(analysis)
    with pytest.raises(ValueError, match="analyse with method='paper'"):
        plot_gradient_paths(analysis, 0)


def test_report_of_a_paper_result_shows_its_figures(paper):
    pytest.importorskip("plotly")
    from curvskel.viz.report import write_report

    _, folder = paper
    html = write_report(folder).read_text()
    assert "level-curve clusters" in html and "deformation 0 gradient paths" in html
    assert "deformation 0 minimum paths" in html and "The minimum paths: " in html
