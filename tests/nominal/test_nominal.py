"""Inspection against a reference: exact mesh distances, trimmed ICP, analyze --reference/--align.

The numbers are checked against analytic values: the signed distance of a
box, the tessellation error of a cylinder section (its sagitta), the pose of a
simulated scan of a flanged CAD panel moved by a known transform (against
the Cramer-Rao bound of that scan), and the dent's depth.
"""

from __future__ import annotations

import json
import warnings

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import given, settings
from nominal_scenes import corners, panel_mesh, panel_scan, pose_error_bound, rigid

from curvskel._kernels.meshdist import MeshQuery
from curvskel.cli import main
from curvskel.errors import CloudFormatError
from curvskel.nominal import (
    MeshReference,
    analyze_against,
    mesh_reference,
    read_reference,
    read_transform,
    transform_cloud,
)
from curvskel.nominal.registration import check_rigid, register, transform_points
from strategies import rotations

NOISE = 0.0003
DENT_DEPTH = 0.004
MOTION = rigid(3.0, (1.0, 2.0, 0.5), (0.03, -0.02, 0.015))  # 3 degrees, 3.9 cm


def _segment_distance(p, a, b):
    ab = b - a
    t = np.clip(((p - a) * ab).sum(axis=-1) / (ab * ab).sum(axis=-1), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _brute_distance(p, tri):
    """Distance of p to every triangle, the textbook way (independent of Ericson's region test):
    the plane distance where the projection falls inside, else the nearest of the three edges."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1)[:, None]
    h = ((p - a) * n).sum(axis=1)
    q = p - h[:, None] * n
    inside = np.ones(len(tri), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= (np.cross(v - u, q - u) * n).sum(axis=1) >= 0
    edges = np.min(
        [_segment_distance(p, a, b), _segment_distance(p, b, c), _segment_distance(p, c, a)], axis=0
    )
    return np.where(inside, np.abs(h), edges).min()


def _box(half):
    """A closed box as 12 outward-wound triangles."""
    trimesh = pytest.importorskip("trimesh")
    return trimesh.creation.box(extents=2 * np.asarray(half))


def test_mesh_distance_is_exact_against_a_brute_force_search():
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    q = MeshQuery(mesh.vertices, mesh.faces)
    pts = np.random.default_rng(3).normal(0.0, 0.08, (300, 3))
    d, near, _, _ = q.signed_distance(pts)
    tri = mesh.vertices[mesh.faces]
    expected = np.array([_brute_distance(p, tri) for p in pts])
    np.testing.assert_allclose(np.abs(d), expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(pts - near, axis=1), expected, atol=1e-12)


def test_signed_distance_of_a_box_is_the_analytic_one_at_faces_edges_and_corners():
    """Box of half-sides h: outside, |max(|p| - h, 0)|; inside, max(|p| - h) (negative). A box has
    90-degree edges, where a face normal alone gives the wrong sign; the pseudo-normals do not."""
    half = np.array([0.3, 0.2, 0.1])
    ref = mesh_reference(_box(half))
    assert ref.watertight
    pts = np.random.default_rng(0).uniform(-1.5 * half, 1.5 * half, (4000, 3))
    e = np.abs(pts) - half
    truth = np.where((e > 0).any(axis=1), np.linalg.norm(np.maximum(e, 0.0), axis=1), e.max(axis=1))
    np.testing.assert_allclose(ref.displacement(pts), truth, atol=1e-12)


def test_inside_out_box_is_turned_outwards():
    trimesh = pytest.importorskip("trimesh")
    box = _box([0.1, 0.1, 0.1])
    flipped = trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)
    ref = mesh_reference(flipped)
    assert ref.displacement(
        np.array([[0.0, 0.0, 0.2], [0.0, 0.0, 0.05]])
    ).tolist() == pytest.approx([0.1, -0.05])


def test_faces_wound_both_ways_are_made_to_agree():
    """Four triangles of a flat strip, the second wound the other way: without the repair the
    sign would flip over it."""
    pytest.importorskip("trimesh")
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [2, 0, 0], [2, 1, 0]])
    f = np.array([[0, 1, 2], [2, 3, 1], [1, 4, 3], [4, 5, 3]])
    ref = mesh_reference((v, f))
    d = ref.displacement(
        np.array([[0.2, 0.2, 0.1], [0.8, 0.8, 0.1], [1.5, 0.5, 0.1], [1.8, 0.7, 0.1]])
    )
    assert d.tolist() == pytest.approx([0.1] * 4)


def _cylinder_section(radius, arc, n_arc, length, n_len):
    """Open cylinder section about the y axis, facets spanning arc / n_arc, normals outwards."""
    th = np.linspace(-arc / 2, arc / 2, n_arc + 1)
    y = np.linspace(-length / 2, length / 2, n_len + 1)
    tt, yy = np.meshgrid(th, y)
    v = np.column_stack([radius * np.sin(tt.ravel()), yy.ravel(), radius * np.cos(tt.ravel())])
    idx = np.arange(v.shape[0]).reshape(n_len + 1, n_arc + 1)
    f = np.vstack(
        [
            np.column_stack([idx[:-1, :-1].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()]),
            np.column_stack([idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()]),
        ]
    )
    return v, f


def test_cylinder_section_distance_error_is_bounded_by_the_sagitta():
    """A facet spanning dtheta of a radius-R cylinder lies R cos(dtheta/2) from the axis, so a
    point at radius rho and angle phi from the facet's middle is rho cos(phi) - R cos(dtheta/2)
    from it, against rho - R from the cylinder: the error R(1 - cos(dtheta/2)) - rho(1 - cos(phi))
    lies in [(1 - rho/R) s, s], s = R(1 - cos(dtheta/2)) the sagitta, and reaches s over the
    facets' middles."""
    radius, arc, n_arc = 0.5, np.radians(60.0), 40
    v, f = _cylinder_section(radius, arc, n_arc, 0.4, 20)
    ref = mesh_reference((v, f))
    sagitta = radius * (1 - np.cos(arc / n_arc / 2))  # 0.043 mm for 1.5-degree facets
    g = np.random.default_rng(1)
    th = g.uniform(-0.45 * arc, 0.45 * arc, 5000)
    rho = radius + g.uniform(-0.005, 0.005, th.size)
    pts = np.column_stack([rho * np.sin(th), g.uniform(-0.15, 0.15, th.size), rho * np.cos(th)])
    err = ref.displacement(pts) - (rho - radius)
    assert err.max() <= sagitta * (1 + 1e-9)
    assert (err >= (1 - rho / radius) * sagitta - 1e-12).all()
    assert err.max() > 0.95 * sagitta  # the bound is the tessellation's, and it is reached


def test_points_beyond_an_open_border_are_not_measured():
    ref = mesh_reference(
        (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]), np.array([[0, 1, 2], [1, 3, 2]]))
    )
    d = ref.displacement(np.array([[0.5, 0.5, 0.01], [1.2, 0.5, 0.01], [1.001, 0.5, 0.01]]))
    assert d[0] == pytest.approx(0.01) and np.isnan(d[1])
    # Over the border by less than it is above it
    assert d[2] == pytest.approx(np.hypot(0.001, 0.01))


def test_reading_meshes_and_the_errors_of_a_mesh_without_faces(tmp_path):
    pytest.importorskip("trimesh")
    v, f = panel_mesh(step=0.05)
    path = tmp_path / "part.obj"
    path.write_text(
        "".join(f"v {a} {b} {c}\n" for a, b, c in v)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f)
    )
    ref = read_reference(path)
    assert isinstance(ref, MeshReference) and len(ref.query.faces) == len(f)
    empty = tmp_path / "points.obj"
    empty.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    with pytest.raises(CloudFormatError, match="has no triangle faces"):
        read_reference(empty)
    with pytest.raises(ValueError, match=r"`faces` must have shape \(F, 3\)"):
        mesh_reference((v, np.zeros((0, 3), dtype=int)))


def test_transform_files_and_non_rigid_matrices(tmp_path):
    good = tmp_path / "init.txt"
    np.savetxt(good, MOTION)
    np.testing.assert_allclose(read_transform(good), MOTION)
    for bad, what in (
        (np.diag([1.01, 1, 1, 1]), "not rigid"),
        (np.diag([-1.0, 1, 1, 1]), "not rigid"),
        (np.eye(3), "must be a 4 x 4"),
        (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), "last row"),
    ):
        with pytest.raises(ValueError, match=what):
            check_rigid(bad)


@pytest.fixture(scope="module")
def panel():
    """The flanged panel's mesh reference, and a dented scan of it moved by MOTION."""
    pytest.importorskip("trimesh")
    v, f = panel_mesh()
    pts, disp, normals = panel_scan(noise=NOISE, dent=(0.1, 0.05, DENT_DEPTH, 0.02), rng=0)
    return {
        "ref": mesh_reference((v, f), source="panel"),
        "points": pts,
        "normals": normals,
        "moved": transform_points(pts, MOTION),
    }


def test_registration_recovers_the_transform_to_a_tenth_of_the_noise_at_the_edge(panel):
    """38,000 points with 0.3 mm noise: the Cramer-Rao bound of the pose puts the corners at
    0.034 sigma (pose_error_bound); the fit, not pulled by the 4 mm dent, must be within 0.1 sigma."""
    bound = pose_error_bound(panel["points"], panel["normals"], NOISE, corners())
    assert bound < 0.05 * NOISE
    reg = register(panel["moved"], panel["ref"])
    back = reg.apply(transform_points(corners(), MOTION))
    err = np.linalg.norm(back - corners(), axis=1).max()
    assert err < 0.1 * NOISE
    assert reg.converged and reg.unconstrained == 0
    assert reg.rotation_deg == pytest.approx(3.0, abs=0.01)
    assert reg.residual == pytest.approx(NOISE, rel=0.1)  # what is left is the noise


def test_aligned_analysis_measures_the_dent_to_five_percent(panel):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_against(panel["moved"], panel["ref"], align=True)
    (dent,) = result.deformations
    assert dent.description.kind == "dent"
    assert abs(dent.description.depth) == pytest.approx(DENT_DEPTH, rel=0.05)
    # the deepest point of the footprint is where the dent was put (10, 5) cm, in the part's frame
    assert np.hypot(*(result.cloud.points[dent.region.critical][:2] - [0.1, 0.05])) < 0.01
    a = result.parameters["alignment"]
    assert a["method"] == "trimmed point-to-plane ICP" and a["residual"] == pytest.approx(
        NOISE, rel=0.1
    )
    assert np.allclose(np.array(a["matrix"]) @ MOTION, np.eye(4), atol=1e-4)
    assert result.parameters["nominal"]["distance"] == "exact point-to-triangle"


def test_a_plane_leaves_three_directions_unconstrained_and_says_so():
    ref = mesh_reference(
        (
            np.array([[-1.0, -1, 0], [1, -1, 0], [-1, 1, 0], [1, 1, 0]]),
            np.array([[0, 1, 2], [1, 3, 2]]),
        )
    )
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (2000, 3)) * [1, 1, 0] + [0.0, 0.0, 0.01]
    with pytest.warns(UserWarning, match="does not fix 3 of the 6 directions"):
        reg = register(pts, ref)
    assert reg.unconstrained == 3
    assert reg.translation[2] == pytest.approx(-0.01, abs=1e-9)


def test_a_reference_that_does_not_overlap_the_scan_is_refused(panel):
    square = mesh_reference(
        (np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]), np.array([[0, 1, 2], [1, 3, 2]]))
    )
    # 20 % over it
    beside = np.random.default_rng(0).uniform(0, 1, (3000, 3)) * [1, 1, 0] + [
        0.8,
        0.0,
        0.0,
    ]
    with pytest.raises(ValueError, match="does not overlap the scan: only 2.% .*--align"):
        analyze_against(beside, square)
    high = panel["points"] + [0.0, 0.0, 0.1]
    with pytest.raises(ValueError, match="not the same frame or not the same units"):
        analyze_against(high, panel["ref"])


def test_transform_cloud_moves_points_viewpoint_and_normals():
    from curvskel.cloud import PointCloud

    pts = np.random.default_rng(0).normal(size=(10, 3))
    n = np.tile([0.0, 0.0, 1.0], (10, 1))
    cloud = PointCloud(
        pts,
        np.ones(10, bool),
        fields={"nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]},
        viewpoint=np.zeros(3),
    )
    moved = transform_cloud(cloud, MOTION)
    np.testing.assert_allclose(moved.points, transform_points(pts, MOTION))
    np.testing.assert_allclose(moved.viewpoint, MOTION[:3, 3])
    np.testing.assert_allclose(
        np.column_stack([moved.fields[k] for k in ("nx", "ny", "nz")]), n @ MOTION[:3, :3].T
    )


def test_cli_analyze_against_a_cad_mesh_in_one_line(tmp_path, capsys):
    trimesh = pytest.importorskip("trimesh")
    from curvskel.io import write_ply

    v, f = panel_mesh()
    trimesh.Trimesh(v, f, process=False).export(tmp_path / "part.stl")
    pts, _, _ = panel_scan(noise=NOISE, dent=(0.1, 0.05, DENT_DEPTH, 0.02), rng=1)
    write_ply(tmp_path / "scan.ply", transform_points(pts, MOTION))
    out = tmp_path / "r"
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "scan.ply"),
                "--reference",
                str(tmp_path / "part.stl"),
                "--align",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["parameters"]["nominal"]["kind"] == "mesh"
    assert doc["parameters"]["alignment"]["rotation_deg"] == pytest.approx(3.0, abs=0.01)
    (d,) = doc["deformations"]
    assert d["kind"] == "dent" and abs(d["depth"]["value"]) == pytest.approx(DENT_DEPTH, rel=0.05)
    arrays = np.load(out / "points.npz")
    assert np.nanmin(arrays["displacement"]) < -0.9 * DENT_DEPTH
    geo = json.loads((out / "deformations.geojson").read_text())
    assert [feat["properties"]["kind"] for feat in geo["features"]] == ["dent"]
    assert (out / "outlines.csv").read_text().startswith("deformation,ring,hole,vertex,x_m")

    # one clear error naming the problem and the fix
    np.savetxt(tmp_path / "scaled.txt", np.diag([2.0, 2.0, 2.0, 1.0]))
    capsys.readouterr()
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "scan.ply"),
                "--reference",
                str(tmp_path / "part.stl"),
                "--align",
                "--init",
                str(tmp_path / "scaled.txt"),
            ]
        )
        == 2
    )
    assert "curvskel: error: `--init scaled.txt` is not rigid" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "scan.ply"), "--align"]) == 2
    assert "--align needs --reference REF" in capsys.readouterr().err


def test_a_reference_scan_instead_of_a_mesh():
    """A second, undented scan of the curved top (another noise draw) as the reference: the dent's
    depth within 5 % and nothing else found (the reference's noise is averaged by its
    neighbourhoods). On folds (the flanges' corners) a cloud reference's neighbourhood centroids
    cut the corner; a mesh is the reference for parts with sharp edges."""
    pts, _, _ = panel_scan(noise=NOISE, dent=(0.1, 0.05, DENT_DEPTH, 0.02), rng=0, flanges=False)
    ref_pts, _, _ = panel_scan(noise=NOISE, dent=(0.0, 0.0, 0.0, 0.02), rng=7, flanges=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_against(pts, ref_pts)
    (dent,) = result.deformations
    assert abs(dent.description.depth) == pytest.approx(DENT_DEPTH, rel=0.05)
    assert (
        result.parameters["nominal"]["kind"] == "cloud" and result.parameters["alignment"] is None
    )


def _sheet(rng, dent=0.0, sigma=0.015, noise=0.0005, spacing=0.002):
    """A 30 x 30 cm jittered grid with a Gaussian dent at the middle (depth ``dent``, width ``sigma``)."""
    x, y = np.meshgrid(np.arange(-0.15, 0.15, spacing), np.arange(-0.15, 0.15, spacing))
    x = x.ravel() + rng.uniform(-0.25, 0.25, x.size) * spacing
    y = y.ravel() + rng.uniform(-0.25, 0.25, y.size) * spacing
    z = dent * np.exp(-(x**2 + y**2) / (2 * sigma**2)) + rng.normal(0.0, noise, x.size)
    return np.column_stack([x, y, z])


def test_m3c2_distances_and_their_level_of_detection():
    """Two scans (0.5 mm noise, 2 mm spacing) of a sheet, the second with an 8 mm dent of width
    sigma = 15 mm. LoD95 = 1.96 sqrt(s1^2/n1 + s2^2/n2) (Lague et al. 2013, Eq. 1) with both spreads
    the noise and n the points in a cylinder of radius r, pi r^2 / spacing^2. M3C2 averages the
    dent over its cylinder: the depth it can see is 8 mm x (1 - exp(-r^2 / 2 sigma^2)) 2 sigma^2 / r^2."""
    pytest.importorskip("py4dgeo")
    g = np.random.default_rng(0)
    ref, scan, flat = _sheet(g), _sheet(g, dent=-0.008), _sheet(g)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze_against(scan, ref, distance="m3c2")
        nearest = analyze_against(scan, ref)
        unchanged = analyze_against(flat, ref, distance="m3c2")
    m = result.parameters["nominal"]["m3c2"]
    r = m["cyl_radius"]
    n = np.pi * r * r / 0.002**2
    assert m["median_lod95"] == pytest.approx(1.96 * 0.0005 * np.sqrt(2 / n), rel=0.1)
    seen = 0.008 * (1 - np.exp(-r * r / (2 * 0.015**2))) * 2 * 0.015**2 / (r * r)
    (dent,) = result.deformations
    assert abs(dent.description.depth) == pytest.approx(seen, rel=0.03)
    assert abs(nearest.deformations[0].description.depth) == pytest.approx(0.008, rel=0.03)
    # nothing changed: nothing found, and about 5 % of the points beyond their LoD95 by chance
    assert unchanged.n_deformations == 0
    assert 0.03 < unchanged.parameters["nominal"]["m3c2"]["significant_fraction"] < 0.09
    lod = result.cloud.fields["lod95"]
    assert lod.shape == (len(scan),) and np.isfinite(lod).all()
    np.testing.assert_array_equal(
        result.cloud.fields["significant"], np.abs(result.displacement) > lod
    )


def test_m3c2_needs_a_reference_cloud(panel):
    with pytest.raises(ValueError, match="m3c2 compares two clouds, and the reference is a mesh"):
        analyze_against(panel["points"], panel["ref"], distance="m3c2")


def test_cli_m3c2_writes_the_level_of_detection(tmp_path):
    pytest.importorskip("py4dgeo")
    from plyfile import PlyData

    g = np.random.default_rng(1)
    np.savetxt(tmp_path / "before.xyz", _sheet(g))
    np.savetxt(tmp_path / "after.xyz", _sheet(g, dent=-0.008))
    out = tmp_path / "r"
    assert (
        main(
            [
                "analyze",
                str(tmp_path / "after.xyz"),
                "--reference",
                str(tmp_path / "before.xyz"),
                "--distance",
                "m3c2",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    doc = json.loads((out / "analysis.json").read_text())
    assert (
        doc["parameters"]["nominal"]["distance"] == "M3C2 (py4dgeo)" and doc["n_deformations"] == 1
    )
    names = PlyData.read(str(out / "points.ply"))["vertex"].data.dtype.names
    assert {
        "scalar_lod95",
        "scalar_m3c2_distance",
        "scalar_significant",
        "scalar_displacement",
    } <= set(names)
    assert not any(n.startswith("scalar_input_") for n in names)
    arrays = np.load(out / "points.npz")
    assert {"lod95", "m3c2_distance", "significant", "displacement"} <= set(arrays.files)
    np.testing.assert_array_equal(
        arrays["significant"], np.abs(arrays["m3c2_distance"]) > arrays["lod95"]
    )
    assert main(["analyze", str(tmp_path / "after.xyz"), "--distance", "m3c2"]) == 2


@settings(max_examples=15)
@given(
    rotation=rotations(), shift=st.tuples(*[st.floats(-2.0, 2.0)] * 3), seed=st.integers(0, 2**16)
)
def test_mesh_distance_is_invariant_under_rigid_motions(rotation, shift, seed):
    """Moving the mesh and the points together changes no signed distance (the search's trees
    and radius classes are built in whatever frame the mesh is in)."""
    trimesh = pytest.importorskip("trimesh")
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.1)
    pts = np.random.default_rng(seed).normal(0.0, 0.08, (200, 3))
    d0 = MeshQuery(mesh.vertices, mesh.faces).signed_distance(pts)[0]
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = rotation, shift
    d1 = MeshQuery(transform_points(mesh.vertices, m), mesh.faces).signed_distance(
        transform_points(pts, m)
    )[0]
    np.testing.assert_allclose(d1, d0, atol=1e-12)


@settings(max_examples=10, deadline=None)
@given(rotation=rotations(), seed=st.integers(0, 2**16))
def test_registration_undoes_a_small_rigid_motion_of_an_exact_copy(rotation, seed):
    """A noise-free copy of the box's surface points, moved by a few degrees (the hypothesis rotation
    scaled down) and centimetres, comes back to the identity."""
    half = np.array([0.3, 0.2, 0.1])
    ref = mesh_reference(_box(half))
    g = np.random.default_rng(seed)
    pts = g.uniform(-half, half, (3000, 3))
    axis = g.integers(0, 3, 3000)
    # Onto the faces
    pts[np.arange(3000), axis] = np.where(g.random(3000) < 0.5, -1, 1) * half[axis]
    from scipy.spatial.transform import Rotation

    small = Rotation.from_rotvec(
        Rotation.from_matrix(rotation).as_rotvec() * (np.radians(4) / np.pi)
    ).as_matrix()
    m = np.eye(4)
    m[:3, :3], m[:3, 3] = small, g.uniform(-0.02, 0.02, 3)
    reg = register(transform_points(pts, m), ref, init=np.eye(4))
    np.testing.assert_allclose(reg.matrix @ m, np.eye(4), atol=1e-6)


def test_an_open_mesh_facing_away_from_the_sensor_is_flagged():
    from curvskel.cloud import PointCloud

    v = np.array([[-1.0, -1, 0], [1, -1, 0], [-1, 1, 0], [1, 1, 0]])
    down = mesh_reference((v, np.array([[0, 2, 1], [1, 2, 3]])))  # normals -z
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (500, 3)) * [1, 1, 0.001]
    cloud = PointCloud(pts, np.ones(500, bool), viewpoint=np.array([0.0, 0.0, 2.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(UserWarning, match="point away from the sensor"):
            analyze_against(cloud, down)


def test_a_vertices_faces_pair_is_a_mesh_reference():
    """``analyze_against(scan, (vertices, faces))`` measures against the mesh, as
    ``mesh_reference((vertices, faces))`` does; a float pair is still read as a cloud."""
    verts, faces = panel_mesh()
    pts, true_disp, _ = panel_scan(flanges=False)
    pair = analyze_against(pts, (verts, faces))
    meshed = analyze_against(pts, mesh_reference((verts, faces)))
    assert pair.parameters["nominal"] == meshed.parameters["nominal"]
    np.testing.assert_array_equal(pair.displacement, meshed.displacement)
    ok = np.isfinite(pair.displacement)
    assert ok.mean() > 0.99
    # the noise is along the true normals, 0.3 mm: the distance is the truth within it
    assert np.median(np.abs(pair.displacement[ok] - true_disp[ok])) < 0.0005
    assert pair.n_deformations == 1
    with pytest.raises(ValueError):  # two points, floats: a (too small) cloud, not a mesh
        analyze_against(pts, (verts[0], verts[1]))
