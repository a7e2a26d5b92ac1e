"""Two epochs in tiles: the per-point comparison equals the untiled one (issue 32).

The survey: a 2.4 x 0.9 m road (1 cm jittered grid, 1 % grade, 2 % cross-fall,
1 mm noise) at UTM offsets, scanned twice with different samplings and
noise; the second epoch has three potholes (flat-bottomed, smooth walls),
one of them 0.7 m across, wider than the 0.6 m tiles. The untiled comparison
is ``analyze_against(after, before, distance=..., radius=plan radius)``, the
whole of both epochs in one process (what ``curvskel analyze after.laz
--reference before.laz`` does); the tiled one buckets ``before`` into the
scan's tiles and compares tile by tile, in this process and on a 2-worker
LocalCluster. Every point's displacement (and M3C2 distance, LoD95 and
significance) must agree: to 1e-9 m (the reference surface's centroids are
summed in another order), and the significance exactly.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel.core.plan import survey_plan
from curvskel.tiles import analyze_tiled

laspy = pytest.importorskip("laspy")

TILE = 0.6
OFFSET = np.array([500_000.0, 4_000_000.0, 100.0])
#: The potholes of the second epoch: centre x, y (m along and across the road), radius, depth.
POTHOLES = [(0.5, 0.45, 0.08, 0.015), (1.2, 0.3, 0.06, 0.012), (1.75, 0.45, 0.35, 0.03)]


def _road(rng, holes, length=2.4, width=0.9, spacing=0.01, noise=0.001):
    gx, gy = np.meshgrid(
        (np.arange(int(length / spacing)) + 0.5) * spacing,
        (np.arange(int(width / spacing)) + 0.5) * spacing,
        indexing="ij",
    )
    x = gx.ravel() + rng.uniform(-0.3, 0.3, gx.size) * spacing
    y = gy.ravel() + rng.uniform(-0.3, 0.3, gy.size) * spacing
    z = 0.01 * x + 0.02 * y + rng.normal(0.0, noise, x.size)
    for cx, cy, r, depth in holes:
        t = np.clip((r - np.hypot(x - cx, y - cy)) / (r / 3), 0.0, 1.0)
        z -= depth * t * t * (3 - 2 * t)
    return np.column_stack([x, y, z]) + OFFSET


def _write(path, pts):
    header = laspy.LasHeader(point_format=6, version="1.4")
    header.scales = [1e-4] * 3
    header.offsets = OFFSET
    las = laspy.LasData(header)
    las.x, las.y, las.z = pts.T
    las.write(path)
    return path


@pytest.fixture(scope="module")
def epochs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("epochs")
    before = _write(folder / "before.laz", _road(np.random.default_rng(1), []))
    after = _write(folder / "after.laz", _road(np.random.default_rng(2), POTHOLES))
    return before, after


@pytest.fixture(scope="module")
def plan(epochs):
    from curvskel.io import read_cloud

    return survey_plan(read_cloud(epochs[1]).points)


def _untiled(epochs, plan, distance):
    from curvskel.io import read_cloud
    from curvskel.nominal import analyze_against

    before, after = (read_cloud(p) for p in epochs)
    return analyze_against(after, before, distance=distance, radius=plan.scale.radius)


def _same(folder, untiled, distance):
    with np.load(folder / "points.npz") as b:
        got = {k: b[k] for k in b.files}
    want = untiled.displacement
    assert np.array_equal(np.isfinite(want), np.isfinite(got["displacement"]))
    assert np.nanmax(np.abs(want - got["displacement"])) < 1e-9
    las = laspy.read(folder / "points.laz")
    assert np.array_equal(np.asarray(las["displacement"]), got["displacement"], equal_nan=True)
    if distance == "m3c2":
        f = untiled.cloud.fields
        for name in ("m3c2_distance", "lod95"):
            assert got[name].dtype == f[name].dtype
            assert np.nanmax(np.abs(f[name] - got[name])) < 1e-9, name
        assert got["significant"].dtype == f["significant"].dtype
        assert np.array_equal(f["significant"], got["significant"])
        assert np.array_equal(np.asarray(las["significant"]).astype(bool), got["significant"])
        assert 0.02 < got["significant"].mean() < 0.5  # the potholes changed, the road did not
    return got


def _potholes_found(res, got):
    """Each pothole of the second epoch is a deformation whose footprint moved down."""
    for cx, cy, r, depth in POTHOLES:
        near = [
            d
            for d in res.deformations
            if np.hypot(
                d["centroid"]["value"][0] - OFFSET[0] - cx,
                d["centroid"]["value"][1] - OFFSET[1] - cy,
            )
            < r
        ]
        assert len(near) == 1, (cx, cy)
        change = near[0]["change"]
        assert change["displacement_median"] < -0.25 * depth
        assert -1.5 * depth < change["displacement_min"] < -0.5 * depth
        assert np.median(got["displacement"][near[0]["footprint"]]) == pytest.approx(
            change["displacement_median"]
        )


def test_nearest_in_process_equals_untiled(epochs, plan, tmp_path):
    res = analyze_tiled(
        epochs[1], TILE, plan=plan, reference=epochs[0], out=tmp_path / "n", npz=True
    )
    got = _same(tmp_path / "n", _untiled(epochs, plan, "nearest"), "nearest")
    _potholes_found(res, got)
    ref = res.parameters["reference"]
    assert ref["distance"] == "nearest" and ref["margin"] == pytest.approx(plan.scale.radius)
    assert ref["n_points"] == laspy.open(epochs[0]).header.point_count
    assert not (tmp_path / "n" / "tiles" / "reference_cells").exists()


def test_m3c2_on_two_workers_equals_untiled(epochs, plan, dask_client, tmp_path):
    pytest.importorskip("py4dgeo")
    res = analyze_tiled(
        epochs[1],
        TILE,
        plan=plan,
        reference=epochs[0],
        distance="m3c2",
        client=dask_client,
        out=tmp_path / "m",
        npz=True,
    )
    got = _same(tmp_path / "m", _untiled(epochs, plan, "m3c2"), "m3c2")
    widest = max(
        float(np.ptp(got["points"][d["footprint"], :2], axis=0).max()) for d in res.deformations
    )
    assert widest > TILE  # the wide pothole spans more than a tile
    _potholes_found(res, got)
    for d in res.deformations:
        assert d["change"]["significant_fraction"] > 0.5


def test_nearest_on_two_workers(epochs, plan, dask_client, tmp_path):
    analyze_tiled(
        epochs[1],
        TILE,
        plan=plan,
        reference=epochs[0],
        client=dask_client,
        out=tmp_path / "w",
        npz=True,
    )
    _same(tmp_path / "w", _untiled(epochs, plan, "nearest"), "nearest")


def test_cli_two_epochs(epochs, tmp_path):
    from click.testing import CliRunner

    from curvskel.cli import cli

    before, after = epochs
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(after),
            "--reference",
            str(before),
            "--tile",
            str(TILE),
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert run.exit_code == 0, run.output
    doc = json.loads((tmp_path / "o" / "analysis.json").read_text())
    assert doc["parameters"]["reference"]["source"] == str(before)
    assert all("change" in d for d in doc["deformations"])
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(after),
            "--reference",
            str(before),
            "--tile",
            str(TILE),
            "--align",
            "--out",
            str(tmp_path / "x"),
        ],
    )
    assert run.exit_code == 2 and "does not register them" in run.output
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(after),
            "--tile",
            str(TILE),
            "--distance",
            "m3c2",
            "--out",
            str(tmp_path / "y"),
        ],
    )
    assert run.exit_code == 2 and "needs --reference" in run.output
    run = CliRunner().invoke(
        cli,
        [
            "analyze",
            str(after),
            "--tile",
            str(TILE),
            "--reference",
            str(tmp_path / "missing.laz"),
            "--out",
            str(tmp_path / "z"),
        ],
    )
    assert run.exit_code == 2 and "does not exist" in run.output
