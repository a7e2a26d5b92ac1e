"""Tests of curvskel.core.curvature: a plain numpy oracle, analytic surfaces, PCL's own value, properties."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from curvskel.core.curvature import CurvatureField, compute_curvature
from curvskel.core.neighbors import Neighborhoods, neighbors_knn, neighbors_radius
from strategies import clouds, make_cloud, rotations, scales, seeds, translations


def _reference(points, nb: Neighborhoods):
    """Plain numpy PCA per neighbourhood: covariance about the centroid, ``eigh``.

    Returns curvature (NaN for < 3 points), ascending eigenvalues and the
    eigenvector of the smallest one (unoriented).
    """
    n = nb.n_points
    curv = np.full(n, np.nan)
    evals = np.full((n, 3), np.nan)
    normals = np.full((n, 3), np.nan)
    for i in range(n):
        q = points[nb[i]]
        if len(q) < 3:
            continue
        d = q - q.mean(axis=0)
        cov = d.T @ d / len(q)
        w, v = np.linalg.eigh(cov)
        curv[i] = w[0] / w.sum()
        evals[i] = w
        normals[i] = v[:, 0]
    return curv, evals, normals


def _csr(rows) -> Neighborhoods:
    """A Neighborhoods from explicit per-point lists."""
    indptr = np.concatenate([[0], np.cumsum([len(r) for r in rows])]).astype(np.int64)
    indices = np.array([j for r in rows for j in r], dtype=np.int64)
    return Neighborhoods(indptr, indices, "custom", {})


def _assert_same_axis(a, b, atol):
    """Unit vectors equal up to sign, row by row."""
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", a, b)), 1.0, atol=atol)


# ------------------------------------------------------------------ numpy oracle


@pytest.mark.parametrize("seed, n, k", [(0, 300, 8), (1, 200, 20), (2, 100, 3)])
def test_matches_numpy_eigh_knn(seed, n, k):
    pts = np.random.default_rng(seed).random((n, 3))
    nb = neighbors_knn(pts, k)
    field = compute_curvature(pts, nb)
    curv, evals, normals = _reference(pts, nb)
    np.testing.assert_allclose(field.curvature, curv, rtol=0, atol=1e-9)
    np.testing.assert_allclose(field.eigenvalues, evals, rtol=1e-9, atol=1e-15)
    # random blobs have well separated lambda_0 < lambda_1, so the normal is unique up to sign
    gap = (evals[:, 1] - evals[:, 0]) / evals[:, 2]
    sep = gap > 1e-3
    assert sep.mean() > 0.9
    _assert_same_axis(field.normals[sep], normals[sep], atol=1e-6)
    assert field.n_degenerate == 0
    assert field.defined.all()


@pytest.mark.parametrize("seed, n, radius", [(3, 300, 0.15), (4, 200, 0.3)])
def test_matches_numpy_eigh_radius(seed, n, radius):
    pts = np.random.default_rng(seed).random((n, 3))
    nb = neighbors_radius(pts, radius)
    field = compute_curvature(pts, nb)
    curv, evals, _ = _reference(pts, nb)
    small = nb.sizes < 3
    np.testing.assert_array_equal(np.isnan(field.curvature), small)
    np.testing.assert_allclose(field.curvature[~small], curv[~small], rtol=0, atol=1e-9)
    np.testing.assert_allclose(field.eigenvalues[~small], evals[~small], rtol=1e-9, atol=1e-15)
    assert field.n_degenerate == int(small.sum())


@given(cloud=clouds(), k=st.integers(3, 15))
@settings(max_examples=30)
def test_property_matches_numpy_eigh(cloud, k):
    nb = neighbors_knn(cloud, k)
    field = compute_curvature(cloud, nb)
    curv, _, _ = _reference(cloud, nb)
    ok = np.isfinite(field.curvature)
    np.testing.assert_allclose(field.curvature[ok], curv[ok], rtol=0, atol=1e-9)
    # NaN only for a degenerate (lambda_1 ~ 0) neighbourhood, where the reference is ~0 too
    assert np.all(np.abs(curv[~ok]) < 1e-6)
    assert np.all((field.curvature[ok] >= 0) & (field.curvature[ok] <= 1 / 3 + 1e-12))
    assert np.all(np.diff(field.eigenvalues[ok], axis=1) >= 0)


# ------------------------------------------------------------------- analytic


@given(rot=rotations(), shift=translations, seed=seeds)
@settings(max_examples=25)
def test_plane_has_zero_curvature_in_any_orientation(rot, shift, seed):
    # Every neighbourhood lies in one plane: lambda_0 = 0 exactly in exact
    # arithmetic, so only round-off (~1e-16 relative) remains.
    rng = np.random.default_rng(seed)
    flat = np.column_stack([rng.uniform(-1, 1, (150, 2)), np.zeros(150)])
    pts = flat @ rot.T + shift
    field = compute_curvature(pts, neighbors_knn(pts, 10), direction=rot[:, 2])
    assert field.n_degenerate == 0
    assert np.all(np.abs(field.curvature) <= 1e-12)
    # the normal is the rotated z axis, oriented along `direction`
    np.testing.assert_allclose(field.normals, np.broadcast_to(rot[:, 2], (150, 3)), atol=1e-9)


def _cap_curvature(theta: float) -> float:
    """Surface variation of a spherical cap of geodesic half-angle ``theta``, uniform by area.

    With polar angle phi in [0, theta] around the cap axis z, the area element
    is R^2 sin(phi) dphi dpsi; write c = cos(theta). Then
        E[z]   = R (1 + c) / 2,        E[z^2] = R^2 (1 + c + c^2) / 3
        Var z  = R^2 (1 - c)^2 / 12                        (lambda_0, the normal)
        E[x^2] = R^2 (1/2) int sin^3 / (1 - c) = R^2 (1 - c)(2 + c) / 6 = lambda_1 = lambda_2
    so lambda_0 / (lambda_0 + 2 lambda_1) = (1 - c) / (9 + 3 c). For a ball of
    Euclidean radius r about a point of the sphere, the chord r = 2 R sin(theta/2)
    gives 1 - c = r^2 / (2 R^2) and the curvature r^2 / (24 R^2 - 3 r^2) (-> r^2 / 24 R^2).
    """
    c = np.cos(theta)
    return (1 - c) / (9 + 3 * c)


@pytest.mark.parametrize("theta", [0.05, 0.3, 1.0, 2.0])
def test_cap_formula_against_numerical_integration(theta):
    # Independent check of the derivation: integrate the second moments numerically.
    area = integrate.quad(lambda p: np.sin(p), 0, theta)[0]
    ez = integrate.quad(lambda p: np.cos(p) * np.sin(p), 0, theta)[0] / area
    ez2 = integrate.quad(lambda p: np.cos(p) ** 2 * np.sin(p), 0, theta)[0] / area
    # <cos^2 psi> over a full turn is 1/2
    ex2 = 0.5 * integrate.quad(lambda p: np.sin(p) ** 3, 0, theta)[0] / area
    lam0 = ez2 - ez**2
    assert lam0 / (lam0 + 2 * ex2) == pytest.approx(_cap_curvature(theta), rel=1e-9)


def _fibonacci_sphere(n: int, radius: float) -> np.ndarray:
    """Near-uniform (by area) points on a sphere: the golden-angle spiral."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
    rho = np.sqrt(1 - z * z)
    return radius * np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


@pytest.mark.parametrize("n, big_r, r", [(8000, 2.5, 1.0), (4000, 1.0, 0.6)])
def test_sphere_matches_spherical_cap(n, big_r, r):
    pts = _fibonacci_sphere(n, big_r)
    field = compute_curvature(pts, neighbors_radius(pts, r), viewpoint=np.zeros(3))
    theta = 2 * np.arcsin(r / (2 * big_r))
    expected = _cap_curvature(theta)
    assert expected == pytest.approx(r**2 / (24 * big_r**2 - 3 * r**2), rel=1e-12)
    # the sampled cap has ~300 points: each point within a few percent, the mean within 1 %
    np.testing.assert_allclose(field.curvature, expected, rtol=0.04)
    assert field.curvature.mean() == pytest.approx(expected, rel=0.01)
    # normals are radial and face the centre (the viewpoint)
    radial = pts / np.linalg.norm(pts, axis=1, keepdims=True)
    np.testing.assert_allclose(np.einsum("ij,ij->i", field.normals, -radial), 1.0, atol=1e-3)


def _read_pcd_ascii_xyz(path):
    """x y z of an ASCII PCD: the rows after the ``DATA ascii`` header line."""
    lines = path.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("DATA")) + 1
    fields = next(line.split()[1:] for line in lines if line.startswith("FIELDS"))
    cols = [fields.index(f) for f in ("x", "y", "z")]
    return np.loadtxt(lines[start:], dtype=np.float64)[:, cols]


def test_pcl_bun0_value(shared_data):
    # PCL test/features/test_normal_estimation.cpp: computePointNormal on all of
    # bun0.pcd gives |normal| = (0.035592, 0.369596, 0.928511), curvature 0.0693136.
    path = shared_data / "pcl_test" / "bun0.pcd"
    if not path.is_file():
        pytest.skip(f"{path} not available")
    pts = _read_pcd_ascii_xyz(path)
    assert pts.shape == (397, 3)
    # one neighbourhood (point 0's) holding every point; the others empty
    nb = _csr([list(range(397))] + [[]] * 396)
    field = compute_curvature(pts, nb)
    assert field.curvature[0] == pytest.approx(0.0693136, abs=1e-4)
    np.testing.assert_allclose(np.abs(field.normals[0]), [0.035592, 0.369596, 0.928511], atol=1e-4)
    assert np.isnan(field.curvature[1:]).all() and field.n_degenerate == 0


def test_exact_at_large_coordinate_offsets():
    # Coordinates on a dyadic grid of 2**-30 so that adding 1e6 (ulp 2**-33) is
    # exact: the offset cloud is the same geometry, and any difference is lost
    # precision in the kernel (a one-pass E[x^2] - E[x]^2 would lose ~1e-4 here).
    rng = np.random.default_rng(7)
    base = np.round(make_cloud(7, 400, "dented_sheet") * 2**30) / 2**30
    shifted = base + np.array([1e6, -1e6, 1e6])
    assert np.array_equal(shifted - np.array([1e6, -1e6, 1e6]), base)
    nb = neighbors_knn(base, 12)
    ref = compute_curvature(base, nb)
    far = compute_curvature(shifted, nb)
    np.testing.assert_allclose(far.curvature, ref.curvature, rtol=0, atol=1e-9)
    np.testing.assert_allclose(far.eigenvalues, ref.eigenvalues, rtol=1e-7, atol=1e-15)
    # and a cloud not on a dyadic grid still agrees to the rounding of its input
    blob = rng.random((300, 3))
    nb = neighbors_knn(blob, 10)
    np.testing.assert_allclose(
        compute_curvature(blob + 1e6, nb).curvature,
        compute_curvature(blob, nb).curvature,
        rtol=0,
        atol=1e-6,
    )


# ---------------------------------------------------------------- degenerate


def test_degenerate_neighbourhoods_are_nan_and_counted():
    pts = np.array(
        [
            [0.0, 0, 0],
            [1, 0, 0],  # 0, 1: a pair
            [0, 0, 1],
            [1, 1, 2],
            [2, 2, 3],  # 2-4: collinear
            [5, 5, 5],
            [5, 5, 5],
            [5, 5, 5],  # 5-7: identical
            [0, 0, 0],
            [1, 0, 0],
            [0, 1, 0],
            [0, 0, 1],  # 8-11: a tetrahedron
            [np.nan, np.nan, np.nan],  # 12: invalid, empty row
        ]
    )
    rows = [
        [0, 1],
        [1],
        [2, 3, 4],
        [2, 3, 4],
        [2, 3, 4, 2],
        [5, 6, 7],
        [5, 6, 7],
        [5, 6, 7],
        [8, 9, 10, 11],
        [8, 9, 10, 11],
        [8, 9, 10, 11],
        [8, 9, 10, 11],
        [],
    ]
    field = compute_curvature(pts, _csr(rows))
    degenerate = np.arange(13) < 8
    np.testing.assert_array_equal(np.isnan(field.curvature), degenerate | (np.arange(13) == 12))
    assert np.isnan(field.normals[degenerate]).all() and np.isnan(field.normals[12]).all()
    # rows 0-7 are degenerate; the invalid (empty) row 12 is not counted
    assert field.n_degenerate == 8
    # tetrahedron 0, e_x, e_y, e_z: centroid m = (1,1,1)/4, covariance
    # (1/4) sum p p^T - m m^T = I/4 - 11^T/16, eigenvalues 1/4 - 3/16 = 1/16
    # along (1,1,1) and 1/4 twice; curvature (1/16) / (9/16) = 1/9
    np.testing.assert_allclose(field.curvature[8:12], 1 / 9, rtol=1e-12)
    np.testing.assert_allclose(field.eigenvalues[8], [1 / 16, 1 / 4, 1 / 4], rtol=1e-12)
    np.testing.assert_allclose(field.normals[8], np.ones(3) / np.sqrt(3), rtol=1e-12)
    assert isinstance(field, CurvatureField)
    np.testing.assert_array_equal(field.defined, np.isfinite(field.curvature))


# ----------------------------------------------------------------- orientation


def test_normals_unit_and_oriented():
    pts = make_cloud(8, 300, "sphere_patch")  # cap of the sphere of radius 2 about the origin
    nb = neighbors_knn(pts, 15)
    default = compute_curvature(pts, nb)
    n = default.normals
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, rtol=1e-12)
    assert np.all(n[:, 2] >= 0)  # default: +z
    # towards a viewpoint below the surface (the sphere's centre): every normal flips
    inside = compute_curvature(pts, nb, viewpoint=[0.0, 0.0, 0.0])
    assert np.all(np.einsum("ij,ij->i", inside.normals, -pts) > 0)
    np.testing.assert_allclose(inside.normals, -n, atol=1e-15)
    # a viewpoint far above agrees with +z here
    above = compute_curvature(pts, nb, viewpoint=[0.0, 0.0, 100.0])
    assert np.all(np.einsum("ij,ij->i", above.normals, [0.0, 0.0, 100.0] - pts) >= 0)
    # along a direction; the viewpoint wins when both are given
    d = np.array([1.0, 0.0, -1.0])
    along = compute_curvature(pts, nb, direction=d)
    assert np.all(along.normals @ d >= 0)
    both = compute_curvature(pts, nb, viewpoint=[0.0, 0.0, 0.0], direction=[0.0, 0.0, 1.0])
    np.testing.assert_array_equal(both.normals, inside.normals)
    # orientation does not change the curvature
    np.testing.assert_array_equal(inside.curvature, default.curvature)


# ----------------------------------------------------------------- properties


@given(cloud=clouds(), k=st.integers(4, 12), rot=rotations(), shift=translations)
@settings(max_examples=30)
def test_property_rigid_motion_invariance(cloud, k, rot, shift):
    nb = neighbors_knn(cloud, k)
    a = compute_curvature(cloud, nb)
    b = compute_curvature(cloud @ rot.T + shift, nb)
    np.testing.assert_allclose(b.curvature, a.curvature, rtol=0, atol=1e-9, equal_nan=True)
    top = np.nanmax(a.eigenvalues[:, 2])
    np.testing.assert_allclose(
        b.eigenvalues, a.eigenvalues, rtol=0, atol=1e-9 * top, equal_nan=True
    )


@given(cloud=clouds(), k=st.integers(3, 12), seed=seeds)
@settings(max_examples=30)
def test_property_permutation_equivariance(cloud, k, seed):
    n = len(cloud)
    perm = np.random.default_rng(seed).permutation(n)
    inv = np.argsort(perm)
    nb = neighbors_knn(cloud, k)
    a = compute_curvature(cloud, nb)
    # point j of the permuted cloud is point perm[j] of the original; its
    # neighbours are those of perm[j], renamed by inv
    moved = cloud[perm]
    nb_moved = _csr([inv[nb[perm[j]]].tolist() for j in range(n)])
    b = compute_curvature(moved, nb_moved)
    np.testing.assert_allclose(b.curvature, a.curvature[perm], rtol=0, atol=1e-12, equal_nan=True)
    assert b.n_degenerate == a.n_degenerate
    # recomputed neighbourhoods give the same (radius sets do not depend on order)
    r = float(np.median(np.linalg.norm(cloud - cloud.mean(axis=0), axis=1))) / 2
    c1 = compute_curvature(cloud, neighbors_radius(cloud, r)).curvature
    c2 = compute_curvature(moved, neighbors_radius(moved, r)).curvature
    np.testing.assert_allclose(c2, c1[perm], rtol=0, atol=1e-12, equal_nan=True)


@given(cloud=clouds(), k=st.integers(3, 12), s=scales)
@settings(max_examples=30)
def test_property_scale_invariance(cloud, k, s):
    # C scales as s^2, so lambda_0 / sum(lambda) is unchanged
    nb = neighbors_knn(cloud, k)
    a = compute_curvature(cloud, nb)
    b = compute_curvature(s * cloud, nb)
    np.testing.assert_allclose(b.curvature, a.curvature, rtol=0, atol=1e-9, equal_nan=True)
    top = np.nanmax(a.eigenvalues[:, 2])
    np.testing.assert_allclose(
        b.eigenvalues / s**2, a.eigenvalues, rtol=0, atol=1e-9 * top, equal_nan=True
    )


# --------------------------------------------------------------------- errors


def test_errors():
    pts = np.random.default_rng(0).random((6, 3))
    with pytest.raises(TypeError, match=r"`neighborhoods` must be a Neighborhoods; got list"):
        compute_curvature(pts, [[0, 1, 2]])
    with pytest.raises(ValueError, match=r"`neighborhoods` has 5 rows but `points` has 6 points"):
        compute_curvature(pts, neighbors_knn(pts[:5], 3))
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\); got \(6, 2\)"):
        compute_curvature(pts[:, :2], neighbors_knn(pts, 3))


# ------------------------------------------------- image windows (running moments)


def _grid_cloud(seed, h, w, invalid=0.2, offset=0.0):
    """A bumpy depth-camera-like grid, some pixels invalid (NaN), shifted by ``offset``."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:h, 0:w].astype(float)
    z = 1.0 + 0.05 * np.sin(u / 3.0) * np.cos(v / 4.0) + 1e-3 * rng.standard_normal((h, w))
    z[rng.random((h, w)) < 0.05] += 0.3  # depth jumps: isolated pixels far behind
    pts = (
        np.stack([(u - w / 2) * z / 500, (v - h / 2) * z / 500, z], axis=-1).reshape(-1, 3) + offset
    )
    valid = rng.random(h * w) >= invalid
    pts[~valid] = np.nan
    return pts, valid


@pytest.mark.parametrize(
    "seed, h, w, window",
    [(0, 17, 23, 3), (1, 30, 41, 5), (2, 25, 19, 11), (3, 9, 14, 21), (4, 1, 12, 3), (5, 40, 7, 7)],
)
def test_window_moments_match_numpy_eigh(seed, h, w, window):
    from curvskel.core.neighbors import neighbors_window

    pts, valid = _grid_cloud(seed, h, w)
    nb = neighbors_window(valid, (h, w), window)
    field = compute_curvature(pts, nb)
    # the oracle gathers each window explicitly (the lists are built on demand)
    curv, evals, normals = _reference(pts, nb)
    np.testing.assert_allclose(field.curvature, curv, rtol=0, atol=1e-9)
    ok = np.isfinite(curv)
    np.testing.assert_allclose(field.eigenvalues[ok], evals[ok], rtol=1e-9, atol=1e-15)
    sep = ok & (evals[:, 1] - evals[:, 0] > 1e-6 * evals[:, 2])  # the normal is defined
    _assert_same_axis(field.normals[sep], normals[sep], atol=1e-9)
    np.testing.assert_array_equal(nb.sizes, np.diff(nb.indptr))


def test_window_moments_exact_at_large_coordinate_offsets():
    from curvskel.core.neighbors import neighbors_window

    base, valid = _grid_cloud(6, 36, 48)
    base = np.round(base * 2**30) / 2**30  # dyadic: adding 1e6 is exact (see above)
    nb = neighbors_window(valid, (36, 48), 7)
    ref = compute_curvature(base, nb)
    far = compute_curvature(base + np.array([1e6, -1e6, 1e6]), nb)
    np.testing.assert_allclose(far.curvature, ref.curvature, rtol=0, atol=1e-9)
    curv, _, _ = _reference(base + np.array([1e6, -1e6, 1e6]), nb)
    np.testing.assert_allclose(far.curvature, curv, rtol=0, atol=1e-9)


def test_closed_form_eigen_solver_matches_eigh_on_hard_matrices():
    # Covariances whose spectra stress the closed form: far apart, a double
    # smallest (line-like), a double largest (flat disc), triple, rank 1 and 2,
    # diagonal, tiny and huge scales: point sets with exactly these covariances.
    rng = np.random.default_rng(11)
    spectra = [
        (1e-8, 1.0, 2.0),
        (1.0, 1.0 + 1e-9, 3.0),
        (1e-6, 1.0, 1.0),
        (1.0, 1.0, 1.0),
        (0.0, 0.0, 1.0),
        (0.0, 1.0, 2.0),
        (1e-3, 2e-3, 5.0),
        (2.0, 2.0 + 1e-5, 2.0 + 2e-5),
    ]
    rows, pts = [], []
    for scale in (1e-6, 1.0, 1e4):
        for spec in spectra:
            for axis_aligned in (True, False):
                q = np.eye(3) if axis_aligned else np.linalg.qr(rng.standard_normal((3, 3)))[0]
                # 6 points +-sqrt(3 l_k) e_k have covariance diag(l) exactly
                e = np.sqrt(3.0 * np.asarray(spec) * scale)[:, None] * q.T
                block = np.concatenate([e, -e]) + rng.random(3)
                rows += [list(range(len(pts) * 6, len(pts) * 6 + 6))] * 6  # each point: its block
                pts.append(block)
    pts = np.concatenate(pts)
    field = compute_curvature(pts, _csr(rows))
    curv, evals, normals = _reference(pts, _csr(rows))
    # rank 1 (0, 0, 1) is collinear: NaN, as everywhere else
    ok = evals[:, 1] > 1e-9 * evals[:, 2]
    np.testing.assert_array_equal(np.isfinite(field.curvature), ok)
    np.testing.assert_allclose(field.curvature[ok], curv[ok], rtol=0, atol=1e-12)
    trace = evals.sum(axis=1, keepdims=True)
    np.testing.assert_allclose(
        field.eigenvalues[ok] / trace[ok], evals[ok] / trace[ok], rtol=0, atol=1e-13
    )
    sep = ok & (evals[:, 1] - evals[:, 0] > 1e-6 * evals[:, 2])
    _assert_same_axis(field.normals[sep], normals[sep], atol=1e-9)


@pytest.mark.parametrize("radius", [0.004, 0.01, 0.03])
def test_radius_cells_curvature_equals_the_gathered_lists_bit_for_bit(radius):
    """Radius rows implied by the cell grid (nothing listed) give exactly the curvature of the
    listed rows through the gathered kernel: same membership, same summation order; at survey
    offsets, in random point order, with invalid points, rows from 1 to ~700 neighbours."""
    from checks import assert_implied_rows_match_the_lists
    from curvskel._kernels.eigen import pca_rows as _pca
    from curvskel.simulate import dented_sheet

    rng = np.random.default_rng(5)
    pts = dented_sheet(rng=1).cloud.points + np.array([1e6, -2e6, 300.0])
    pts = pts[rng.permutation(len(pts))]
    valid = rng.random(len(pts)) > 0.05
    pts[~valid] = np.nan
    nb = neighbors_radius(pts, radius, valid=valid)
    assert nb.parameters["search"] == "cell-grid"
    field, evals = assert_implied_rows_match_the_lists(pts, nb)
    assert np.isnan(field.curvature[~valid]).all()
    # other coordinates than the grid was built from (membership stays the built one): the sums
    # are taken over the given coordinates, as the gathered kernel does with the same rows
    moved = pts * 1.001 + 0.25
    _pca(moved, nb.indptr, nb.indices, evals, np.empty((len(pts), 3)))
    np.testing.assert_array_equal(compute_curvature(moved, nb).eigenvalues, evals)


@pytest.mark.parametrize("kind", ["survey_sheet", "blob", "exact_grid"])
def test_knn_pca_taken_by_the_search_equals_the_gathered_rows_bit_for_bit(kind):
    """The k-NN search of ``analyze`` takes each row's PCA while it has the neighbours at hand;
    the curvature from it is the gathered kernel's on the same rows, bit for bit: at survey
    offsets, with invalid points, with rows the kd-tree answered (a blob's sparse tails), on an
    exact grid (ties). It is handed over once, only for the very array it was found in, and
    the public ``neighbors_knn`` takes none."""
    from curvskel._kernels.eigen import pca_rows
    from curvskel.core.neighbors import _knn_with_moments

    rng = np.random.default_rng(8)
    if kind == "survey_sheet":
        pts = np.column_stack([rng.random((6000, 2)), 0.003 * rng.normal(size=6000)]) + [
            4e5,
            5e6,
            90.0,
        ]
    elif kind == "blob":
        pts = rng.normal(size=(5000, 3))
    else:
        g = np.stack(np.meshgrid(np.arange(60.0), np.arange(50.0)), -1).reshape(-1, 2) * 0.01
        pts = np.column_stack([g, 0.02 * np.sin(7 * g[:, 0])])
    valid = rng.random(len(pts)) > 0.1
    pts[~valid] = np.nan
    assert neighbors_knn(pts, 20, valid=valid).moments is None
    nb = _knn_with_moments(pts, 20, valid=valid)
    assert nb.moments is not None
    field = compute_curvature(pts, nb)
    assert nb.moments is None  # handed over
    evals, normals = np.empty((len(pts), 3)), np.empty((len(pts), 3))
    pca_rows(pts, nb.indptr, nb.indices, evals, normals)
    gathered = compute_curvature(pts, Neighborhoods(nb.indptr, nb.indices, "knn", {"k": 20}))
    np.testing.assert_array_equal(field.eigenvalues, gathered.eigenvalues)
    np.testing.assert_array_equal(field.normals, gathered.normals)
    np.testing.assert_array_equal(field.curvature, gathered.curvature)
    np.testing.assert_array_equal(field.eigenvalues[valid], evals[valid])
    assert np.isnan(field.curvature[~valid]).all()
    # another array (here: one coordinate moved) is not the one searched: the rows are gathered
    nb = _knn_with_moments(pts, 20, valid=valid)
    moved = pts.copy()
    moved[np.flatnonzero(valid)[7], 2] += 1e-3
    pca_rows(moved, nb.indptr, nb.indices, evals, normals)
    np.testing.assert_array_equal(compute_curvature(moved, nb).eigenvalues[valid], evals[valid])
    assert nb.moments is not None  # kept: it was not used
