"""``up`` in a tiled run: the side of a tilted survey that is up, decided once for every tile.

The survey: a 45 x 30 cm sheet tilted 40 degrees and facing down (its outward normal
(0, 0.643, -0.766): the underside of a deck or a vault, scanned from below), with two dents
and a bulge. Nothing in the points says which side is up, so without ``up`` +z is taken and
every dent is reported as a bulge; with ``up`` the plan's plane and every tile face the
given side and the kinds are the simulated ones, as an untiled ``analyze(up=...)`` with the
same plan gives them.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cloud import PointCloud
from curvskel.core.plan import survey_plan
from curvskel.simulate import Bump, dented_sheet
from curvskel.tiles import analyze_tiled

TILE = 0.15
NORMAL = np.array([0.0, np.sin(np.radians(40.0)), -np.cos(np.radians(40.0))])


@pytest.fixture(scope="module")
def scene():
    bumps = [
        Bump((-0.12, 0.05), -0.006, (0.01, 0.01)),
        Bump((0.0, -0.06), -0.007, (0.012, 0.012)),
        Bump((0.13, 0.04), 0.006, (0.011, 0.011)),
    ]
    return dented_sheet(
        bumps,
        size=(0.45, 0.3),
        spacing=0.003,
        normal=NORMAL,
        rng=4,
        offset=(500_000.0, 4_000_000.0, 50.0),
    )


def _truth(scene) -> dict:
    """The simulated kind of each bump, by its centre on the sheet."""
    return {i: ("dent" if b.depth < 0 else "bulge") for i, b in enumerate(scene.bumps)}


def _kinds(scene, deformations) -> dict:
    """Bump index -> the kind found at its critical point (the simulated label of that point)."""
    out = {}
    for d in deformations:
        label = int(scene.labels[d["critical_point"]["index"]])
        assert label >= 0, "a deformation away from every simulated bump"
        out[label] = d["kind"]
    return out


def test_up_in_tiles_equals_the_untiled_run_and_the_truth(scene, tmp_path):
    """A PointCloud stating its up (the scene's): the plan made on the sample tiles and every tile use it."""
    res = analyze_tiled(scene.cloud, TILE, out=tmp_path / "t")
    assert float(res.plan.plane.normal @ NORMAL) > 0.99  # the cloud's up orients the plan's plane
    untiled = analyze(scene.cloud.points, plan=res.plan, up=NORMAL)
    assert res.parameters["options"]["up"] == pytest.approx(NORMAL.tolist(), abs=1e-12)
    ref = {int(d.region.critical): d.to_dict() for d in untiled.deformations}
    got = {d["critical_point"]["index"]: d for d in res.deformations}
    assert sorted(got) == sorted(ref) and len(got) == 3
    for crit, d in got.items():
        assert d["kind"] == ref[crit]["kind"]
        assert d["depth"]["value"] == pytest.approx(ref[crit]["depth"]["value"], rel=1e-9)
    assert _kinds(scene, res.deformations) == _truth(scene)
    with np.load(tmp_path / "t" / "points.npz") as z:  # heights over the plan's plane, along up
        assert np.array_equal(z["height"], untiled.height)
        inside = scene.labels == 0  # the first dent: below the surface, seen from its up side
        assert np.nanmin(z["height"][inside]) < -0.004


def test_cli_up_with_tile(scene, tmp_path):
    """--up with --tile: the dents are dents; without it (+z taken) they are reported as bulges."""
    from click.testing import CliRunner

    from curvskel.cli import cli

    np.save(tmp_path / "deck.npy", scene.cloud.points)
    up = ",".join(f"{v:.12g}" for v in NORMAL)
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(tmp_path / "deck.npy"),
            "--tile",
            str(TILE),
            "--up",
            up,
            "--out",
            str(tmp_path / "up"),
            "--quiet",
        ],
    )
    assert run.exit_code == 0, run.output
    doc = json.loads((tmp_path / "up" / "analysis.json").read_text())
    assert _kinds(scene, doc["deformations"]) == _truth(scene)
    assert float(np.asarray(doc["parameters"]["plan"]["plane"]["normal"]) @ NORMAL) > 0.99
    plain = analyze_tiled(scene.cloud.points, TILE, out=tmp_path / "plain")  # no up: +z
    flipped = {k: {"dent": "bulge", "bulge": "dent"}[v] for k, v in _truth(scene).items()}
    assert _kinds(scene, plain.deformations) == flipped


def test_a_plan_facing_away_from_up_is_refused(scene, tmp_path):
    plan = survey_plan(PointCloud.from_points(scene.cloud.points, up=-NORMAL))
    with pytest.raises(ValueError, match="faces away from `up`"):
        analyze_tiled(scene.cloud.points, TILE, plan=plan, up=NORMAL, out=tmp_path / "x")
    with pytest.raises(ValueError, match="`up` must be 3 finite numbers"):
        analyze_tiled(scene.cloud.points, TILE, up=(0, 0, 0), out=tmp_path / "x")
