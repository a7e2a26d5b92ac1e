"""The public surface: ``__all__`` lists exist, and public functions leave their inputs alone."""

from __future__ import annotations

import importlib
import pkgutil

import numpy as np
import pytest
import scipy.sparse as sp

import curvskel
from curvskel import (
    adjacency_grid,
    adjacency_voxel,
    boundary_points,
    compute_curvature,
    curvature_histogram,
    curvature_levels,
    curvature_skeleton,
    fit_plane,
    grow_regions,
    neighbors_knn,
    neighbors_radius,
    neighbors_window,
    point_spacing,
    threshold_noise_floor,
)


def _public_modules():
    names = ["curvskel"]
    for info in pkgutil.walk_packages(curvskel.__path__, prefix="curvskel."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return names


def test_top_level_all_names_exist():
    assert len(curvskel.__all__) == len(set(curvskel.__all__)), "duplicates in curvskel.__all__"
    missing = [name for name in curvskel.__all__ if not hasattr(curvskel, name)]
    assert missing == []


def test_core_modules_are_public():
    mods = set(_public_modules())
    for stage in (
        "neighbors",
        "scale",
        "curvature",
        "threshold",
        "levels",
        "adjacency",
        "regions",
        "footprint",
        "skeleton",
        "describe",
        "reference",
        "multiscale",
        "pipeline",
    ):
        assert f"curvskel.core.{stage}" in mods


@pytest.mark.parametrize("module_name", _public_modules())
def test_module_all_names_exist(module_name):
    module = importlib.import_module(module_name)
    names = getattr(module, "__all__", None)
    assert names is not None, f"{module_name} has no __all__"
    assert len(names) == len(set(names)), f"duplicates in {module_name}.__all__"
    missing = [name for name in names if not hasattr(module, name)]
    assert missing == [], f"{module_name}.__all__ names missing: {missing}"


# ------------------------------------------------------------------ no mutation


def _frozen(arr):
    """A read-only copy and a second copy to compare against afterwards."""
    a = np.array(arr, copy=True)
    a.setflags(write=False)
    return a, np.array(arr, copy=True)


def _same(a, b):
    np.testing.assert_array_equal(a, b)


def _frozen_graph(g):
    g = sp.csr_matrix(g, copy=True)
    ref = g.copy()
    for arr in (g.data, g.indices, g.indptr):
        arr.setflags(write=False)
    return g, ref


def _cloud(seed=0, n=120):
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-1, 1, (n, 2))
    return np.column_stack(
        [xy, -0.2 * np.exp(-(xy**2).sum(axis=1) / 0.2) + 1e-3 * rng.normal(size=n)]
    )


def test_neighbourhood_functions_do_not_mutate():
    pts, pts0 = _frozen(_cloud())
    valid, valid0 = _frozen(np.arange(len(pts0)) % 7 != 0)
    neighbors_knn(pts, 8, valid=valid)
    neighbors_radius(pts, 0.3, valid=valid)
    point_spacing(pts, valid=valid)
    grid_valid, grid_valid0 = _frozen(np.arange(20) % 5 != 1)
    neighbors_window(grid_valid, (4, 5), 3)
    _same(pts, pts0)
    _same(valid, valid0)
    _same(grid_valid, grid_valid0)


def test_curvature_does_not_mutate():
    pts, pts0 = _frozen(_cloud())
    nb = neighbors_knn(pts0, 10)
    indptr, indptr0 = _frozen(nb.indptr)
    indices, indices0 = _frozen(nb.indices)
    frozen_nb = type(nb)(indptr, indices, nb.method, dict(nb.parameters))
    viewpoint, viewpoint0 = _frozen([0.0, 0.0, 5.0])
    direction, direction0 = _frozen([0.0, 1.0, 1.0])
    a = compute_curvature(pts, frozen_nb, viewpoint=viewpoint)
    b = compute_curvature(pts, frozen_nb, direction=direction)
    np.testing.assert_array_equal(a.curvature, b.curvature)
    for x, x0 in (
        (pts, pts0),
        (indptr, indptr0),
        (indices, indices0),
        (viewpoint, viewpoint0),
        (direction, direction0),
    ):
        _same(x, x0)


def test_threshold_and_levels_do_not_mutate():
    c, c0 = _frozen(np.concatenate([np.random.default_rng(1).exponential(0.01, 200), [np.nan]]))
    curvature_histogram(c, bins=32)
    threshold_noise_floor(c)
    curvature_levels(c, 0.01, n_levels=5)
    _same(c, c0)


def test_adjacency_and_regions_do_not_mutate():
    pts, pts0 = _frozen(_cloud())
    valid, valid0 = _frozen(np.arange(len(pts0)) % 5 != 0)
    adjacency_voxel(pts, 0.2, valid=valid)
    adjacency_voxel(pts, 0.2)
    h, w = 6, 8
    rr, cc = np.divmod(np.arange(h * w), w)
    grid = np.column_stack([cc * 0.1, rr * 0.1, 0.01 * np.sin(cc)]).astype(float)
    grid[5] = np.nan
    gpts, gpts0 = _frozen(grid)
    adjacency_grid(gpts, (h, w))
    adjacency_grid(gpts, (h, w), valid=np.isfinite(grid).all(axis=1))
    _same(pts, pts0)
    _same(valid, valid0)
    _same(gpts, gpts0)

    g, g0 = _frozen_graph(adjacency_voxel(pts0, 0.2))
    c, c0 = _frozen(np.random.default_rng(2).random(len(pts0)))
    labels = grow_regions(c, g, seed_threshold=0.8, boundary_threshold=0.4)
    mask, mask0 = _frozen(labels == 0)
    boundary_points(mask, g)
    _same(c, c0)
    _same(mask, mask0)
    assert (g != g0).nnz == 0


def test_skeleton_and_plane_do_not_mutate():
    h = w = 9
    rr, cc = np.divmod(np.arange(h * w), w)
    grid = np.column_stack([cc * 0.1, rr * 0.1, np.zeros(h * w)])
    pts, pts0 = _frozen(grid)
    g, g0 = _frozen_graph(adjacency_grid(grid, (h, w)))
    region, region0 = _frozen(np.flatnonzero((rr - 4) ** 2 + (cc - 4) ** 2 <= 9))
    boundary, boundary0 = _frozen(region0[[0, -1]])
    curvature_skeleton(pts, g, region, 40, boundary, n_paths=4)
    fit_plane(pts)
    _same(pts, pts0)
    _same(region, region0)
    _same(boundary, boundary0)
    assert (g != g0).nnz == 0


# ------------------------------------------------------------------ CurvskelWarning


def test_curvskel_warnings_are_one_class_a_user_can_filter():
    """A sheet in the plane z = 0 given as a bare array (nothing says which side is up) with
    duplicated points warns twice; both are CurvskelWarning (a UserWarning), and filtering that
    class alone silences them while every other warning stays an error."""
    import warnings

    from curvskel import CurvskelWarning, analyze
    from curvskel.simulate import dented_sheet

    pts = dented_sheet(size=(0.08, 0.08), rng=3).cloud.points
    pts = np.vstack([pts, pts[:5]])
    with pytest.warns(CurvskelWarning) as caught:
        analyze(pts)
    messages = [str(w.message) for w in caught]
    assert any("which side" in m for m in messages) and any("duplicate" in m for m in messages)
    assert issubclass(CurvskelWarning, UserWarning)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("ignore", CurvskelWarning)
        analyze(pts)


def test_every_warning_in_the_source_names_its_class():
    """A warnings.warn without a category would be a plain UserWarning that users cannot
    filter as curvskel's: every call names CurvskelWarning or its CurvskelDeprecationWarning (or RuntimeWarning, the contact
    solver's non-convergence)."""
    import ast
    from pathlib import Path

    src = Path(__file__).resolve().parents[1] / "src" / "curvskel"
    bad = []
    for path in sorted(src.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "warn"
                and isinstance(node.func.value, ast.Name)
                and node.func.value.id == "warnings"
            ):
                cat = (
                    node.args[1]
                    if len(node.args) > 1
                    else next((k.value for k in node.keywords if k.arg == "category"), None)
                )
                if not (
                    isinstance(cat, ast.Name)
                    and cat.id
                    in ("CurvskelWarning", "CurvskelDeprecationWarning", "RuntimeWarning")
                ):
                    bad.append(f"{path.relative_to(src)}:{node.lineno}")
    assert bad == []


def test_analyze_takes_the_unit_of_an_array():
    """The same dented sheet in metres and in millimetres (units="mm"): the same deformation,
    its depth 1000 times larger in millimetres, and the result says so."""
    from curvskel import PointCloud, analyze
    from curvskel.simulate import dented_sheet

    cloud = dented_sheet(size=(0.1, 0.1), rng=5).cloud
    metres = analyze(cloud)
    mm = analyze(cloud.points * 1000.0, units="mm", up=(0.0, 0.0, 1.0))
    assert mm.cloud.units == "mm" and mm.n_deformations == metres.n_deformations >= 1
    assert mm.deformations[0].description.depth == pytest.approx(
        1000 * metres.deformations[0].description.depth, rel=1e-6
    )
    with pytest.raises(ValueError, match="coordinates are in 'm'"):
        analyze(cloud, units="mm")
    assert (
        analyze(
            PointCloud.from_points(cloud.points * 1000, units="mm"), units="mm", up=(0.0, 0.0, 1.0)
        ).cloud.units
        == "mm"
    )
