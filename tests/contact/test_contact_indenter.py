"""The indenter given by its user (``with_contact(indenter=...)``, ``--indenter``): only that model
fitted, a known radius not fitted, the record, the errors; against the simulator's truth and the
scatter of repeated noisy fits."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

import curvskel
from curvskel.cli import main
from curvskel.contact import ContactModel, Indenter, fit_profile, parse_indenter, with_contact
from curvskel.sequence import analyze_sequence
from curvskel.simulate import (
    FlatPunch,
    Sheet,
    Sphere,
    Trajectory,
    hertz_displacement,
    hertz_load,
    simulate_sequence,
)

E_STAR = 1.0e6


@pytest.fixture(scope="module")
def shallow():
    """A sphere (R 2 cm) and a flat punch (a 1 cm) pressed 2 mm into a half-space sampled at 2 mm
    with 0.5 mm noise (delta / sigma 4: where the class inferred from the dent is unreliable),
    analysed against the first frame through the sequence path with the shape given."""
    out = {}
    traj = Trajectory(n_frames=3, approach=1, press=2, hold=0, release=0, max_depth=0.002)
    for name, ind, given in (
        ("sphere", Sphere(0.02), "sphere:0.02"),
        ("punch", FlatPunch(0.01), "flat_punch"),
    ):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seq = simulate_sequence(
                [ind],
                traj,
                sheet=Sheet(size=(0.2, 0.2)),
                modulus=E_STAR,
                spacing=0.002,
                noise=0.0005,
                rng=7,
            )
            res = analyze_sequence(
                [f.cloud for f in seq.frames],
                reference="first",
                keep_analyses=True,
                up=(0.0, 0.0, 1.0),
                contact=ContactModel(modulus=E_STAR, indenter=given),
            )
        truth = seq.truth["frames"][res.frames[-1].index]
        assert truth["depth_command"] == pytest.approx(0.002)
        out[name] = (truth["deformations"][0], res)
    return out


@pytest.mark.parametrize("name", ["sphere", "punch"])
def test_the_shallow_sphere_and_punch_with_the_shape_given(shallow, name):
    truth, res = shallow[name]
    analysis = res.analyses[-1]
    c = max(
        (d.contact for d in analysis.deformations if d.contact), key=lambda c: c.compliance_load
    )
    assert c.shape_given and c.shape == ("sphere" if name == "sphere" else "flat_punch")
    assert c.contact_area == pytest.approx(truth["contact_area"], rel=0.15)
    assert c.force == pytest.approx(truth["force"], rel=0.15)
    modulus = c.with_force_or_modulus(force=truth["force"]).modulus
    assert modulus == pytest.approx(E_STAR, rel=0.15)
    if name == "sphere":
        assert c.size == 0.02 and c.size_error == 0.0 and c.fit.size == pytest.approx(0.02)
    # the sequence records the model it was given
    assert res.contact["model"]["indenter"]["given"] is True
    assert analysis.parameters["contact"]["indenter"]["shape"] == c.shape


def test_a_known_radius_is_not_fitted_and_its_errors_match_the_scatter():
    """Hertz dents (R 2 cm, 3 mm deep) with 0.4 mm noise at 2 mm points, 12 draws: fitted with the
    radius given, a = sqrt(R delta) exactly, and the reported one sigma of a and delta is the
    scatter of the fits (within a factor 1.6); the radius known, a's spread is less than with it
    fitted."""
    rng = np.random.default_rng(3)
    uv = rng.uniform(-0.04, 0.04, size=(1600, 2))
    w0 = hertz_displacement(np.hypot(uv[:, 0], uv[:, 1]), 0.02, 0.003)
    a_true = np.sqrt(0.02 * 0.003)
    known, free = [], []
    for seed in range(12):
        w = w0 + 0.0004 * np.random.default_rng(50 + seed).standard_normal(len(w0))
        kw = dict(center=(0.001, -0.001), indentation=0.0025, half_depth_radius=0.007)
        k = fit_profile(uv, w, "sphere", size=0.02, **kw)
        f = fit_profile(uv, w, "sphere", **kw)
        assert k.converged and k.contact_radius == pytest.approx(np.sqrt(0.02 * k.indentation))
        known.append((k.contact_radius, k.indentation, k.radius_error, k.indentation_error))
        free.append(f.contact_radius)
    a, d, sa, sd = np.array(known).T
    rms_a = float(np.sqrt(np.mean((a - a_true) ** 2)))
    rms_d = float(np.sqrt(np.mean((d - 0.003) ** 2)))
    assert rms_a / 1.6 <= np.median(sa) <= 1.6 * rms_a
    assert rms_d / 1.6 <= np.median(sd) <= 1.6 * rms_d
    assert rms_a < float(np.sqrt(np.mean((np.array(free) - a_true) ** 2)))


def _hertz_analysis(units="m", scale=1.0):
    g = np.linspace(-0.06, 0.06, 121)
    x, y = np.meshgrid(g, g)
    z = -hertz_displacement(np.hypot(x, y), 0.02, 0.004)
    z = z + 0.0002 * np.random.default_rng(0).standard_normal(z.shape)
    return curvskel.analyze(
        curvskel.PointCloud.from_grid(np.dstack([x, y, z]) * scale, units=units)
    )


def test_the_record_says_whether_the_shape_was_given():
    analysis = _hertz_analysis()
    inferred = with_contact(analysis, modulus=E_STAR)
    given = with_contact(analysis, modulus=E_STAR, indenter="sphere:20mm")
    ci, cg = inferred.deformations[0].contact, given.deformations[0].contact
    assert ci.to_dict()["indenter"]["shape_is"] == "inferred" and not ci.shape_given
    assert inferred.parameters["contact"]["indenter"] is None
    block = cg.to_dict()["indenter"]
    assert block["shape_is"] == "given" and block["size_given"] is True
    assert block["size"] == {"value": 0.02, "error": 0.0, "unit": "m"}
    assert given.parameters["contact"]["indenter"] == {
        "shape": "sphere",
        "size_m": 0.02,
        "given": True,
    }
    # only the given model is fitted: no evidence against another closed form
    assert cg.evidence is None and set(cg.misfit) == {"sphere"}
    # Hertz: the force 4/3 E* R^1/2 delta^3/2 of the true dent, the radius known
    assert cg.force == pytest.approx(hertz_load(0.02, 0.004, modulus=E_STAR), rel=0.05)
    assert cg.contact_area == pytest.approx(np.pi * 0.02 * cg.indentation, rel=1e-9)
    assert cg.contact_area_error < ci.contact_area_error


def test_a_radius_given_in_metres_is_read_in_the_clouds_units():
    c = with_contact(_hertz_analysis("mm", 1000.0), indenter="sphere:0.02").deformations[0].contact
    assert c.size == pytest.approx(20.0) and c.units == "mm"
    assert c.contact_radius == pytest.approx(np.sqrt(20.0 * c.indentation))


@pytest.mark.parametrize(
    "value", ["spher", "sphere:abc", "sphere:-1", "sphere:2furlong", "edge:0.1", 3, "flat_punch:"]
)
def test_a_bad_indenter_is_refused_naming_the_forms(value):
    with pytest.raises(ValueError, match=r"'sphere:RADIUS', 'flat_punch'.*got"):
        parse_indenter(value)


def test_the_accepted_forms():
    assert parse_indenter("Flat-Punch:10mm") == Indenter("flat_punch", 0.01)
    assert parse_indenter(" edge ") == Indenter("edge")
    with pytest.raises(ValueError, match="must be > 0"):
        parse_indenter("sphere:0")


def test_a_known_radius_needs_the_clouds_units():
    with pytest.raises(ValueError, match="units .* are not known"):
        with_contact(_hertz_analysis("unknown"), indenter="sphere:0.02")


def test_cli_indenter(tmp_path, capsys):
    path = tmp_path / "hertz.npy"
    g = np.linspace(-0.06, 0.06, 121)
    x, y = np.meshgrid(g, g)
    z = -hertz_displacement(np.hypot(x, y), 0.02, 0.004)
    np.save(path, np.dstack([x, y, z + 0.0002 * np.random.default_rng(1).standard_normal(z.shape)]))
    out = tmp_path / "res"
    args = ["analyze", str(path), "--out", str(out), "--quiet", "--indenter", "sphere:20mm"]
    assert main(args) == 0
    doc = json.loads((out / "analysis.json").read_text())
    c = doc["deformations"][0]["contact"]
    assert c["indenter"]["shape_is"] == "given" and c["indenter"]["size"]["value"] == 0.02
    assert c["force"]["value"] is None  # no modulus, no force: the geometry alone
    assert doc["parameters"]["contact"]["indenter"]["size_m"] == 0.02
    assert main(["analyze", str(path), "--quiet", "--indenter", "cone"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and re.search(r"--indenter must be one of .*'cone'", err)


def test_an_edge_given_fits_the_wedge_alone():
    """A strip of wedge pressure (p = 0.4 arccosh(1/rho), b 3 mm, segment 16 mm), its displacement
    at 900 random points by Love's coefficients directly: with the pressure's shape given (an
    edge: the wedge's alone) the round term is absent and the area is the strip's within 10 %."""
    from curvskel.contact._stadium import fit_stadium
    from curvskel.simulate import influence_coefficients

    b, length, hf = 0.003, 0.016, 0.0001
    g = np.arange(-0.011, 0.011 + 1e-12, hf)
    gx, gy = np.meshgrid(g, g)
    rho = np.hypot(np.clip(np.abs(gx) - length / 2, 0, None), gy) / b
    on = rho < 1
    p = np.zeros_like(rho)
    p[on] = 0.4 * np.arccosh(1.0 / np.maximum(rho[on], 0.5 * hf / b))
    uv = np.random.default_rng(5).uniform(-0.03, 0.03, size=(900, 2))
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
        uv,
        w,
        center=np.zeros(2),
        window=0.03,
        indentation=float(w.max()),
        spacing=0.002,
        pressure="wedge",
    )
    assert s.cone_share == pytest.approx(1.0)
    assert s.area == pytest.approx(float(on.sum() * hf * hf), rel=0.10)
    assert s.load == pytest.approx(float(p.sum() * hf * hf), rel=0.05)


def test_cli_sequence_with_the_indenter_given(tmp_path, sphere_press_with_forces):
    """A 6-frame sphere press (R 2 cm, E* 1 MPa), the simulator's forces as the force file and the
    sphere's radius given: the stiffness fit uses that radius, and E* is within 15 %."""
    scene, forces = sphere_press_with_forces
    out = tmp_path / "out"
    args = ["sequence", str(scene), "--out", str(out), "--reference", "first", "--up", "0,0,1"]
    assert main(args + ["--force", str(forces), "--indenter", "sphere:0.02"]) == 0
    doc = json.loads((out / "sequence.json").read_text())
    assert doc["contact"]["model"]["indenter"] == {"shape": "sphere", "size_m": 0.02, "given": True}
    fit = doc["contact"]["stiffness"]
    assert fit["shape"] == "sphere" and fit["indenter_size"]["value"] == 0.02
    assert fit["modulus"]["value"] == pytest.approx(E_STAR, rel=0.15)
    frame = json.loads((out / "frames" / f"{fit['frames'][-1]:04d}" / "analysis.json").read_text())
    assert frame["deformations"][0]["contact"]["indenter"]["shape_is"] == "given"
