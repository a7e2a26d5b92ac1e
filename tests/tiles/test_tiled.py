"""Tiled analysis equals the whole-survey analysis with the same plan (issue 18).

The scene: a 90 x 36 cm noisy sheet (36 421 points, 3 mm spacing) with a dent
inside a tile, a dent on a tile border (x = 0 is a border of the 15 cm grid
from the sheet's lowest corner at x = -0.45), a bulge near a corner of four
tiles, and a dent wider than a tile (sigma 4 cm: its 10 % footprint is 17 cm
across). The reference is ``analyze(points, plan=plan)``, the whole cloud in
one process with the same plan; the tiled runs (in this process, on a
1-worker and on a 2-worker LocalCluster) must give the same deformations:
the same critical points, footprints with IoU >= 0.99 and depths within
1e-9 relative (in fact identical: the same points in the same order on the
same cell grids).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel import analyze
from curvskel.core.plan import SurveyPlan, survey_plan
from curvskel.simulate import Bump, dented_sheet
from curvskel.tiles import analyze_tiled, tile_halo

TILE = 0.15


@pytest.fixture(scope="module")
def scene():
    # Wider than a tile
    bumps = [
        Bump((-0.22, 0.07), -0.006, (0.01, 0.01)),  # inside tile (1, 1)
        Bump((0.0, -0.04), -0.007, (0.012, 0.012)),  # on the border x = 0 of tiles 2 and 3
        Bump((-0.075, 0.1), 0.005, (0.011, 0.009)),  # a bulge near a corner
        Bump((0.27, 0.0), -0.015, (0.04, 0.04)),
    ]
    return dented_sheet(bumps, size=(0.9, 0.36), spacing=0.003, rng=5)


@pytest.fixture(scope="module")
def plan(scene):
    return survey_plan(scene.cloud.points)


@pytest.fixture(scope="module")
def untiled(scene, plan):
    return analyze(scene.cloud.points, plan=plan)


def _iou(a, b) -> float:
    a, b = set(map(int, a)), set(map(int, b))
    return len(a & b) / len(a | b)


def _same(tiled, untiled, grid_size=TILE):
    ref = {int(d.region.critical): d for d in untiled.deformations}
    got = {d["critical_point"]["index"]: d for d in tiled.deformations}
    assert len(tiled.deformations) == len(got)  # each reported once
    assert sorted(got) == sorted(ref)
    for crit, d in got.items():
        r = ref[crit]
        assert _iou(d["footprint"], r.region.indices) >= 0.99
        assert d["depth"]["value"] == pytest.approx(r.description.depth, rel=1e-9, abs=0)
        assert d["area"]["value"] == pytest.approx(r.description.area, rel=1e-9, abs=0)
        assert sorted(d["boundary_indices"]) == sorted(r.region.boundary_indices.tolist())
        # the owning tile is the one holding the critical point
        xy = untiled.cloud.points[crit, :2]
        lo = untiled.cloud.points.min(axis=0)
        assert d["tile"] == [int((xy[0] - lo[0]) // grid_size), int((xy[1] - lo[1]) // grid_size)]


def test_scene_exercises_borders_and_growth(scene, untiled):
    """The scene is what the equivalence is tested on: four deformations found untiled, one
    of them spanning more than a tile, one with points on both sides of a tile border."""
    assert untiled.n_deformations == 4
    pts = untiled.cloud.points
    lo = pts.min(axis=0)
    spans = [
        len({(int(x), int(y)) for x, y in (pts[d.region.indices, :2] - lo[:2]) // TILE})
        for d in untiled.deformations
    ]
    widths = [float(np.ptp(pts[d.region.indices, :2], axis=0).max()) for d in untiled.deformations]
    assert sorted(spans)[-2] >= 2  # the border dent and the wide one lie in several tiles
    assert max(widths) > TILE
    assert untiled.parameters["plan"]["scale"]["radius"] > 0


def test_tiled_in_process_equals_untiled(scene, plan, untiled, tmp_path):
    res = analyze_tiled(scene.cloud.points, TILE, plan=plan, out=tmp_path / "r")
    _same(res, untiled)
    assert any(t["grown"] > 0 for t in res.tiles)  # the wide dent needed a grown window
    assert res.halo == pytest.approx(tile_halo(plan))
    doc = json.loads((tmp_path / "r" / "analysis.json").read_text())
    assert doc["n_deformations"] == 4
    assert doc["parameters"]["tile"] == TILE and doc["parameters"]["plan"]["leaf"] == plan.leaf
    assert [d["tile"] for d in doc["deformations"]] == [d["tile"] for d in res.deformations]
    assert not (tmp_path / "r" / "tiles" / "cells").exists()  # the cut survey goes once complete


def test_tiled_on_one_and_two_workers(scene, plan, untiled, dask_client, dask_client_1, tmp_path):
    for client in (dask_client_1, dask_client):
        res = analyze_tiled(scene.cloud.points, TILE, plan=plan, client=client, out=tmp_path / "w")
        _same(res, untiled)


def test_plan_round_trips_through_json(scene, plan, untiled):
    again = SurveyPlan.from_dict(json.loads(json.dumps(plan.to_dict())))
    res = analyze(scene.cloud.points, plan=again)
    assert [d.region.critical for d in res.deformations] == [
        d.region.critical for d in untiled.deformations
    ]
    assert [d.description.depth for d in res.deformations] == [
        d.description.depth for d in untiled.deformations
    ]


def test_default_plan_from_a_few_tiles(scene, tmp_path):
    """Without a plan, one is decided on PLAN_TILES whole tiles (recorded) and the same
    deformations are found as by the whole-cloud plan's run of the same survey."""
    res = analyze_tiled(scene.cloud.points, TILE, out=tmp_path / "p")
    assert len(res.plan.sample["tiles"]) == 4
    assert res.plan.anchor == tuple(scene.cloud.points.min(axis=0))
    _same(res, analyze(scene.cloud.points, plan=res.plan))


def test_resume_after_an_interruption(scene, plan, untiled, tmp_path):
    out = tmp_path / "r"

    def stop_after_three(done, total):
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        analyze_tiled(scene.cloud.points, TILE, plan=plan, out=out, progress=stop_after_three)
    assert not (out / "analysis.json").exists()  # whole or absent
    assert len(list((out / "tiles").glob("tile_*.json"))) == 3
    res = analyze_tiled(scene.cloud.points, TILE, plan=plan, out=out, resume=True)
    assert (res.n_reused, res.n_computed) == (3, len(res.tiles) - 3)
    _same(res, untiled)


@pytest.mark.parametrize(
    "tile, match",
    [
        (0.0, "`tile` must be a positive"),
        (-1.0, "`tile` must be a positive"),
        (float("nan"), "`tile` must be a positive"),
        (1e-5, "more than 1000000"),
        (0.01, "small against the halo"),
    ],
)
def test_absurd_tile_sizes(scene, plan, tile, match, tmp_path):
    with pytest.raises(ValueError, match=match):
        analyze_tiled(scene.cloud.points, tile, plan=plan, out=tmp_path / "x")


def test_plan_excludes_the_options_it_decides(scene, plan):
    with pytest.raises(ValueError, match="do not give `radius`"):
        analyze(scene.cloud.points, plan=plan, radius=0.01)
    with pytest.raises(TypeError, match="must be a SurveyPlan"):
        analyze(scene.cloud.points, plan={"radius": 0.01})
    with pytest.raises(TypeError, match="analyze options"):
        analyze_tiled(scene.cloud.points, TILE, plan=plan, radius=0.01)


def test_anchor_above_a_point_is_an_error(scene, plan):
    from dataclasses import replace

    high = replace(plan, anchor=tuple(np.asarray(plan.anchor) + 0.01))
    with pytest.raises(ValueError, match="grid origin"):
        analyze(scene.cloud.points, plan=high)


def test_cli_tiles_a_laz_survey(scene, tmp_path):
    """``curvskel analyze SURVEY.laz --tile`` streams the LAZ file by chunks and finds what
    ``analyze(points, plan=plan)`` finds on the points read_cloud reads from it."""
    pytest.importorskip("laspy")
    from click.testing import CliRunner

    from curvskel.cli import cli
    from curvskel.io import read_cloud, write_las
    from curvskel.tiles import _cut

    laz = write_las(tmp_path / "survey.laz", scene.cloud.points + [500_000.0, 4_000_000.0, 100.0])
    old = _cut.CUT_CHUNK_POINTS
    _cut.CUT_CHUNK_POINTS = 10_000  # several chunks on this small file
    try:
        run = CliRunner().invoke(
            cli, ["analyze", str(laz), "--tile", str(TILE), "--out", str(tmp_path / "o")]
        )
    finally:
        _cut.CUT_CHUNK_POINTS = old
    assert run.exit_code == 0, run.output
    doc = json.loads((tmp_path / "o" / "analysis.json").read_text())
    plan = SurveyPlan.from_dict(doc["parameters"]["plan"])
    whole = analyze(read_cloud(laz).points, plan=plan)
    assert sorted(d["critical_point"]["index"] for d in doc["deformations"]) == sorted(
        int(d.region.critical) for d in whole.deformations
    )
    ref = {int(d.region.critical): d.description.depth for d in whole.deformations}
    for d in doc["deformations"]:
        assert d["depth"]["value"] == pytest.approx(
            ref[d["critical_point"]["index"]], rel=1e-9, abs=0
        )
    assert "tiles" in run.output and "wrote" in run.output


@pytest.mark.parametrize(
    "args, match",
    [
        (["--tile", "0"], "`tile` must be a positive"),
        (["--tile", "0.15", "--radius", "0.01"], "drop --radius"),
        (["--workers", "2"], "go with --tile"),
        (["--npz"], "--npz go with --tile"),
        (["--tile", "0.15", "--decimate", "2"], "does not take --decimate"),
    ],
)
def test_cli_tile_errors(scene, tmp_path, args, match):
    from click.testing import CliRunner

    from curvskel.cli import cli

    path = tmp_path / "s.npy"
    np.save(path, scene.cloud.points)
    run = CliRunner().invoke(cli, ["analyze", str(path), "--out", str(tmp_path / "o"), *args])
    assert run.exit_code == 2
    assert match in run.output


def test_a_tile_of_stray_points_is_recorded_not_fatal(scene, plan, untiled, tmp_path):
    """A few collinear stray points far from the sheet make a tile of their own whose window
    has no plane to fit: that tile's error is recorded and the others are analysed."""
    pts = scene.cloud.points
    stray = np.column_stack(
        [
            np.linspace(0.0, 0.01, 25) + pts[:, 0].max() + 1.0,
            np.full(25, pts[:, 1].min()),
            np.full(25, pts[:, 2].mean()),
        ]
    )
    res = analyze_tiled(np.vstack([pts, stray]), TILE, plan=plan, out=tmp_path / "s")
    failed = [t for t in res.tiles if "error" in t]
    assert len(failed) == 1 and "no neighbourhood could be fitted" in failed[0]["error"]
    _same(res, untiled)
