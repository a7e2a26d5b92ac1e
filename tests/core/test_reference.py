"""The reference surface's nearest-point search against scipy's kd-tree, and its displacement."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from curvskel._kernels.columngrid import ColumnGrid
from curvskel.core.reference import ReferenceSurface
from strategies import cloud_kinds, make_cloud, seeds


def _check_against_kdtree(ref, queries):
    """Nearest distances equal to the kd-tree's bit for bit; the same point wherever the
    nearest is unique (at exact ties either is the nearest)."""
    rows = np.arange(len(queries))
    nn = ColumnGrid(ref).nearest(queries, rows)
    dist, index = cKDTree(ref).query(queries, k=2)  # the second nearest tells ties apart
    d2 = ((queries - ref[nn]) ** 2).sum(axis=1)
    np.testing.assert_array_equal(np.sqrt(d2), dist[:, 0])
    unique = dist[:, 1] > dist[:, 0]
    np.testing.assert_array_equal(nn[unique], index[unique, 0])
    return nn


@settings(max_examples=40, deadline=None)
@given(
    seed=seeds,
    kind=cloud_kinds,
    n=st.integers(3, 400),
    spread=st.sampled_from([0.0, 0.01, 0.3, 3.0]),
    offset=st.sampled_from([0.0, 1e6]),
)
def test_nearest_equals_kdtree(seed, kind, n, spread, offset):
    """Surfaces, blobs and queries from on the surface to far off it (the kd-tree fallback),
    at survey offsets of 1e6."""
    rng = np.random.default_rng(seed)
    ref = make_cloud(seed, n, kind) + offset
    queries = ref[rng.integers(0, n, 300)] + spread * rng.normal(size=(300, 3))
    _check_against_kdtree(ref, queries)


def test_nearest_on_a_pressed_camera_frame_equals_kdtree():
    """The use it is built for: a frame of the pressed sheet against the undeformed one (the
    deepest points 6 mm off it, several columns away), all 9 000+ pixels."""
    from curvskel.simulate import Camera, Sheet, Sphere, Trajectory, simulate_sequence

    traj = Trajectory(n_frames=3, approach=1, press=1, hold=1, release=0, max_depth=0.006)
    seq = simulate_sequence(
        [Sphere(0.02)],
        traj,
        sheet=Sheet(size=(0.2, 0.2)),
        sampling="camera",
        camera=Camera(width=160, height=120, fx=143.0, distance=0.3),
        rng=2,
    )
    ref, frame = seq.frames[0].cloud, seq.frames[-1].cloud
    nn = _check_against_kdtree(ref.points[ref.valid], frame.points[frame.valid])
    assert len(nn) > 9000


def test_nearest_exact_ties_and_degenerate_references():
    grid = np.stack(np.meshgrid(np.arange(40.0), np.arange(30.0)), -1).reshape(-1, 2) * 0.01
    sheet = np.column_stack([grid, np.zeros(len(grid))])
    # queries halfway between grid points: two or four nearest at exactly the same distance
    _check_against_kdtree(sheet, sheet + [0.005, 0.005, 0.0])
    _check_against_kdtree(sheet, sheet + [0.005, 0.0, 0.002])
    line = np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.zeros(50)])
    _check_against_kdtree(line, np.random.default_rng(1).normal(size=(100, 3)))
    one = np.array([[1.0, 2.0, 3.0]])
    assert (ColumnGrid(one).nearest(np.zeros((4, 3)), np.arange(4)) == 0).all()
    same = np.repeat(one, 5, axis=0)
    assert ColumnGrid(same).nearest(np.zeros((2, 3)), np.arange(2)).tolist() == [0, 0]


def test_displacement_equals_the_plain_kdtree_computation():
    rng = np.random.default_rng(4)
    xy = rng.random((3000, 2))
    ref_pts = np.column_stack([xy, 0.02 * np.sin(4 * xy[:, 0])]) + [5e5, 4e6, 12.0]
    normals = rng.normal(size=(3000, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    surf = ReferenceSurface(ref_pts, normals)
    pts = ref_pts[rng.integers(0, 3000, 2000)] + 0.01 * rng.normal(size=(2000, 3))
    valid = rng.random(2000) > 0.1
    pts[~valid] = np.nan
    got = surf.displacement(pts, valid)
    _, nn = cKDTree(ref_pts).query(pts[valid])
    want = np.einsum("ij,ij->i", pts[valid] - ref_pts[nn], normals[nn])
    np.testing.assert_allclose(got[valid], want, rtol=0, atol=1e-15)
    assert np.isnan(got[~valid]).all()


def test_reference_surface_errors():
    pts = np.zeros((4, 3))
    with pytest.raises(ValueError, match="shape of `points`"):
        ReferenceSurface(pts, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN|finite"):
        ReferenceSurface(np.full((4, 3), np.nan), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="at least one point"):
        ReferenceSurface(np.zeros((0, 3)), np.zeros((0, 3)))


# ------------------------------------------------------------ fit_quadric: curved references

# z = a x^2 + b x y + c y^2 + d x + e y + f (metres; curvatures of ~1 /m, a panel of radius ~1 m)
_QUAD = (0.8, 0.3, -0.5, 0.05, -0.03, 0.2)


def _quad_z(x, y, coef=_QUAD):
    a, b, c, d, e, f = coef
    return a * x * x + b * x * y + c * y * y + d * x + e * y + f


def _annulus(rng, n, centre=(0.0, 0.0), inner=0.05, outer=0.1):
    """``n`` points uniform over an annulus (a reference ring around a deformation)."""
    r = np.sqrt(rng.uniform(inner**2, outer**2, n))
    t = rng.uniform(0.0, 2 * np.pi, n)
    return centre[0] + r * np.cos(t), centre[1] + r * np.sin(t)


def _expected_coefficients(plane, coef=_QUAD):
    """The quadric's height over a plane whose normal is +z, in its (u, v) frame: with
    (x, y) = o + u A0 + v A1 (o, A0, A1 the plane's origin and axes, in-plane), the quadric
    F is expanded exactly about o: c0 = F(o) - o_z, (c1, c2) = grad F(o) . (A0, A1),
    c3 = A0' H A0 / 2, c4 = A0' H A1, c5 = A1' H A1 / 2 with H = [[2a, b], [b, 2c]]."""
    a, b, c, d, e, _ = coef
    o = plane.origin
    a0, a1 = plane.axes[0, :2], plane.axes[1, :2]
    grad = np.array([2 * a * o[0] + b * o[1] + d, b * o[0] + 2 * c * o[1] + e])
    hess = np.array([[2 * a, b], [b, 2 * c]])
    return np.array(
        [
            _quad_z(o[0], o[1], coef) - o[2],
            grad @ a0,
            grad @ a1,
            a0 @ hess @ a0 / 2,
            a0 @ hess @ a1,
            a1 @ hess @ a1 / 2,
        ]
    )


def test_quadric_coefficients_in_a_given_horizontal_frame():
    """Noise-free samples of the quadric over an annulus centred at (1.5, -2), in a frame with
    origin (1.5, -2, 1) and axes x, y: the coefficients are the analytic expansion about
    (1.5, -2) (f(1.5, -2) - 1 = -1.765, slopes 1.85 and 2.42, then a, b, c), to round-off."""
    from curvskel.core.reference import Plane, fit_quadric

    rng = np.random.default_rng(0)
    x, y = _annulus(rng, 600, centre=(1.5, -2.0))
    pts = np.column_stack([x, y, _quad_z(x, y)])
    frame = Plane(np.array([1.5, -2.0, 1.0]), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, 600)
    quad = fit_quadric(pts, frame)
    want = _expected_coefficients(frame)
    np.testing.assert_allclose(
        want[:3],
        [
            0.8 * 2.25 + 0.3 * -3.0 - 0.5 * 4.0 + 0.075 + 0.06 + 0.2 - 1.0,
            2 * 0.8 * 1.5 + 0.3 * -2.0 + 0.05,
            0.3 * 1.5 + 2 * -0.5 * -2.0 - 0.03,
        ],
        rtol=1e-15,
    )
    np.testing.assert_allclose(quad.quadric, want, rtol=0, atol=1e-11)
    assert quad.n_inliers == 600 and quad.residual < 1e-14
    # the frame is kept, only the quadric, residual and inliers are new
    assert quad.origin is frame.origin and quad.normal is frame.normal and quad.axes is frame.axes
    assert frame.quadric is None
    np.testing.assert_allclose(quad.height(pts), 0.0, atol=1e-14)
    np.testing.assert_allclose(quad.height(pts + [0.0, 0.0, 2e-3]), 2e-3, rtol=1e-10)
    assert quad.to_dict()["quadric"] == pytest.approx(want.tolist(), abs=1e-11)


def test_quadric_over_a_fitted_plane_of_a_symmetric_ring():
    """A ring symmetric about its centre (every point and its antipode) of z = a u^2 + b u v +
    c v^2: cov(x, z) = cov(y, z) = 0 by symmetry, so fit_plane's normal is +z to round-off and
    the quadric over it is exact, in the plane's own (PCA) axes."""
    from curvskel.core.reference import fit_plane, fit_quadric

    coef = (0.8, 0.3, -0.5, 0.0, 0.0, 0.0)
    rng = np.random.default_rng(1)
    x, y = _annulus(rng, 400)
    x, y = np.r_[x, -x], np.r_[y, -y]
    pts = np.column_stack([x, y, _quad_z(x, y, coef)]) + [300.0, -70.0, 12.0]
    plane = fit_plane(pts)
    assert abs(plane.normal[2] - 1.0) < 1e-15 and np.abs(plane.normal[:2]).max() < 1e-12
    quad = fit_quadric(pts, plane)
    # the expansion in the plane frame, about its origin (the centroid, 300 -70 12 + mean z)
    shifted = (plane.origin - [300.0, -70.0, 12.0], plane.normal, plane.axes)
    want = _expected_coefficients(type(plane)(*shifted, 0.0, 0), coef)
    np.testing.assert_allclose(quad.quadric, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(quad.height(pts), 0.0, atol=1e-11)
    # moved by delta along z = along the normal: height delta
    np.testing.assert_allclose(quad.height(pts + [0.0, 0.0, 1e-3]), 1e-3, rtol=1e-7)
    # without the quadric the plane leaves the curvature: heights up to ~a r^2 = 8 mm
    assert np.abs(plane.height(pts)).max() > 3e-3


def test_quadric_over_a_slightly_tilted_fitted_plane():
    """The full quadric (slopes 0.05 and -0.03): fit_plane tilts by ~3.3 degrees, and over a
    tilted plane the quadric surface is a quadric in (u, v) only to second order (the height
    enters itself through the rotation: an error ~ a^2 tilt r^3 ~ 4e-5 m over the 0.1 m ring,
    measured 3.8e-5). The height difference a displacement by delta = 1 mm along z makes is
    compared with the exact one: the distance along the plane normal from p + delta z back to
    the true surface (a scalar root, brentq), for which the fit's own error cancels."""
    from scipy.optimize import brentq

    from curvskel.core.reference import fit_plane, fit_quadric

    rng = np.random.default_rng(0)
    x, y = _annulus(rng, 600)
    pts = np.column_stack([x, y, _quad_z(x, y)])
    plane = fit_plane(pts)
    tilt = np.degrees(np.arccos(plane.normal[2]))
    assert 2.0 < tilt < 5.0
    quad = fit_quadric(pts, plane)
    assert np.abs(quad.height(pts)).max() < 1e-4  # measured 3.8e-5 (the plane alone: 9 mm)
    assert np.abs(plane.height(pts)).max() > 5e-3
    delta, n = 1e-3, plane.normal
    probe = pts[:60]
    exact = []
    for p in probe:
        q = p + [0.0, 0.0, delta]
        exact.append(
            brentq(
                lambda h, q=q: (q - h * n)[2] - _quad_z(*(q - h * n)[:2]), -0.05, 0.05, xtol=1e-16
            )
        )
    got = quad.height(probe + [0.0, 0.0, delta]) - quad.height(probe)
    np.testing.assert_allclose(got, exact, rtol=1e-3)  # measured 6.5e-5
    # and the exact offset is not simply delta (the normal is tilted, the surface sloped)
    assert np.abs(np.array(exact) / delta - 1.0).max() > 1e-3


def _noisy_ring(seed, n=2000, sigma=1e-4):
    rng = np.random.default_rng(seed)
    x, y = _annulus(rng, n)
    z = _quad_z(x, y) + sigma * rng.normal(size=n)
    return np.column_stack([x, y, z]), rng


def _standard_errors(pts, plane, sigma):
    """Least-squares standard errors of the six coefficients, sigma^2 (X'X)^-1, in the
    plane's (u, v) units (the design written out again: 1, u, v, u^2, u v, v^2)."""
    u, v = ((pts - plane.origin) @ plane.axes.T).T
    design = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
    return sigma * np.sqrt(np.diag(np.linalg.inv(design.T @ design)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_quadric_residual_is_the_noise(seed):
    """Gaussian noise sigma = 0.1 mm on 2 000 points: the robust residual (1.4826 MAD of the
    inliers, trimmed at 2.5 sigma) estimates 0.986 sigma (the MAD of a normal truncated at
    +-2.5: Phi^-1(0.5 + 0.5 * 0.98758 / 2) = 0.6649 against 0.6745), with a sampling spread
    of ~3 % at n = 2000; within 15 % (measured 1.001, 0.996, 0.972 sigma). The coefficients,
    in a given horizontal frame, lie within 5 standard errors of the truth (measured <= 2.6)."""
    from curvskel.core.reference import Plane, fit_quadric

    sigma = 1e-4
    pts, _ = _noisy_ring(seed, sigma=sigma)
    frame = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, len(pts))
    quad = fit_quadric(pts, frame)
    assert quad.residual == pytest.approx(sigma, rel=0.15)
    want = _expected_coefficients(frame)
    assert np.all(np.abs(quad.quadric - want) <= 5 * _standard_errors(pts, frame, sigma))
    assert quad.n_inliers >= 0.97 * len(pts)  # 2.5 sigma keeps 98.8 % of a normal sample


@pytest.mark.parametrize("seed", [0, 1])
def test_quadric_trims_outliers(seed):
    """10 % of the points moved up by 50 sigma (a burr, a neighbouring dent's rim): they are
    left out, the residual stays ~sigma (within 15 %; measured 0.989 and 0.999 sigma, 1779 of
    the 1801 good points kept for seed 0) and the coefficients within 5 standard errors
    (measured <= 2.6), where one plain least-squares fit is pulled by them."""
    from curvskel.core.reference import Plane, fit_quadric

    sigma = 1e-4
    pts, rng = _noisy_ring(seed, sigma=sigma)
    bad = rng.random(len(pts)) < 0.10
    pts[bad, 2] += 50 * sigma
    frame = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, len(pts))
    quad = fit_quadric(pts, frame)
    assert quad.residual == pytest.approx(sigma, rel=0.15)
    assert quad.n_inliers <= (~bad).sum()  # the outliers are not counted in ...
    assert quad.n_inliers >= 0.97 * (~bad).sum()  # ... and nearly all the others
    # measured from the fitted surface the outliers stand ~50 sigma out (beyond any 2.5 sigma cut)
    assert quad.height(pts[bad]).min() > 40 * sigma
    assert np.median(np.abs(quad.height(pts[~bad]))) < sigma
    want = _expected_coefficients(frame)
    assert np.all(np.abs(quad.quadric - want) <= 5 * _standard_errors(pts[~bad], frame, sigma))
    # the untrimmed fit: its constant term is raised by ~10 % of 50 sigma = 5 sigma
    u, v = pts[:, 0], pts[:, 1]
    design = np.column_stack([np.ones_like(u), u, v, u * u, u * v, v * v])
    plain = np.linalg.lstsq(design, pts[:, 2], rcond=None)[0]
    assert abs(plain[0] - want[0]) > 20 * _standard_errors(pts, frame, sigma)[0]


def test_quadric_errors():
    from curvskel.core.reference import Plane, fit_quadric

    frame = Plane(np.zeros(3), np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, 0)
    rng = np.random.default_rng(5)
    x, y = _annulus(rng, 40)
    ring = np.column_stack([x, y, _quad_z(x, y)])
    with pytest.raises(ValueError, match=r"a quadric needs at least 12 points; got 11"):
        fit_quadric(ring[:11], frame)
    fit_quadric(ring[:12], frame)  # 12 points in general position are enough
    # on a line in the plane (a scan line): u^2, u v, v^2 and 1, u, v are dependent
    t = np.linspace(-0.1, 0.1, 30)
    line = np.column_stack([t, 0.5 * t, 0.2 * t * t])
    with pytest.raises(ValueError, match=r"do not determine a quadric \(too few or on a line\)"):
        fit_quadric(line, frame)
    # on one circle of the plane (a thin ring at one radius): u^2 + v^2 = r^2 ties 1, u^2, v^2
    a = np.linspace(0.0, 2 * np.pi, 50, endpoint=False)
    circle = np.column_stack([0.07 * np.cos(a), 0.07 * np.sin(a), 1e-3 * np.sin(3 * a)])
    with pytest.raises(ValueError, match=r"do not determine a quadric"):
        fit_quadric(circle, frame)
    # all on the plane's normal through its origin: no in-plane spread at all
    column = np.column_stack([np.zeros(20), np.zeros(20), np.linspace(0, 1, 20)])
    with pytest.raises(ValueError, match=r"do not spread over the plane"):
        fit_quadric(column, frame)
    with pytest.raises(ValueError, match=r"`points` must have shape \(N, 3\)"):
        fit_quadric(ring[:, :2], frame)


@pytest.mark.parametrize("degree", [3, 4])
def test_polynomial_reference_recovers_an_exact_wavy_surface(degree):
    """A height field that is exactly a cubic (quartic) in (u, v), sampled on an annulus in a
    frame with origin (0.3, -0.2, 0.1): the fit recovers its monomial coefficients in the
    documented order (1, u, v, u^2, uv, v^2, u^3, u^2 v, ...), measured against numpy's
    least squares on the explicit monomials, and heights from it are zero to round-off.
    A quadric leaves a residual on the same points; a degree above 4 is refused."""
    from curvskel.core.reference import Plane, fit_quadric

    rng = np.random.default_rng(40 + degree)
    u, v = _annulus(rng, 800)
    terms = [(d - j, j) for d in range(degree + 1) for j in range(d + 1)]
    coef = rng.normal(0.0, 1.0, len(terms)) * np.array(
        [0.1 ** (d - 1) for d in (a + b for a, b in terms)]
    )
    height = sum(c * u**a * v**b for c, (a, b) in zip(coef, terms, strict=True))
    origin = np.array([0.3, -0.2, 0.1])
    pts = np.column_stack([u + origin[0], v + origin[1], height + origin[2]])
    frame = Plane(origin, np.array([0.0, 0.0, 1.0]), np.eye(3)[:2], 0.0, len(pts))
    fit = fit_quadric(pts, frame, degree=degree)
    design = np.column_stack([u**a * v**b for a, b in terms])
    want, *_ = np.linalg.lstsq(design, height, rcond=None)
    assert fit.quadric.shape == (len(terms),)
    np.testing.assert_allclose(fit.quadric, want, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fit.quadric, coef, rtol=0, atol=1e-9)
    np.testing.assert_allclose(fit.height(pts), 0.0, atol=1e-12)
    assert fit.residual < 1e-12
    assert fit_quadric(pts, frame).residual > 1e3 * max(fit.residual, 1e-15)
    with pytest.raises(ValueError, match=r"`degree` must be 2, 3 or 4; got 5"):
        fit_quadric(pts, frame, degree=5)
    few = pts[: len(terms) - 1] if len(terms) - 1 >= 12 else pts[:11]
    with pytest.raises(ValueError, match=r"needs at least"):
        fit_quadric(few, frame, degree=degree)


@pytest.mark.parametrize("degree", [2, 3, 4])
def test_least_squares_matches_numpy_svd_lstsq_and_its_rank(degree):
    """The quadric fit's least squares: the normal equations on a well-conditioned design agree
    with numpy's SVD ``lstsq`` to round-off; an ill-conditioned or rank-deficient one goes to it
    (the same coefficients, or None where it finds the rank short)."""
    from curvskel.core.reference import _GRAM_CONDITION, _least_squares, _quadric_design

    rng = np.random.default_rng(degree)
    x, y = _annulus(rng, 400)
    uv = np.column_stack([x, y]) / np.abs(np.column_stack([x, y])).max()
    design = _quadric_design(uv, degree)
    h = 1e-3 * rng.normal(size=len(uv)) + design @ rng.normal(size=design.shape[1])
    want = np.linalg.lstsq(design, h, rcond=None)[0]
    assert np.linalg.cond(design) ** 2 < _GRAM_CONDITION  # a ring's design: the fast path
    np.testing.assert_allclose(
        _least_squares(design, h), want, rtol=1e-10, atol=1e-12 * np.abs(want).max()
    )
    # nearly dependent columns (points crowded near one circle): numpy's lstsq itself
    angle = rng.uniform(0, 2 * np.pi, 300)
    thin = np.column_stack([np.cos(angle), np.sin(angle)]) * (1 + 1e-6 * rng.normal(size=(300, 1)))
    d_thin = _quadric_design(thin, degree)
    h_thin = rng.normal(size=300)
    assert np.linalg.cond(d_thin) ** 2 > _GRAM_CONDITION
    np.testing.assert_array_equal(
        _least_squares(d_thin, h_thin), np.linalg.lstsq(d_thin, h_thin, rcond=None)[0]
    )
    # exactly dependent columns (on a line): None, as lstsq's rank says
    t = np.linspace(-1, 1, 50)
    assert (
        _least_squares(_quadric_design(np.column_stack([t, 0.5 * t]), degree), rng.normal(size=50))
        is None
    )
