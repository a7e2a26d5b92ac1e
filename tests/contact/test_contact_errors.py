"""The contact's reported errors against the truth they claim to cover, and the tool in view
(curvskel.contact against the simulator's closed forms and truth.json)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import curvskel
from curvskel.contact import fit_profile, with_contact
from curvskel.contact._profile import jackknife_covariance
from curvskel.sequence import analyze_sequence
from curvskel.simulate import (
    Camera,
    Fingertip,
    Sheet,
    Trajectory,
    flat_punch_displacement,
    hertz_displacement,
    simulate_sequence,
)

E_STAR = 1.0e6


def test_jackknife_matches_the_scatter_of_repeated_fits():
    """With independent noise the delete-a-sector jackknife estimates the same spread of a as
    the fit's own covariance and as the scatter over repeated noisy dents (within its own
    sampling error: 7 degrees of freedom)."""
    radius, depth, sigma = 0.025, 0.005, 0.0004
    a_true = np.sqrt(radius * depth)
    fits, jacks, own = [], [], []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        uv = rng.uniform(-0.04, 0.04, size=(3000, 2))
        w = hertz_displacement(
            np.linalg.norm(uv, axis=1), radius, depth
        ) + sigma * rng.standard_normal(3000)
        f = fit_profile(
            uv, w, "sphere", center=(0.0, 0.0), indentation=0.004, half_depth_radius=0.01
        )
        fits.append(f.contact_radius)
        own.append(f.radius_error)
        jacks.append(np.sqrt(jackknife_covariance(uv, w, f)[2, 2]))
    scatter = np.std(fits, ddof=1)
    assert np.mean(fits) == pytest.approx(a_true, rel=0.01)
    assert np.median(own) == pytest.approx(scatter, rel=0.5)
    assert np.median(jacks) == pytest.approx(scatter, rel=0.5)


def test_a_square_punch_read_as_round_has_its_area_error_covered():
    """A 2 cm square flat punch (area 4 cm^2) has no closed form; read as a round punch its area
    comes out of the disc fit, and the reported error must cover the truth (within 2 sigma),
    which the fit's noise-only covariance alone does not."""
    g = np.linspace(-0.06, 0.06, 121)
    x, y = np.meshgrid(g, g)
    from curvskel.simulate import solve_contact

    h = g[1] - g[0]
    profile = np.where((np.abs(x) <= 0.01) & (np.abs(y) <= 0.01), 0.0, np.inf)
    sol = solve_contact(profile, 0.004, spacing=h)
    truth_area = np.count_nonzero(sol.pressure > 0) * h * h
    z = -sol.displacement + 1e-4 * np.random.default_rng(3).standard_normal(x.shape)
    res = with_contact(curvskel.analyze(np.dstack([x, y, z])), modulus=E_STAR)
    c = res.deformations[0].contact
    assert c.shape == "flat_punch"
    assert abs(c.contact_area - truth_area) <= 2 * c.contact_area_error
    noise_only = (
        2
        * np.pi
        * c.contact_radius
        * np.sqrt(c.fit.covariance[2, 2] - (c.misfit["flat_punch"] * c.contact_radius) ** 2)
    )
    assert c.contact_area_error >= noise_only


@pytest.fixture(scope="module")
def finger_in_view():
    traj = Trajectory(n_frames=3, approach=1, press=2, hold=0, release=0, max_depth=0.008)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = simulate_sequence(
            [Fingertip(0.008, 0.03, angle=0.0)],
            traj,
            sheet=Sheet(size=(0.2, 0.2)),
            modulus=E_STAR,
            rng=7,
            sampling="camera",
            camera=Camera(),
            show_indenter=True,
        )
        res = analyze_sequence([f.cloud for f in seq.frames], reference="first", keep_analyses=True)
    return seq, res


def test_the_tool_in_view_is_left_out_and_the_load_comes_from_the_fall_off(finger_in_view):
    from curvskel.contact._fit_window import pressed_surface

    seq, res = finger_in_view
    frame, analysis = seq.frames[-1], res.analyses[-1]
    truth = frame.truth["deformations"][0]
    tool = frame.labels == -2
    assert tool.any()
    d = max(analysis.deformations, key=lambda d: d.description.area)
    kept = pressed_surface(analysis, d)[tool]
    # the tool's pixels are left out, but for its rim where it meets the sheet (within the noise of it)
    assert kept.mean() < 0.1
    height = -d.region.sign * d.region.plane.height(frame.cloud.points[tool][kept])
    assert (height < 6 * d.region.noise).all()
    c = max(
        (x.contact for x in with_contact(analysis, modulus=E_STAR).deformations if x.contact),
        key=lambda c: c.compliance_load,
    )
    assert c.hidden and c.shape == "other"
    assert c.force == pytest.approx(truth["force"], rel=0.15)  # truth.json's force at 8 mm
    # A lower bound: the bottom is hidden
    assert c.indentation < -truth["depth"] and c.indentation_error is None
    assert c.contact_area_error >= c.contact_area


def test_a_dent_in_full_view_is_not_taken_as_hidden():
    g = np.linspace(-0.06, 0.06, 121)
    x, y = np.meshgrid(g, g)
    z = -flat_punch_displacement(np.hypot(x, y), 0.012, 0.003) + 2e-4 * np.random.default_rng(
        0
    ).standard_normal(x.shape)
    c = with_contact(curvskel.analyze(np.dstack([x, y, z])), modulus=E_STAR).deformations[0].contact
    assert not c.hidden and c.shape == "flat_punch"


def test_a_lying_cylinder_against_the_boundary_element_solver():
    """A cylinder (r 8 mm, 30 mm long, flat ends) pressed 4 mm on its side: no closed form. Its
    stadium's area and load are checked against the simulator's boundary-element solution."""
    from curvskel.simulate import solve_contact

    g = np.linspace(-0.05, 0.05, 101)
    x, y = np.meshgrid(g, g)
    h = g[1] - g[0]
    r = 0.008
    profile = np.where(
        (np.abs(x) <= 0.015) & (np.abs(y) < r), r - np.sqrt(np.clip(r * r - y * y, 0, None)), np.inf
    )
    sol = solve_contact(profile, 0.004, spacing=h, modulus=E_STAR)
    truth_area = np.count_nonzero(sol.pressure > 0) * h * h
    z = -sol.displacement + 2e-4 * np.random.default_rng(5).standard_normal(x.shape)
    c = with_contact(curvskel.analyze(np.dstack([x, y, z])), modulus=E_STAR).deformations[0].contact
    assert c.shape == "other" and not c.hidden
    assert c.contact_area == pytest.approx(truth_area, rel=0.15)
    assert c.force == pytest.approx(sol.load, rel=0.10)
    assert c.indentation == pytest.approx(0.004, rel=0.10)


def test_the_stadium_is_read_at_the_points():
    """A strip of Hertz-like pressure (b 3 mm, segment 15 mm at 30 degrees, off centre), its
    displacement computed at 1600 points scattered at random in 2 mm cells by Love's
    coefficients directly (cells of 0.1 mm, not the fit's FFT grid). Across the strip the
    displacement changes by a large part of the indentation within one cell; read at the
    points the fit recovers the stadium and its load."""
    from curvskel.contact._stadium import fit_stadium
    from curvskel.simulate import influence_coefficients

    b, length, angle, c0 = 0.003, 0.015, np.deg2rad(30.0), np.array([0.0013, -0.0007])
    hf = 0.0001
    g = np.arange(-0.012, 0.012 + 1e-12, hf)
    gx, gy = np.meshgrid(g, g)
    du, dv = gx - c0[0], gy - c0[1]
    along = np.clip(np.abs(np.cos(angle) * du + np.sin(angle) * dv) - length / 2, 0, None)
    across = -np.sin(angle) * du + np.cos(angle) * dv
    rho2 = (along**2 + across**2) / b**2
    p = np.where(rho2 < 1, 0.2 * np.sqrt(np.clip(1 - rho2, 0, None)), 0.0)
    on = p > 0
    rng = np.random.default_rng(11)
    uv = rng.uniform(-0.04, 0.04, size=(1600, 2))
    w = np.concatenate(
        [
            influence_coefficients(
                part[:, None, 0] - gx[on][None], part[:, None, 1] - gy[on][None], hf
            )
            @ p[on]
            for part in np.array_split(uv, 8)
        ]
    )
    s = fit_stadium(
        uv, w, center=np.zeros(2), window=0.04, indentation=float(w.max()), spacing=0.002
    )
    assert s.half_width == pytest.approx(b, rel=0.1)
    assert s.length == pytest.approx(length, rel=0.1)
    assert s.load == pytest.approx(p.sum() * hf * hf, rel=0.03)
    assert np.linalg.norm(s.center - c0) < 0.0005
    assert s.area == pytest.approx(2 * b * length + np.pi * b * b, rel=0.1)


def test_the_stadium_area_sigma_matches_the_scatter_of_noisy_fits():
    """A strip of wedge-like pressure (p = 0.4 arccosh(1/rho), b 3 mm, segment 16 mm:
    a cube edge pressed about 8 mm, 3 point spacings wide), its displacement computed at 900
    random points by Love's coefficients directly (0.1 mm cells), and 8 draws of 0.5 mm noise.
    The area's reported one sigma (the Cramer-Rao bound of the model with both pressure shapes
    free, the noise from the residual) is the spread of the areas the fits give: their rms error
    about the truth within a factor 1.6 of the median reported sigma."""
    from curvskel.contact._stadium import fit_stadium
    from curvskel.simulate import influence_coefficients

    b, length = 0.003, 0.016
    hf = 0.0001
    g = np.arange(-0.011, 0.011 + 1e-12, hf)
    gx, gy = np.meshgrid(g, g)
    rho = np.hypot(np.clip(np.abs(gx) - length / 2, 0, None), gy) / b
    on = rho < 1
    p = np.zeros_like(rho)
    p[on] = 0.4 * np.arccosh(1.0 / np.maximum(rho[on], 0.5 * hf / b))
    rng = np.random.default_rng(5)
    uv = rng.uniform(-0.03, 0.03, size=(900, 2))
    w = np.concatenate(
        [
            influence_coefficients(
                part[:, None, 0] - gx[on][None], part[:, None, 1] - gy[on][None], hf
            )
            @ p[on]
            for part in np.array_split(uv, 8)
        ]
    )
    truth = float(on.sum() * hf * hf)
    errors, sigmas = [], []
    for seed in range(8):
        noisy = w + 0.0005 * np.random.default_rng(100 + seed).standard_normal(len(w))
        s = fit_stadium(
            uv, noisy, center=np.zeros(2), window=0.03, indentation=float(w.max()), spacing=0.002
        )
        errors.append(s.area / truth - 1)
        sigmas.append(s.area_error / truth)
    rms, sigma = float(np.sqrt(np.mean(np.square(errors)))), float(np.median(sigmas))
    assert float(w.max()) == pytest.approx(0.008, rel=0.25)  # a cube edge pressed about 8 mm
    assert rms / 1.6 <= sigma <= 1.6 * rms, (rms, sigma, errors, sigmas)
