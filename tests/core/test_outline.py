"""Deformation outlines: closed ordered rings that separate the footprint from its surroundings."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.core.outline import deformation_outline, outlines, ring_area
from curvskel.core.reference import fit_plane
from curvskel.io._outlines import outlines_csv, outlines_geojson
from curvskel.simulate import Bump, dented_sheet

SPACING = 0.002


@pytest.fixture(scope="module")
def dented():
    # the demo's sheet: a round dent and a 3:1 elongated one
    scene = dented_sheet(
        [
            Bump((-0.07, 0.0), -0.010, (0.015, 0.015)),
            Bump((0.07, 0.02), -0.008, (0.024, 0.008), angle=0.5),
        ],
        size=(0.3, 0.3),
        spacing=SPACING,
        noise=0.0005,
        rng=0,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return analyze(scene.cloud)


def _inside(point, ring):
    from curvskel.core.outline import _inside_ring

    return _inside_ring(point, ring)


def test_rings_are_closed_ordered_and_separate_the_footprint_from_the_rest(dented):
    """Definition check: every footprint point is inside the exterior ring (and outside its holes),
    every other point near it outside; consecutive vertices are neighbours (at most a spacing apart)."""
    assert dented.n_deformations == 2
    pts = dented.cloud.points
    for d, o in zip(dented.deformations, outlines(dented), strict=True):
        assert len(o.polygons) == 1
        ext = o.rings_uv[o.polygons[0][0]]
        holes = [o.rings_uv[h] for h in o.polygons[0][1:]]
        steps = np.linalg.norm(np.diff(np.vstack([ext, ext[:1]]), axis=0), axis=1)
        assert steps.max() <= 1.5 * SPACING  # ordered: a ring, not a cloud of crossings
        assert ring_area(ext) > 0 and all(ring_area(h) < 0 for h in holes)  # RFC 7946 winding
        members = set(d.region.indices.tolist())
        near = np.flatnonzero(np.linalg.norm(pts - pts[d.region.critical], axis=1) < 0.08)
        uv = o.plane.project(pts[near])
        for i, p in zip(near, uv, strict=True):
            inside = _inside(p, ext) and not any(_inside(p, h) for h in holes)
            assert inside == (i in members)
        # the 3-D ring lies on the surface: within the noise of the points it runs between
        r3 = o.rings[o.polygons[0][0]]
        assert np.abs(o.plane.height(r3)).max() < abs(d.description.depth)


def test_polygon_area_agrees_with_shapely_and_the_point_area_sum(dented):
    """Three independent areas of one footprint: the shoelace area here, shapely's area of the same
    rings (an oracle for the ring and hole bookkeeping), and the sum of the points' areas from the
    density (describe, on the surface). The dents slope by up to depth/sigma e^-1/2 = 0.4, so the
    surface area exceeds the projected one by about 2 %; the outline passes halfway to the outside
    points, as a point's area reaches halfway to its neighbours, so the two agree to that and the
    density estimate's error (measured: the outline 3.6 % and 4.0 % below the point-area sum)."""
    shapely = pytest.importorskip("shapely")
    for d, o in zip(dented.deformations, outlines(dented), strict=True):
        poly = shapely.Polygon(
            o.rings_uv[o.polygons[0][0]], [o.rings_uv[h] for h in o.polygons[0][1:]]
        )
        assert poly.is_valid
        assert o.area == pytest.approx(poly.area, rel=1e-12)
        assert o.area == pytest.approx(d.description.area, rel=0.05)
        # A grid: h^2 a point
        assert o.area == pytest.approx(d.region.indices.size * SPACING**2, rel=0.03)


def test_outline_of_a_disc_on_a_grid_is_the_disc():
    """A digital disc of radius 10 spacings on a unit grid: the outline halfway to the outside
    points encloses about the disc's area (pi 100 = 314; the count of grid points inside, 317,
    is the same area to the lattice's error)."""
    g = (
        np.stack(np.meshgrid(np.arange(-20, 21), np.arange(-20, 21)), axis=-1)
        .reshape(-1, 2)
        .astype(float)
    )
    pts = np.column_stack([g, np.zeros(len(g))])
    members = np.flatnonzero(np.hypot(g[:, 0], g[:, 1]) <= 10)
    o = deformation_outline(pts, members, fit_plane(pts), 1.0)
    assert o.area == pytest.approx(len(members), rel=0.02)
    assert o.area == pytest.approx(np.pi * 100, rel=0.03)
    # a footprint at the cloud's border: the ring closes between the last points (their hull,
    # 5 x 40 spacings, and the half spacing towards the inside points) and half a spacing beyond
    edge = np.flatnonzero(g[:, 0] >= 15)  # 6 columns of 41 points at the border
    o = deformation_outline(pts, edge, fit_plane(pts), 1.0)
    assert 5.5 * 40 < o.area <= 6 * 41


def test_geojson_and_csv(dented):
    doc = json.loads(outlines_geojson(dented))
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) == dented.n_deformations
    for f, d in zip(doc["features"], dented.deformations, strict=True):
        ring = f["geometry"]["coordinates"][0]
        assert f["geometry"]["type"] == "Polygon" and ring[0] == ring[-1] and len(ring[0]) == 3
        p = f["properties"]
        assert p["kind"] == d.description.kind and p["depth"] == d.description.depth
        assert p["outline_area"] > 0 and p["volume"] == d.description.volume and p["units"] == "m"
    text = outlines_csv(dented)
    header, *rows = text.strip().splitlines()
    assert header == "deformation,ring,hole,vertex,x_m,y_m,z_m,u_m,v_m"
    assert {r.split(",")[0] for r in rows} == {"0", "1"}
