"""The scene simulator: contact mechanics against closed forms, truth invariants, sensors, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import integrate, optimize, special
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from curvskel.errors import CloudFormatError, OutputError
from curvskel.io import read_cloud, read_pcd
from curvskel.simulate import (
    Camera,
    Cube,
    Fingertip,
    FlatPunch,
    Sheet,
    Sphere,
    Trajectory,
    falloff,
    flat_punch_displacement,
    flat_punch_load,
    hand_grasp,
    hertz_contact_radius,
    hertz_displacement,
    hertz_load,
    hertz_pressure,
    influence_coefficients,
    read_truth,
    simulate_sequence,
    solve_contact,
    write_sequence,
)

R, DELTA = 0.02, 0.0005  # the Hertz reference case: a = 3.16 mm


def _grid(n, length):
    x = (np.arange(n) - (n - 1) / 2) * (length / n)
    gx, gy = np.meshgrid(x, x)
    return gx, gy, length / n


def _short(**kw):
    """2 frames approach, 4 press, 3 hold, 3 release: onset 2, peak 5, release 9."""
    args = dict(n_frames=12, approach=2, press=4, hold=3, release=3, max_depth=0.004)
    args.update(kw)
    return Trajectory(**args)


SMALL = Sheet(size=(0.12, 0.12))


# -- closed forms ------------------------------------------------------------------------------


def test_hertz_contact_radius_and_centre():
    a = hertz_contact_radius(R, DELTA)
    assert a == pytest.approx(np.sqrt(R * DELTA), rel=1e-15)
    assert float(hertz_displacement(0.0, R, DELTA)) == pytest.approx(DELTA, rel=1e-15)
    # inside the contact the sheet follows the paraboloid delta - r^2 / 2R
    r = np.linspace(0, a, 7)
    np.testing.assert_allclose(hertz_displacement(r, R, DELTA), DELTA - r**2 / (2 * R), rtol=1e-14)


def test_hertz_continuous_and_c1_at_contact_edge():
    a = hertz_contact_radius(R, DELTA)
    eps = a * 1e-6
    inside, edge, outside = hertz_displacement([a - eps, a, a + eps], R, DELTA)
    assert edge == pytest.approx(DELTA / 2, rel=1e-12)  # delta - a^2 / 2R = delta / 2
    assert outside == pytest.approx(inside, rel=1e-5)
    # slope -a/R on both sides (the outside slope tends to it like sqrt(r - a))
    h = a * 1e-7
    left = (hertz_displacement(a, R, DELTA) - hertz_displacement(a - h, R, DELTA)) / h
    right = (hertz_displacement(a + h, R, DELTA) - hertz_displacement(a, R, DELTA)) / h
    assert left == pytest.approx(-a / R, rel=1e-5)
    assert right == pytest.approx(-a / R, rel=2e-3)


def test_hertz_far_field_is_point_load():
    # far away u -> P / (pi E* r) with P = 4/3 E* sqrt(R) delta^1.5, i.e. 4 delta a / (3 pi r)
    a = hertz_contact_radius(R, DELTA)
    r = np.array([100.0, 1000.0]) * a
    u = hertz_displacement(r, R, DELTA)
    point = hertz_load(R, DELTA, modulus=1.0) / (np.pi * r)
    # the next term is O(a^2 / r^2) relative
    assert abs(u[0] / point[0] - 1) < 1e-4 and abs(u[1] / point[1] - 1) < 1e-6
    assert point[0] == pytest.approx(4 * DELTA * a / (3 * np.pi * r[0]))


@pytest.mark.parametrize("ratio", [0.3, 0.8, 1.5, 3.0, 10.0])
def test_hertz_displacement_matches_ring_load_quadrature(ratio):
    # oracle: the surface displacement of an axisymmetric pressure is
    # u(r) = 4/(pi E*) int_0^a p(s) s/(r+s) K(k) ds, k = 2 sqrt(rs)/(r+s)
    # (check: uniform p gives 2pa/E* at r = 0); integrate the Hertz pressure
    a = hertz_contact_radius(R, DELTA)
    r = ratio * a

    def integrand(s):
        k2 = 4 * r * s / (r + s) ** 2
        return hertz_pressure(s, R, DELTA, modulus=1.0) * s / (r + s) * special.ellipk(k2)

    points = [r] if r < a else None
    value, _ = integrate.quad(integrand, 0, a, points=points, limit=200)
    assert float(hertz_displacement(r, R, DELTA)) == pytest.approx(4 / np.pi * value, rel=1e-6)


def test_hertz_pressure_integrates_to_the_load():
    a = hertz_contact_radius(R, DELTA)
    load, _ = integrate.quad(lambda r: hertz_pressure(r, R, DELTA) * 2 * np.pi * r, 0, a)
    assert load == pytest.approx(hertz_load(R, DELTA), rel=1e-8)


def test_flat_punch_closed_form():
    a, d = 0.01, 0.003
    r = np.array([0.0, 0.5 * a, a, 2 * a, 1000 * a])
    u = flat_punch_displacement(r, a, d)
    np.testing.assert_allclose(u[:3], d)
    assert u[3] == pytest.approx(2 * d / np.pi * np.arcsin(0.5))  # = d / 3
    # far field: the point load of P = 2 a E* delta
    assert u[4] == pytest.approx(flat_punch_load(a, d, modulus=1.0) / (np.pi * r[4]), rel=1e-6)


def test_closed_forms_at_zero_depth():
    assert not hertz_displacement([0.0, 0.01], R, 0.0).any()
    assert not flat_punch_displacement([0.0, 0.01], R, 0.0).any()
    assert hertz_load(R, 0.0) == 0.0


# -- influence coefficients ----------------------------------------------------------------------


def test_influence_self_and_far_field():
    h = 0.001
    # the centre of a uniformly loaded square: 4 h ln(1 + sqrt 2) / pi
    assert float(influence_coefficients(0.0, 0.0, h)) == pytest.approx(
        4 * h * np.log1p(np.sqrt(2)) / np.pi
    )
    far = float(influence_coefficients(200 * h, 0.0, h))
    assert far == pytest.approx(h**2 / (np.pi * 200 * h), rel=1e-5)
    # symmetric in x, y and their signs
    k = influence_coefficients(np.array([3, -3, 2, -2]) * h, np.array([2, 2, 3, -3]) * h, h)
    np.testing.assert_allclose(k, k[0], rtol=1e-12)


def test_influence_matches_quadrature():
    h, x, y = 0.002, 0.003, -0.001
    value, _ = integrate.dblquad(
        lambda v, u: 1 / np.hypot(u, v), x - h / 2, x + h / 2, y - h / 2, y + h / 2, epsabs=1e-14
    )
    assert float(influence_coefficients(x, y, h)) == pytest.approx(value / np.pi, rel=1e-8)


def test_bem_displacement_is_the_discrete_convolution():
    # oracle: the direct double sum u_i = sum_j K(x_i - x_j) p_j on a small grid
    gx, gy, h = _grid(9, 0.009)
    prof = (gx**2 + gy**2) / (2 * 0.004)
    sol = solve_contact(prof, 0.0004, spacing=h, modulus=1.0)
    xs, ys, p = gx.ravel(), gy.ravel(), sol.pressure.ravel()
    direct = influence_coefficients(xs[:, None] - xs[None, :], ys[:, None] - ys[None, :], h) @ p
    np.testing.assert_allclose(sol.displacement.ravel(), direct, rtol=1e-9, atol=1e-15)


# -- boundary elements against the closed forms ----------------------------------------------------


@pytest.fixture(scope="module")
def hertz_bem():
    a = hertz_contact_radius(R, DELTA)
    gx, gy, h = _grid(128, 6 * a)
    r = np.hypot(gx, gy)
    return solve_contact(r**2 / (2 * R), DELTA, spacing=h, modulus=1.0), r, h, a


def test_bem_hertz_contact_radius(hertz_bem):
    sol, r, h, a = hertz_bem
    assert sol.converged
    a_bem = np.sqrt(sol.contact.sum() * h**2 / np.pi)  # radius of the disc of the contact area
    assert abs(a_bem - a) < min(h, 0.03 * a)
    assert r[sol.contact].max() <= a + h


def test_bem_hertz_displacement_and_load(hertz_bem):
    sol, r, h, a = hertz_bem
    err = np.abs(sol.displacement - hertz_displacement(r, R, DELTA)).max()
    assert err < 0.01 * DELTA  # measured 0.07 %
    assert sol.load == pytest.approx(hertz_load(R, DELTA, modulus=1.0), rel=0.02)  # measured 0.01 %


def test_bem_complementarity(hertz_bem):
    sol, *_ = hertz_bem
    assert sol.pressure.min() >= 0
    assert np.array_equal(sol.contact, sol.pressure > 0)
    assert sol.gap[~sol.contact].min() >= -1e-6 * DELTA
    assert np.abs(sol.gap[sol.contact]).max() <= 1e-6 * DELTA


def test_bem_pressure_scales_with_modulus(hertz_bem):
    sol, r, h, a = hertz_bem
    other = solve_contact(r**2 / (2 * R), DELTA, spacing=h, modulus=2.5e6)
    np.testing.assert_allclose(other.displacement, sol.displacement, rtol=1e-6, atol=1e-12)
    assert other.load == pytest.approx(2.5e6 * sol.load, rel=1e-6)


def test_bem_flat_punch():
    a, d = 0.005, 0.001
    gx, gy, h = _grid(128, 6 * a)
    r = np.hypot(gx, gy)
    sol = solve_contact(np.where(r <= a, 0.0, np.inf), d, spacing=h, modulus=1.0)
    np.testing.assert_allclose(sol.displacement[r <= a], d, rtol=1e-6)
    outside = r > a + 2 * h  # the staircase rim is off by up to a cell
    err = np.abs(sol.displacement - flat_punch_displacement(r, a, d))[outside].max()
    assert err < 0.03 * d  # measured 1.7 %
    assert sol.load == pytest.approx(flat_punch_load(a, d, modulus=1.0), rel=0.02)  # measured 0.3 %
    assert sol.gap.min() >= -1e-6 * d


def test_bem_on_a_sphere_indenter_agrees_with_hertz():
    # the exact spherical cap, not the paraboloid: Hertz holds while a << R
    radius, depth = 0.02, 0.0002
    a = hertz_contact_radius(radius, depth)
    gx, gy, h = _grid(96, 6 * a)
    prof = Sphere(radius).profile(np.stack([gx, gy], axis=-1))
    sol = solve_contact(prof, depth, spacing=h, modulus=1.0)
    r = np.hypot(gx, gy)
    assert np.abs(sol.displacement - hertz_displacement(r, radius, depth)).max() < 0.01 * depth
    assert sol.load == pytest.approx(hertz_load(radius, depth, modulus=1.0), rel=0.02)


def test_bem_without_contact_is_zero():
    gx, gy, h = _grid(16, 0.016)
    sol = solve_contact(np.hypot(gx, gy) + 0.001, 0.0005, spacing=h)
    assert not sol.displacement.any() and sol.load == 0 and not sol.contact.any()


# -- indenter geometry ------------------------------------------------------------------------------


@given(st.integers(0, 2**31 - 1), st.floats(-0.02, 0.02), st.floats(-0.02, 0.02))
def test_cube_profile_lies_on_the_cube(seed, x, y):
    rot = Rotation.random(random_state=seed).as_matrix()
    cube = Cube(0.02, center=(0.001, -0.002), orientation=rot)
    f = float(cube.profile([x, y]))
    # the cube's centre sits at -zmin above its lowest point
    zmin = (
        np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
        * 0.01
        @ cube.rotation.T
    )[:, 2].min()

    def box_norm(z):  # max |coordinate| in the cube's frame: 0.01 on its surface
        p = np.array([x - 0.001, y + 0.002, z + zmin])
        return np.abs(cube.rotation.T @ p).max()

    if np.isfinite(f):
        assert box_norm(f) == pytest.approx(0.01, abs=1e-12)
        assert box_norm(f - 1e-7) > 0.01  # just below is outside: f is the lowest point
    else:
        zs = np.linspace(0, 0.04, 401)
        assert min(box_norm(z) for z in zs) > 0.01 - 1e-4


@given(
    st.floats(0.0, np.pi / 2),
    st.floats(-np.pi, np.pi),
    st.floats(-0.05, 0.05),
    st.floats(-0.05, 0.05),
)
def test_fingertip_profile_lies_on_the_capsule(angle, yaw, x, y):
    finger = Fingertip(0.008, 0.04, angle, center=(0.0, 0.0), yaw=yaw)
    f = float(finger.profile([x, y]))
    a, b = np.array([0.0, 0.0, 0.008]), np.array([0.0, 0.0, 0.008]) + 0.04 * finger.axis

    def dist(z):  # distance from (x, y, z) to the axis segment: 8 mm on the surface
        p = np.array([x, y, z])
        t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        return np.linalg.norm(p - (a + t * (b - a)))

    if np.isfinite(f):
        assert dist(f) == pytest.approx(0.008, abs=1e-10)
        assert dist(f - 1e-7) > 0.008 - 1e-12
    else:
        assert min(dist(z) for z in np.linspace(0, 0.06, 601)) > 0.008 - 1e-4


def test_cube_presets():
    pts = np.array([[0.0, 0.0], [0.004, 0.003], [0.0, 0.004], [0.011, 0.0]])
    face = Cube(0.02, orientation="face").profile(pts)
    np.testing.assert_allclose(face[:3], 0.0)
    assert np.isinf(face[3])  # outside the square
    edge = Cube(0.02, orientation="edge").profile(pts)
    np.testing.assert_allclose(edge[:3], np.abs(pts[:3, 1]), atol=1e-15)  # 45-degree faces
    corner = Cube(0.02, orientation="corner")
    assert float(corner.profile([0.0, 0.0])) == pytest.approx(0.0, abs=1e-15)
    # the three edges at the lowest vertex rise at atan(1/sqrt 2) (height sqrt(1/3), run sqrt(2/3))
    v = corner._vertices()
    low = v[np.argmin(v[:, 2])]
    neighbour = v[np.argsort(np.linalg.norm(v - low, axis=1))[1]]
    rise = neighbour[2] - low[2]
    assert rise == pytest.approx(0.02 / np.sqrt(3))
    assert float(corner.profile(neighbour[:2])) == pytest.approx(rise)


def test_falloff_curves():
    d = np.array([0.0, 0.25, 0.5, 1.0, 1.5])
    t = 1 - np.minimum(d, 1)
    np.testing.assert_allclose(falloff(d, 1.0), 3 * t**2 - 2 * t**3)  # Blender "smooth"
    np.testing.assert_allclose(falloff(d, 1.0, kind="sphere"), np.sqrt(2 * t - t**2))
    np.testing.assert_allclose(falloff(d, 1.0, kind="biweight"), (1 - np.minimum(d, 1) ** 2) ** 2)
    for kind in ("smooth", "sphere", "root", "sharp", "linear", "inverse_square", "biweight"):
        w = falloff(d, 1.0, kind=kind)
        assert w[0] == 1.0 and w[3] == 0.0 and w[4] == 0.0
    # smooth is C1: flat at the centre and at the rim
    eps = 1e-6
    assert falloff(eps, 1.0) == pytest.approx(1.0, abs=1e-10)
    assert falloff(1 - eps, 1.0) == pytest.approx(0.0, abs=1e-10)


def test_hand_grasp():
    hand = hand_grasp(4, center=(0.01, 0.0), spacing=0.02, arc=0.01, lifts=[0, 0.001, 0, 0.002])
    assert len(hand) == 4 and all(isinstance(f, Fingertip) for f in hand)
    ys = sorted(f.center[1] for f in hand)
    np.testing.assert_allclose(np.diff(ys), 0.02)
    xs = [f.center[0] for f in hand]
    assert xs[0] == pytest.approx(0.02) and xs[1] < xs[0]  # outer tips sit back on the arc
    assert [f.lift for f in hand] == [0, 0.001, 0, 0.002]


# -- trajectory ----------------------------------------------------------------------------------


@pytest.mark.parametrize("phases", [(10, 20, 15, 15), (0, 5, 0, 5), (3, 1, 2, 0), (5, 10, 10, 10)])
def test_trajectory_frames_match_the_depth_command(phases):
    a, p, h, r = phases
    traj = Trajectory(n_frames=60, approach=a, press=p, hold=h, release=r, max_depth=0.006)
    d = traj.depths()
    assert traj.onset_frame == int(np.argmax(d > 0))
    assert (d[: traj.onset_frame] <= 0).all()
    assert traj.peak_frame == int(np.argmax(d == 0.006))
    assert np.all(d <= 0.006)
    if r:
        assert d[traj.release_frame] < 0.006 <= d[traj.release_frame - 1]
        assert d[traj.release_frame + r - 1] == 0.0
    else:
        assert traj.release_frame is None
    assert np.all(np.diff(d[: traj.peak_frame + 1]) > 0)  # approach and press go down steadily


def test_trajectory_slides_during_hold():
    traj = Trajectory(slide=(0.03, -0.01))
    off = traj.offsets()
    assert not off[: traj.peak_frame + 1].any()
    np.testing.assert_allclose(off[traj.release_frame - 1], (0.03, -0.01))
    np.testing.assert_allclose(off[-1], (0.03, -0.01))


# -- sequences: ground truth --------------------------------------------------------------------


@pytest.fixture(scope="module")
def sphere_seq():
    return simulate_sequence(
        Sphere(0.02, center=(0.005, -0.004)), _short(), sheet=SMALL, spacing=0.002, noise=0.0, rng=3
    )


def test_approach_frame_is_flat_without_footprint(sphere_seq):
    f0 = sphere_seq.frames[0]
    assert not f0.displacement.any() and (f0.labels == -1).all() and not f0.contact.any()
    assert not f0.cloud.points[:, 2].any()
    assert f0.truth["deformations"] == []


def test_truth_frames_follow_the_trajectory(sphere_seq):
    truth = sphere_seq.truth
    traj = _short()
    assert (truth["onset_frame"], truth["peak_frame"], truth["release_frame"]) == (2, 5, 9)
    for k, entry in enumerate(truth["frames"]):
        assert entry["index"] == k
        assert entry["depth_command"] == traj.depths()[k]
        touching = traj.depths()[k] > 0
        assert bool(entry["deformations"]) == touching
        assert bool((sphere_seq.frames[k].labels >= 0).any()) == touching
        if touching:
            assert entry["deformations"][0]["depth"] == -traj.depths()[k]


def test_labels_are_the_stated_threshold(sphere_seq):
    frac = sphere_seq.truth["parameters"]["footprint_fraction"]
    for frame in sphere_seq.frames:
        depth = -frame.truth["deformations"][0]["depth"] if frame.truth["deformations"] else 0.0
        expected = (depth > 0) & (np.abs(frame.displacement) >= frac * depth)
        assert np.array_equal(frame.labels >= 0, expected)


def test_displacement_and_contact_are_hertz(sphere_seq):
    frame = sphere_seq.frames[5]
    xy = frame.cloud.points[:, :2] - (0.005, -0.004)
    r = np.linalg.norm(xy, axis=1)
    np.testing.assert_allclose(frame.displacement, -hertz_displacement(r, 0.02, 0.004), atol=1e-15)
    assert np.array_equal(frame.contact, r <= hertz_contact_radius(0.02, 0.004))
    assert frame.truth["deformations"][0]["force"] == pytest.approx(hertz_load(0.02, 0.004))


def test_truth_area_and_volume_are_the_hertz_integrals(sphere_seq):
    d = sphere_seq.truth["frames"][5]["deformations"][0]
    a = hertz_contact_radius(0.02, 0.004)
    # footprint: u(r_f) = 0.1 delta; area pi r_f^2, volume -int_0^r_f u 2 pi r dr
    r_f = optimize.brentq(lambda r: hertz_displacement(r, 0.02, 0.004) - 0.0004, a, 100 * a)
    volume, _ = integrate.quad(
        lambda r: hertz_displacement(r, 0.02, 0.004) * 2 * np.pi * r, 0, r_f, points=[a]
    )
    assert d["area"] == pytest.approx(np.pi * r_f**2, rel=0.01)
    assert d["volume"] == pytest.approx(-volume, rel=0.01)
    assert d["contact_area"] == pytest.approx(np.pi * a**2, rel=0.03)
    assert d["max_displacement"] == pytest.approx(-0.004, rel=1e-3)
    np.testing.assert_allclose(d["center"], [0.005, -0.004, 0.0])
    # the centroid of the contact cells: within a fraction of a cell (0.47 mm)
    np.testing.assert_allclose(d["contact_center"][:2], [0.005, -0.004], atol=5e-5)


def test_labels_respect_the_noise_floor():
    seq = simulate_sequence(
        Sphere(0.02), _short(), sheet=SMALL, spacing=0.003, noise=0.0004, noise_sigmas=3.0, rng=1
    )
    for frame in seq.frames:
        np.testing.assert_allclose(frame.noise_sigma, 0.0004)
        depth = -frame.truth["deformations"][0]["depth"] if frame.truth["deformations"] else 0.0
        threshold = max(0.1 * depth, 3.0 * 0.0004)
        assert np.array_equal(
            frame.labels >= 0, (depth > 0) & (np.abs(frame.displacement) >= threshold)
        )
    # the first press frame (0.8 mm) is below 3 sigma = 1.2 mm: no footprint at all
    assert seq.truth["frames"][2]["deformations"][0]["area"] == 0.0
    assert (seq.frames[2].labels == -1).all()


def _labels_oracle(contributions, depths, sigma, frac, n_sigmas):
    # the footprint is where the total (visible) displacement passes the threshold of the
    # touching indenter that displaces the point most; that indenter owns the point
    c = np.abs(contributions)
    owner = np.argmax(np.where(depths[None, :] > 0, c, -1.0), axis=1)
    total = np.abs(contributions.sum(axis=1))
    threshold = np.maximum(frac * depths[owner], n_sigmas * sigma)
    passing = (depths.max() > 0) & (total >= threshold)
    return np.where(passing, owner, -1)


@pytest.fixture(scope="module")
def two_fingers():
    fingers = hand_grasp(
        2, spacing=0.022, radius=0.007, length=0.03, angle=0.5, arc=0.0, lifts=[0.0, 0.001]
    )
    return simulate_sequence(fingers, _short(), sheet=SMALL, spacing=0.002, noise=0.0002, rng=5)


def test_several_indenters_labels_and_superposition(two_fingers):
    seq = two_fingers
    assert seq.truth["parameters"]["method"] == "bem"
    for frame in seq.frames:
        # elastic: the sheet's displacement is the sum of the indenters' own displacements
        np.testing.assert_allclose(frame.displacement, frame.contributions.sum(axis=1), atol=1e-15)
        depths = np.zeros(2)
        for d in frame.truth["deformations"]:
            depths[d["id"]] = -d["depth"]
        oracle = _labels_oracle(frame.contributions, depths, frame.noise_sigma, 0.1, 2.0)
        assert np.array_equal(frame.labels, oracle)
    peak = seq.frames[5]
    assert set(np.unique(peak.labels)) == {-1, 0, 1}
    # the second finger is lifted 1 mm: 1 mm shallower, and it touches one frame later
    depths = {d["id"]: d["depth"] for d in seq.truth["frames"][5]["deformations"]}
    assert depths[1] == pytest.approx(depths[0] + 0.001)
    assert [d["id"] for d in seq.truth["frames"][2]["deformations"]] == [0]


def test_several_indenters_sheet_touches_the_fingers(two_fingers):
    # on the contact the sheet follows the finger: displacement = depth - profile
    seq = two_fingers
    frame = seq.frames[5]
    xy = frame.cloud.points[:, :2]
    fingers = hand_grasp(
        2, spacing=0.022, radius=0.007, length=0.03, angle=0.5, arc=0.0, lifts=[0.0, 0.001]
    )
    for i, finger in enumerate(fingers):
        depth = 0.004 - finger.lift
        near = frame.contact & (
            np.abs(frame.contributions[:, i]) > np.abs(frame.contributions[:, 1 - i])
        )
        assert near.sum() >= 10
        follow = depth - finger.profile(xy[near])
        np.testing.assert_allclose(-frame.displacement[near], follow, atol=0.02 * depth)


def test_profile_mode_is_the_sculpting_falloff():
    seq = simulate_sequence(
        Sphere(0.02, center=(0.01, 0.0)),
        _short(),
        sheet=SMALL,
        spacing=0.002,
        noise=0.0,
        mechanics="profile",
        falloff="smooth",
        falloff_radius=0.03,
    )
    frame = seq.frames[5]
    r = np.linalg.norm(frame.cloud.points[:, :2] - (0.01, 0.0), axis=1)
    np.testing.assert_allclose(frame.displacement, -0.004 * falloff(r, 0.03), atol=1e-15)
    assert not frame.displacement[r >= 0.03].any()  # compact support
    # contact: where the sphere is within 1 % of the depth from the sheet
    gap = Sphere(0.02).profile(np.column_stack([r, 0 * r])) - 0.004 - frame.displacement
    assert np.array_equal(frame.contact, gap <= 0.01 * 0.004)
    assert seq.truth["frames"][5]["deformations"][0]["force"] is None


def test_sliding_moves_the_field():
    slide = _short(slide=(0.02, 0.01))
    moved = simulate_sequence(Sphere(0.02), slide, sheet=SMALL, spacing=0.003, noise=0.0, rng=2)
    there = simulate_sequence(
        Sphere(0.02, center=(0.02, 0.01)), _short(), sheet=SMALL, spacing=0.003, noise=0.0, rng=2
    )
    last_hold = slide.release_frame - 1
    np.testing.assert_allclose(
        moved.frames[last_hold].displacement, there.frames[last_hold].displacement, atol=1e-15
    )
    d = moved.truth["frames"][last_hold]["deformations"][0]
    np.testing.assert_allclose(d["center"], [0.02, 0.01, 0.0])


def test_tilted_and_curved_sheets():
    normal = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    sheet = Sheet(size=(0.1, 0.08), normal=tuple(normal), offset=(0.1, 0.2, 0.3))
    seq = simulate_sequence(Sphere(0.02), _short(), sheet=sheet, spacing=0.003, noise=0.0)
    pts = seq.frames[0].cloud.points
    np.testing.assert_allclose((pts - (0.1, 0.2, 0.3)) @ normal, 0.0, atol=1e-15)
    # the dent goes along -normal by the true displacement
    frame = seq.frames[5]
    np.testing.assert_allclose(
        (frame.cloud.points - (0.1, 0.2, 0.3)) @ normal, frame.displacement, atol=1e-15
    )
    curved = Sheet(size=(0.1, 0.1), curvature=(2.0, -1.0))
    flat0 = simulate_sequence(Sphere(0.02), _short(), sheet=curved, spacing=0.003, noise=0.0)
    p = flat0.frames[0].cloud.points
    np.testing.assert_allclose(p[:, 2], 0.5 * (2.0 * p[:, 0] ** 2 - p[:, 1] ** 2), atol=1e-15)


def test_cube_edge_first_footprint_is_elongated():
    seq = simulate_sequence(
        Cube(0.03, orientation="edge"), _short(), sheet=SMALL, spacing=0.002, noise=0.0
    )
    frame = seq.frames[5]
    xy = frame.cloud.points[frame.contact, :2]
    # the contact of an edge along x is a strip: long in x, narrow in y
    assert np.ptp(xy[:, 0]) > 3 * np.ptp(xy[:, 1])
    assert np.ptp(xy[:, 0]) <= 0.03 + 0.004


def test_poisson_sampling_is_blue_noise(sphere_seq):
    pts = sphere_seq.frames[0].cloud.points[:, :2]
    assert len(pts) == pytest.approx(0.12**2 / 0.002**2, rel=0.05)  # one point per spacing^2
    tree = cKDTree(pts)
    nearest = tree.query(pts, k=2)[0][:, 1]
    radius = nearest.min()
    assert radius >= 0.75 * 0.002  # no two points closer than the Poisson radius
    probes = (np.random.default_rng(0).random((20000, 2)) - 0.5) * 0.11
    assert tree.query(probes)[0].max() < 1.5 * radius  # and no big holes
    # the same positions in every frame (a deforming mesh), new ones with resample=True
    assert np.array_equal(
        sphere_seq.frames[0].cloud.points[:, :2], sphere_seq.frames[7].cloud.points[:, :2]
    )


def test_uniform_sampling_and_resample():
    seq = simulate_sequence(
        Sphere(0.02),
        _short(n_frames=9, release=0),
        sheet=SMALL,
        sampling="uniform",
        spacing=0.003,
        resample=True,
        rng=1,
    )
    assert seq.frames[0].cloud.n_points == round(0.12**2 / 0.003**2)
    assert not np.array_equal(seq.frames[0].cloud.points[:, :2], seq.frames[1].cloud.points[:, :2])


def test_determinism():
    kw = dict(sheet=SMALL, spacing=0.003, noise=0.0005)
    a = simulate_sequence(Fingertip(0.008, 0.03), _short(), rng=11, **kw)
    b = simulate_sequence(Fingertip(0.008, 0.03), _short(), rng=11, **kw)
    c = simulate_sequence(Fingertip(0.008, 0.03), _short(), rng=12, **kw)
    for fa, fb in zip(a.frames, b.frames, strict=True):
        for name in ("displacement", "labels", "contact", "contributions", "noise_sigma"):
            assert getattr(fa, name).tobytes() == getattr(fb, name).tobytes()
        assert fa.cloud.points.tobytes() == fb.cloud.points.tobytes()
    assert a.truth == b.truth and a.truth["seed"] == 11
    assert not np.array_equal(a.frames[5].cloud.points, c.frames[5].cloud.points)


# -- camera ------------------------------------------------------------------------------------------


def _camera_seq(camera, n_frames=2, depth=0.004, **kw):
    """Frames 0 .. n_frames - 2 flat (approach), the last one pressed ``depth``."""
    traj = Trajectory(
        n_frames=n_frames, approach=n_frames - 1, press=1, hold=0, release=0, max_depth=depth
    )
    return simulate_sequence(
        kw.pop("indenters", Sphere(0.02)),
        traj,
        sheet=kw.pop("sheet", SMALL),
        sampling="camera",
        camera=camera,
        **kw,
    )


def test_camera_head_on_sees_the_sheet_at_its_distance():
    cam = Camera(width=81, height=61, fx=100.0, distance=0.6, depth_noise=0.0)
    flat, dent = _camera_seq(cam).frames
    assert flat.cloud.shape == (61, 81)
    np.testing.assert_allclose(flat.cloud.grid[30, 40], [0.0, 0.0, 0.6], atol=1e-12)
    np.testing.assert_allclose(flat.cloud.points[flat.cloud.valid, 2], 0.6, atol=1e-12)
    # the 4 mm dent under the centre pixel, away from the camera
    assert dent.cloud.grid[30, 40, 2] == pytest.approx(0.604, abs=1e-9)
    assert dent.displacement.reshape(61, 81)[30, 40] == pytest.approx(-0.004, rel=1e-6)
    assert dent.labels.reshape(61, 81)[30, 40] == 0 and dent.contact.reshape(61, 81)[30, 40]


def test_camera_invalid_off_the_sheet():
    cam = Camera(width=81, height=61, fx=100.0, distance=0.6, depth_noise=0.0)
    frame = _camera_seq(cam, sheet=Sheet(size=(0.13, 0.17))).frames[0]
    rays = cam.rays() * 0.6
    # head-on the image x axis is the sheet's y axis and the image y axis its x axis
    on_sheet = (np.abs(rays[:, 1]) <= 0.065) & (np.abs(rays[:, 0]) <= 0.085)
    assert np.array_equal(frame.cloud.valid, on_sheet)
    assert (
        np.isnan(frame.cloud.points[~on_sheet]).all()
        and np.isnan(frame.displacement[~on_sheet]).all()
    )
    assert (frame.labels[~on_sheet] == -1).all()


def test_camera_grazing_pixels_are_invalid():
    cam = Camera(
        width=121,
        height=91,
        fx=60.0,
        distance=0.3,
        tilt=np.deg2rad(65),
        max_incidence=np.deg2rad(72),
        depth_noise=0.0,
    )
    frame = _camera_seq(cam, sheet=Sheet(size=(0.6, 0.6))).frames[0]
    rot, position = cam.pose()
    d = cam.rays() @ rot  # sheet-frame rays
    s = -position[2] / d[:, 2]
    hit = position[:2] + s[:, None] * d[:, :2]
    on_sheet = (np.abs(hit) <= 0.3).all(axis=1) & (d[:, 2] < 0)
    incidence = np.arccos(-d[:, 2] / np.linalg.norm(d, axis=1))
    expected = on_sheet & (incidence <= np.deg2rad(72))
    assert np.array_equal(frame.cloud.valid, expected)
    assert (on_sheet & ~expected).sum() > 50  # the far part of the sheet is too oblique
    # valid points lie on the sheet plane, in the camera frame
    p = frame.cloud.points[frame.cloud.valid]
    np.testing.assert_allclose((p @ rot + position)[:, 2], 0.0, atol=1e-12)


def test_camera_points_lie_on_the_deformed_sheet():
    # an oblique view of a finger's elastic dent: every valid point, back in the sheet frame,
    # is on the sheet displaced by its true displacement
    cam = Camera(
        width=121, height=91, fx=110.0, distance=0.35, tilt=0.6, azimuth=0.4, depth_noise=0.0
    )
    frame = _camera_seq(cam, depth=0.006, indenters=Fingertip(0.008, 0.03, 0.4)).frames[1]
    rot, position = cam.pose()
    p = frame.cloud.points[frame.cloud.valid] @ rot + position
    np.testing.assert_allclose(p[:, 2], frame.displacement[frame.cloud.valid], atol=1e-9)
    assert frame.displacement[frame.cloud.valid].min() == pytest.approx(-0.006, rel=0.02)
    assert (frame.labels == 0).sum() > 100


@pytest.mark.parametrize("distance", [0.5, 1.0])
def test_camera_noise_grows_like_z_squared(distance):
    k = 1.5e-3
    cam = Camera(width=121, height=91, fx=120.0, distance=distance, depth_noise=k)
    frame = _camera_seq(cam, sheet=Sheet(size=(0.8, 0.8)), rng=4).frames[0]
    z = frame.cloud.points[frame.cloud.valid, 2]
    assert len(z) > 5000
    # head-on every true depth is `distance`: sigma = k z^2 (1.5 mm at 1 m)
    assert np.std(z - distance) == pytest.approx(k * distance**2, rel=0.05)
    np.testing.assert_allclose(frame.noise_sigma[frame.cloud.valid], k * distance**2)


def test_camera_quantization():
    cam = Camera(width=41, height=31, fx=60.0, distance=0.8, depth_noise=1e-3, quantization=2e-3)
    z = _camera_seq(cam, rng=1).frames[1].cloud.points[:, 2]
    z = z[np.isfinite(z)]
    # the inverse depth is a multiple of the step: depth steps of 2e-3 z^2 (1.3 mm at 0.8 m)
    levels = 1 / (z * 2e-3)
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-6)
    assert len(np.unique(np.round(levels))) > 1


def test_camera_sequence_is_deterministic_and_noisy():
    cam = Camera(width=41, height=31, fx=60.0, distance=0.5)
    a = _camera_seq(cam, rng=7)
    b = _camera_seq(cam, rng=7)
    c = _camera_seq(cam, rng=8)
    assert a.frames[1].cloud.points.tobytes() == b.frames[1].cloud.points.tobytes()
    valid = a.frames[1].cloud.valid
    assert not np.array_equal(a.frames[1].cloud.points[valid], c.frames[1].cloud.points[valid])


# -- files -------------------------------------------------------------------------------------------


def test_write_sequence_round_trip_ply(tmp_path, two_fingers):
    write_sequence(two_fingers, tmp_path)
    truth = read_truth(tmp_path)
    assert truth.truth == json.loads(json.dumps(two_fingers.truth)) == two_fingers.truth
    for k, frame in enumerate(two_fingers.frames):
        cloud = read_cloud(tmp_path / f"frame_{k:04d}.ply")
        assert np.array_equal(cloud.points, frame.cloud.points)
        arrays = truth.frames[k]
        assert np.array_equal(arrays["displacement"], frame.displacement)
        assert np.array_equal(arrays["labels"], frame.labels) and arrays["labels"].dtype == np.int32
        assert np.array_equal(arrays["contact"], frame.contact) and arrays["contact"].dtype == bool
        assert arrays["valid"].all()
        assert np.array_equal(arrays["contributions"], frame.contributions)


def test_write_sequence_round_trip_pcd(tmp_path):
    cam = Camera(width=41, height=31, fx=60.0, distance=0.5)
    seq = _camera_seq(cam, rng=3)
    write_sequence(seq, tmp_path)
    raw = (tmp_path / "frame_0001.pcd").read_bytes()
    assert (
        raw.startswith(b"# .PCD v0.7")
        and b"\nVERSION 0.7\n" in raw
        and b"\nWIDTH 41\nHEIGHT 31\n" in raw
    )
    cloud = read_pcd(tmp_path / "frame_0001.pcd")
    frame = seq.frames[1]
    assert cloud.shape == (31, 41)
    assert np.array_equal(cloud.valid, frame.cloud.valid)
    expected = frame.cloud.points.astype(np.float32).astype(np.float64)  # PCD stores float32
    assert np.array_equal(cloud.points, expected, equal_nan=True)
    truth = read_truth(tmp_path)
    assert np.array_equal(truth.frames[1]["valid"], frame.cloud.valid)
    assert np.array_equal(truth.frames[1]["displacement"], frame.displacement, equal_nan=True)
    assert truth.truth == seq.truth
    pypcd4 = pytest.importorskip("pypcd4")  # an independent reader
    other = pypcd4.PointCloud.from_path(tmp_path / "frame_0001.pcd").numpy(("x", "y", "z"))
    assert np.array_equal(other, expected, equal_nan=True)


def test_file_errors(tmp_path, sphere_seq):
    with pytest.raises(CloudFormatError, match="truth.json.*no such file"):
        read_truth(tmp_path)
    (tmp_path / "truth.json").write_text("{not json")
    with pytest.raises(CloudFormatError, match="is not a sequence truth file"):
        read_truth(tmp_path)
    (tmp_path / "truth.json").write_text(json.dumps({"frames": [{"index": 0}]}))
    with pytest.raises(CloudFormatError, match="frame_0000_truth.npz.*cannot read"):
        read_truth(tmp_path)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="cannot write the sequence to"):
        write_sequence(sphere_seq, blocker / "out")


# -- errors ------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        (dict(sampling="lidar"), ValueError, "`sampling` must be one of poisson, uniform, camera"),
        (dict(mechanics="plastic"), ValueError, "`mechanics` must be one of elastic, profile"),
        (dict(falloff="bumpy"), ValueError, "`falloff` must be one of"),
        (dict(camera=Camera()), ValueError, "`camera` is only used with sampling='camera'"),
        (dict(sampling="camera", noise=0.001), ValueError, "`noise` applies to point sampling"),
        (dict(footprint_fraction=1.5), ValueError, "`footprint_fraction` must be a number in"),
        (dict(spacing=-1.0), ValueError, "`spacing` must be a finite number > 0"),
        (dict(grid_spacing=1e-6), ValueError, "`grid_spacing` .* needs a grid of"),
        (dict(trajectory="fast"), TypeError, "`trajectory` must be a Trajectory"),
    ],
)
def test_simulate_sequence_errors(kwargs, error, match):
    kwargs.setdefault("trajectory", _short())
    with pytest.raises(error, match=match):
        simulate_sequence(Sphere(0.02), sheet=SMALL, **kwargs)


def test_indenter_and_trajectory_errors():
    with pytest.raises(TypeError, match=r"`indenters\[1\]` must be a Sphere"):
        simulate_sequence([Sphere(0.02), "finger"], _short())
    with pytest.raises(ValueError, match="`indenters` is empty"):
        simulate_sequence([], _short())
    with pytest.raises(ValueError, match="`radius` must be a finite number > 0"):
        Sphere(-0.01)
    with pytest.raises(ValueError, match="`orientation` must be one of face, edge, corner"):
        Cube(0.02, orientation="vertex")
    with pytest.raises(ValueError, match="`orientation` must be a .3, 3. rotation matrix"):
        Cube(0.02, orientation=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"`angle` must be an angle in \[0, 1.5708\]"):
        Fingertip(0.008, 0.04, angle=2.0)
    with pytest.raises(ValueError, match="`center` must be 2 numbers"):
        FlatPunch(0.01, center=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="= 61 must be at most `n_frames` = 60"):
        Trajectory(approach=11)
    with pytest.raises(ValueError, match="`slide` .* needs `hold` > 0"):
        Trajectory(hold=0, slide=(0.01, 0.0))
    with pytest.raises(ValueError, match="`lifts` must have one value per finger"):
        hand_grasp(3, lifts=[0.0])


def test_warnings():
    with pytest.warns(UserWarning, match="only accurate on gently curved sheets"):
        Sheet(size=(0.3, 0.3), curvature=(5.0, 0.0))
    with pytest.warns(UserWarning, match="ignored with sampling='camera'"):
        _camera_seq(
            Camera(width=21, height=15, fx=30.0), sheet=Sheet(size=(0.1, 0.1), offset=(0, 0, 1))
        )
    with pytest.warns(
        UserWarning, match=r"`indenters\[0\]` goes 0.008 m deep, more than its radius"
    ):
        simulate_sequence(Sphere(0.005), _short(max_depth=0.008), sheet=SMALL, spacing=0.004)


def test_solve_contact_errors():
    with pytest.raises(
        ValueError, match=r"`profile` must be a 2-D array \(ny, nx\); got shape \(4,\)"
    ):
        solve_contact(np.zeros(4), 0.001, spacing=0.001)
    with pytest.raises(ValueError, match="`profile` contains NaN"):
        solve_contact(np.full((3, 3), np.nan), 0.001, spacing=0.001)
    with pytest.raises(ValueError, match="`depth` must be a finite number >= 0"):
        solve_contact(np.zeros((3, 3)), -0.001, spacing=0.001)
    with pytest.raises(ValueError, match="`kind` must be one of"):
        falloff(0.1, 1.0, kind="steep")
    with pytest.raises(ValueError, match="`initial` must have the shape of `profile`"):
        solve_contact(np.zeros((3, 3)), 0.001, spacing=0.001, initial=np.zeros((2, 2)))
    with pytest.raises(ValueError, match="`tilt` must be an angle in"):
        Camera(tilt=1.6)
    with pytest.raises(ValueError, match="`min_range` .* must be < `max_range`"):
        Camera(min_range=2.0, max_range=1.0)
    with pytest.raises(ValueError, match="`normal` must be a non-zero vector"):
        Sheet(normal=(0, 0, 0))
    with pytest.raises(ValueError, match="`size` must be 2 numbers; got shape"):
        Sheet(size=(0.1, 0.2, 0.3))
