"""Contact mechanics read back from measured dents (curvskel.contact), against independent references:
the simulator's closed forms (Hertz, Boussinesq's punch), its boundary-element truth, and round trips."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

import curvskel
from curvskel.cli import main
from curvskel.contact import (
    ContactModel,
    ForceFileError,
    deconvolve_pressure,
    fit_profile,
    fit_stiffness,
    plane_strain_modulus,
    read_forces,
    with_contact,
)
from curvskel.contact._profile import PROFILES
from curvskel.contact._sequence import check_forces
from curvskel.simulate import (
    Cube,
    Sheet,
    Sphere,
    Trajectory,
    flat_punch_displacement,
    flat_punch_load,
    hertz_displacement,
    hertz_load,
    simulate_sequence,
)

E_STAR = 1.0e6


def _grid_sheet(displacement, *, half=0.06, n=121, noise=0.0, seed=0, scale=1.0):
    """An organized sheet z = -w(r) (a dent seen from the indenter's side), optionally noisy and in
    other units (``scale`` = cloud units per metre)."""
    g = np.linspace(-half, half, n)
    x, y = np.meshgrid(g, g)
    z = -displacement(np.hypot(x, y))
    z = z + noise * np.random.default_rng(seed).standard_normal(z.shape)
    return np.dstack([x, y, z]) * scale


def test_profiles_are_the_simulators_closed_forms():
    r = np.linspace(0.0, 0.08, 400)
    radius, depth = 0.02, 0.004
    a = np.sqrt(radius * depth)
    np.testing.assert_allclose(
        depth * PROFILES["sphere"](r / a), hertz_displacement(r, radius, depth), atol=1e-15
    )
    np.testing.assert_allclose(
        0.003 * PROFILES["flat_punch"](r / 0.01),
        flat_punch_displacement(r, 0.01, 0.003),
        atol=1e-15,
    )


def test_fit_recovers_hertz_within_its_uncertainty():
    rng = np.random.default_rng(4)
    uv = rng.uniform(-0.05, 0.05, size=(6000, 2))
    radius, depth, sigma = 0.025, 0.005, 0.0003
    w = hertz_displacement(np.linalg.norm(uv - [0.003, -0.002], axis=1), radius, depth)
    w = w + 0.0002 + sigma * rng.standard_normal(len(uv))  # and an offset of the reference
    fit = fit_profile(uv, w, "sphere", center=(0.0, 0.0), indentation=0.004, half_depth_radius=0.01)
    a = np.sqrt(radius * depth)  # 11.2 mm
    assert abs(fit.contact_radius - a) < 4 * fit.radius_error
    assert abs(fit.indentation - depth) < 4 * fit.indentation_error
    assert fit.radius_error < 0.02 * a  # 6000 points at 0.3 mm noise: a is known to a few percent
    np.testing.assert_allclose(fit.center, [0.003, -0.002], atol=5e-4)
    assert fit.rms == pytest.approx(sigma, rel=0.1)


@pytest.mark.parametrize("scale, units", [(1.0, "m"), (1000.0, "mm")])
def test_sphere_contact_against_hertz(scale, units):
    radius, depth = 0.02, 0.004
    pts = _grid_sheet(lambda r: hertz_displacement(r, radius, depth), noise=0.0002, scale=scale)
    res = with_contact(
        curvskel.analyze(curvskel.PointCloud.from_grid(pts, units=units)), modulus=E_STAR
    )
    c = res.deformations[0].contact
    assert c.shape == "sphere"
    # Hertz: a = sqrt(R delta), area pi R delta, F = 4/3 E* R^1/2 delta^3/2 (47.7 N)
    assert c.size / scale == pytest.approx(radius, rel=0.05)
    assert c.indentation / scale == pytest.approx(depth, rel=0.03)
    assert c.contact_area / scale**2 == pytest.approx(np.pi * radius * depth, rel=0.05)
    assert c.force == pytest.approx(hertz_load(radius, depth, modulus=E_STAR), rel=0.05)
    doc = res.to_dict()["deformations"][0]["contact"]
    assert doc["indenter"]["shape"] == "sphere" and doc["force"]["unit"] == "N"
    assert doc["area"]["unit"] == f"{units}^2" and doc["indentation"]["value"] > 0


def test_flat_punch_contact_and_force_round_trip():
    a, depth = 0.012, 0.003
    pts = _grid_sheet(lambda r: flat_punch_displacement(r, a, depth), noise=0.0002)
    res = curvskel.analyze(pts)
    c = with_contact(res, modulus=E_STAR).deformations[0].contact
    assert c.shape == "flat_punch"
    assert c.size == pytest.approx(a, rel=0.05)
    f_true = flat_punch_load(a, depth, modulus=E_STAR)  # 2 a E* delta = 72 N
    assert c.force == pytest.approx(f_true, rel=0.05)
    # the other way: the force gives back the modulus it came from
    back = with_contact(res, force=c.force).deformations[0].contact
    assert back.modulus == pytest.approx(E_STAR, rel=1e-9)
    assert back.source == "force" and back.modulus_error > 0


def test_youngs_and_poisson_give_the_plane_strain_modulus():
    assert plane_strain_modulus(youngs=0.75e6, poisson=0.5) == pytest.approx(1.0e6)
    assert plane_strain_modulus(youngs=2.0e9, poisson=0.0) == 2.0e9
    assert plane_strain_modulus() is None


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"modulus": -5.0}, "must be > 0"),
        ({"youngs": 1e6, "poisson": 0.6}, r"\(-1, 0.5\]"),
        ({"youngs": 1e6, "poisson": -1.0}, r"\(-1, 0.5\]"),
        ({"youngs": 1e6}, "`poisson` is missing"),
        ({"modulus": 1e6, "youngs": 1e6, "poisson": 0.3}, "not both"),
        ({"modulus": float("nan")}, "finite number"),
    ],
)
def test_absurd_elastic_constants_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        plane_strain_modulus(**kwargs)


def test_pressure_deconvolution_gives_hertz_load():
    # noise-free Hertz displacement on points: the deconvolved load is P / E*
    radius, depth = 0.02, 0.004
    g = np.linspace(-0.06, 0.06, 121)
    uv = np.column_stack([c.ravel() for c in np.meshgrid(g, g)])
    w = hertz_displacement(np.linalg.norm(uv, axis=1), radius, depth)
    pm = deconvolve_pressure(
        uv, w, center=(0.0, 0.0), window=0.06, indentation=depth, spacing=0.002
    )
    assert pm.load == pytest.approx(hertz_load(radius, depth, modulus=1.0), rel=0.03)
    assert (pm.pressure >= 0).all()
    # the pressure sits on the contact disc (a = 8.9 mm), none beyond 1.3 a
    rows, cols = np.nonzero(pm.pressure > 0)
    r = np.hypot(pm.origin[0] + cols * pm.spacing, pm.origin[1] + rows * pm.spacing)
    assert r.max() < 1.3 * np.sqrt(radius * depth)


@pytest.fixture(scope="module")
def simulated():
    """A sphere and a cube (edge first) pressed 6 mm by the simulator, 2 mm Poisson sampling, 0.5 mm noise."""
    traj = Trajectory(n_frames=2, approach=1, press=1, hold=0, release=0, max_depth=0.006)
    out = {}
    for name, ind in (("sphere", Sphere(0.02)), ("edge", Cube(0.02, orientation="edge"))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            seq = simulate_sequence(ind, traj, sheet=Sheet(size=(0.2, 0.2)), spacing=0.002, rng=1)
            res = curvskel.analyze(seq.frames[1].cloud)
        out[name] = (seq.frames[1].truth["deformations"][0], res)
    return out


def test_simulated_sphere_against_its_truth(simulated):
    truth, res = simulated["sphere"]
    c = with_contact(res, modulus=E_STAR).deformations[0].contact
    assert c.shape == "sphere"
    assert c.contact_area == pytest.approx(truth["contact_area"], rel=0.10)
    assert c.force == pytest.approx(truth["force"], rel=0.10)
    assert c.indentation == pytest.approx(-truth["depth"], rel=0.05)
    assert c.size == pytest.approx(0.02, rel=0.15)


def test_cube_edge_is_another_shape_and_its_force_comes_from_the_pressure(simulated):
    truth, res = simulated["edge"]
    c = with_contact(res, modulus=E_STAR).deformations[0].contact
    assert c.shape == "other" and c.fit is None
    assert c.misfit["sphere"] > 0.08 and c.misfit["flat_punch"] > 0.08
    # the boundary-element truth (55.6 N): the deconvolved load within 20 %
    assert c.force == pytest.approx(truth["force"], rel=0.20)
    assert c.pressure_pa() is not None and c.pressure_pa().max() > 0


def test_stiffness_fit_recovers_the_modulus_of_hertz_forces():
    delta = np.linspace(0.001, 0.008, 8)
    radius = 0.02
    force = np.array([hertz_load(radius, d, modulus=2.5e6) for d in delta])
    rng = np.random.default_rng(0)
    force_noisy = force * (1 + 0.02 * rng.standard_normal(delta.size))
    pts = [
        {
            "frame": i,
            "force": f,
            "shape": "sphere",
            "indentation_m": d,
            "contact_radius_m": np.sqrt(radius * d),
            "size_m": radius,
            "size_error_m": 0.0005,
            "load_per_modulus": 0.0,
        }
        for i, (d, f) in enumerate(zip(delta, force_noisy, strict=True))
    ]
    fit = fit_stiffness(pts)
    assert fit.shape == "sphere"
    lo, hi = fit.modulus_interval
    assert lo < 2.5e6 < hi and hi - lo < 0.2 * 2.5e6
    assert fit.exponent == pytest.approx(1.5, abs=0.1)
    with pytest.raises(ForceFileError, match="at least two frames"):
        fit_stiffness(pts[:1])


def test_force_files(tmp_path):
    good = tmp_path / "f.csv"
    good.write_text("frame,force\n0,0\n2,10.5\n1,4\n")
    rec = read_forces(good)
    assert rec.key == "frame" and rec.force(2, None) == 10.5 and rec.force(5, None) is None
    stamped = tmp_path / "s.csv"
    stamped.write_text("stamp,newtons\n10.0,0\n11.0,20\n")
    assert read_forces(stamped).force(0, 10.25) == pytest.approx(5.0)
    for text, message in (
        ("", "is empty"),
        ("a,b\n1,2\n", "needs a frame"),
        ("frame,force\n1,x\n", "line 2"),
        ("frame,force\n", "no rows"),
        ("frame,force\n1,nan\n", "not finite"),
    ):
        bad = tmp_path / "bad.csv"
        bad.write_text(text)
        with pytest.raises(ForceFileError, match=message):
            read_forces(bad)
    with pytest.raises(ForceFileError, match="cannot be read"):
        read_forces(tmp_path / "missing.csv")

    class Source:
        times = (None, None, None)

        def __len__(self):
            return 3

    far = tmp_path / "far.csv"
    far.write_text("frame,force\n10,1\n11,2\n")
    with pytest.raises(ForceFileError, match="none of this sequence's 0..2"):
        check_forces(ContactModel(forces=read_forces(far)), Source())
    with pytest.raises(ForceFileError, match="have none"):
        check_forces(ContactModel(forces=read_forces(stamped)), Source())


@pytest.fixture(scope="module")
def hertz_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("contact") / "hertz.npy"
    np.save(path, _grid_sheet(lambda r: hertz_displacement(r, 0.02, 0.004), noise=0.0002))
    return path


def test_cli_analyze_with_modulus(tmp_path, hertz_file):
    out = tmp_path / "res"
    assert (
        main(
            [
                "analyze",
                str(hertz_file),
                "--out",
                str(out),
                "--quiet",
                "--youngs",
                "0.75e6",
                "--poisson",
                "0.5",
            ]
        )
        == 0
    )
    doc = json.loads((out / "analysis.json").read_text())
    c = doc["deformations"][0]["contact"]
    assert c["modulus"]["value"] == pytest.approx(1.0e6)
    assert c["force"]["value"] == pytest.approx(hertz_load(0.02, 0.004, modulus=1.0e6), rel=0.05)
    assert doc["parameters"]["contact"]["modulus"] == pytest.approx(1.0e6)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--modulus", "-5"], "--modulus"),
        (["--youngs", "1e6", "--poisson", "0.7"], r"\(-1, 0.5\]"),
        (["--youngs", "1e6"], "--poisson"),
        (["--force", "forces.csv"], "newtons"),
        (["--force", "10", "--modulus", "1e6"], "not both"),
    ],
)
def test_cli_refuses_absurd_contact_options(hertz_file, capsys, args, message):
    assert main(["analyze", str(hertz_file), "--quiet"] + args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err
    assert __import__("re").search(message, err)


def test_cli_sequence_force_file_that_matches_no_frame(tmp_path, hertz_file, capsys):
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        np.save(frames / f"f{i}.npy", np.load(hertz_file))
    forces = tmp_path / "forces.csv"
    forces.write_text("frame,force\n7,1.0\n")
    assert (
        main(
            [
                "sequence",
                str(frames),
                "--out",
                str(tmp_path / "out"),
                "--force",
                str(forces),
                "--quiet",
            ]
        )
        == 2
    )
    assert "none of this sequence's 0..2" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    assert (
        main(
            [
                "sequence",
                str(frames),
                "--out",
                str(tmp_path / "out"),
                "--force",
                str(tmp_path / "nope.csv"),
                "--quiet",
            ]
        )
        == 2
    )
    assert "cannot be read" in capsys.readouterr().err


def test_cli_sequence_reports_the_stiffness(tmp_path, capsys, sphere_press_with_forces):
    # a 6-frame sphere press (R 2 cm, E* 1 MPa) with the simulator's forces as the force file
    scene, forces = sphere_press_with_forces
    out = tmp_path / "out"
    assert (
        main(
            [
                "sequence",
                str(scene),
                "--out",
                str(out),
                "--reference",
                "first",
                "--up",
                "0,0,1",
                "--force",
                str(forces),
            ]
        )
        == 0
    )
    doc = json.loads((out / "sequence.json").read_text())
    fit = doc["contact"]["stiffness"]
    assert fit["shape"] == "sphere"
    lo, hi = fit["modulus"]["interval"]
    # said once, in the summary line on stdout, as sequence.json has it
    summary = [line for line in capsys.readouterr().out.splitlines() if "frames analysed" in line]
    assert len(summary) == 1
    assert (
        f"stiffness E* = {fit['modulus']['value'] / 1e6:.4g} MPa, 95 % interval [{lo / 1e6:.4g}, "
        f"{hi / 1e6:.4g}] MPa (sphere, {len(fit['frames'])} frames with a force)"
    ) in summary[0]
    assert fit["modulus"]["value"] == pytest.approx(1.0e6, rel=0.15) and lo < hi
    header = (out / "sequence.csv").read_text().splitlines()[0].split(",")
    assert {"contact_area_m2", "indentation_m", "force_n", "modulus_pa"} <= set(header)
    frame = json.loads((out / "frames" / f"{fit['frames'][-1]:04d}" / "analysis.json").read_text())
    assert frame["deformations"][0]["contact"]["given"] == "force"


def test_closed_form_pressure_maps_carry_their_load():
    from curvskel.contact._pressure import closed_form_pressure
    from curvskel.simulate import hertz_pressure

    a, depth = 0.01, 0.005  # Hertz: R = a^2 / delta = 2 cm
    pm = closed_form_pressure("sphere", (0.0, 0.0), a, depth, window=0.03, spacing=0.0005)
    assert pm.load == pytest.approx(4.0 / 3.0 * a * depth)
    assert pm.pressure.sum() * pm.spacing**2 == pytest.approx(pm.load)
    centre = pm.pressure.shape[0] // 2
    # p0 = 2 E* a / (pi R), the simulator's hertz_pressure at r = 0 (E* = 1)
    assert pm.pressure[centre, centre] == pytest.approx(
        float(hertz_pressure(0.0, 0.02, depth, modulus=1.0)), rel=0.02
    )
    punch = closed_form_pressure("flat_punch", (0.0, 0.0), a, depth, window=0.03, spacing=0.0005)
    assert punch.load == pytest.approx(2 * a * depth) and punch.contact_area == pytest.approx(
        np.pi * a * a, rel=0.05
    )


def test_weak_evidence_widens_the_errors_to_cover_both_closed_forms(monkeypatch):
    from curvskel.contact import _estimate

    pts = _grid_sheet(lambda r: hertz_displacement(r, 0.02, 0.004), noise=0.0002)
    res = curvskel.analyze(pts)
    clear = with_contact(res).deformations[0].contact
    assert clear.evidence > _estimate.SHAPE_EVIDENCE and clear.load_spread == 0.0
    # the same data, as if the two closed forms fitted alike: the errors span both
    monkeypatch.setattr(_estimate, "SHAPE_EVIDENCE", np.inf)
    weak = with_contact(res).deformations[0].contact
    # Only errors widen
    assert weak.shape == "sphere" and weak.contact_area == pytest.approx(clear.contact_area)
    assert weak.contact_area_error > 5 * clear.contact_area_error
    assert weak.load_spread > 0 and weak.compliance_load_error >= weak.load_spread


def test_reports_show_the_pressure_and_the_force_indentation_curve(tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("plotly")
    from curvskel.viz.report import write_report, write_sequence_report

    pts = _grid_sheet(lambda r: hertz_displacement(r, 0.02, 0.004), noise=0.0002)
    res = with_contact(curvskel.analyze(pts), modulus=E_STAR)
    html = write_report(res, tmp_path / "one.html").read_text()
    assert 'alt="deformation 0 contact pressure"' in html
    delta = np.array([0.002, 0.004, 0.006])
    stiffness = fit_stiffness(
        [
            {
                "frame": i,
                "force": hertz_load(0.02, d, modulus=E_STAR),
                "shape": "sphere",
                "indentation_m": d,
                "size_m": 0.02,
                "size_error_m": 1e-4,
                "load_per_modulus": 0,
            }
            for i, d in enumerate(delta)
        ]
    ).to_dict()
    html = write_sequence_report(
        [("a", res), ("b", res)],
        tmp_path / "seq.html",
        series={"contact": {"stiffness": stiffness}},
        frame_figures=False,
    ).read_text()
    assert 'alt="force-indentation curve"' in html


def test_forces_from_a_wrench_topic(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    path = tmp_path / "wrench.bag"
    with Writer(path) as writer:
        conn = writer.add_connection("/ft", "geometry_msgs/msg/WrenchStamped", typestore=ts)
        other = writer.add_connection("/note", "std_msgs/msg/String", typestore=ts)
        for i, fz in enumerate((0.0, 3.0, 4.0)):
            stamp = t["builtin_interfaces/msg/Time"](sec=100 + i, nanosec=0)
            header = t["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="ft")
            vec = t["geometry_msgs/msg/Vector3"]
            msg = t["geometry_msgs/msg/WrenchStamped"](
                header=header,
                wrench=t["geometry_msgs/msg/Wrench"](
                    force=vec(x=0.0, y=fz * 0.75, z=fz), torque=vec(x=0.0, y=0.0, z=0.0)
                ),
            )
            writer.write(
                conn, (100 + i) * 10**9, ts.serialize_ros1(msg, "geometry_msgs/msg/WrenchStamped")
            )
        writer.write(
            other,
            100 * 10**9,
            ts.serialize_ros1(t["std_msgs/msg/String"](data="x"), "std_msgs/msg/String"),
        )
    rec = read_forces(path, topic="/ft")
    assert rec.key == "stamp" and rec.at.tolist() == [100.0, 101.0, 102.0]
    # the magnitude: |(0, 0.75 fz, fz)| = 1.25 fz
    assert rec.newtons.tolist() == pytest.approx([0.0, 3.75, 5.0])
    assert rec.force(0, 101.5) == pytest.approx(4.375)
    with pytest.raises(ForceFileError, match="no topic '/wrench'.*WrenchStamped topics: /ft"):
        read_forces(path, topic="/wrench")
    with pytest.raises(ForceFileError, match="holds std_msgs/msg/String"):
        read_forces(path, topic="/note")


def test_cli_force_topic_goes_with_a_sequence(hertz_file, capsys):
    assert main(["analyze", str(hertz_file), "--quiet", "--force-topic", "/ft"]) == 2
    assert "goes with 'curvskel sequence BAG'" in capsys.readouterr().err


def test_the_sheet_seen_from_behind():
    # the inside of a membrane sensor: the press is a bulge towards the camera; the indentation stays > 0
    pts = _grid_sheet(lambda r: -hertz_displacement(r, 0.02, 0.004), noise=0.0002)
    res = curvskel.analyze(pts, up=(0.0, 0.0, 1.0))
    assert res.deformations[0].description.kind == "bulge"
    c = with_contact(res, modulus=E_STAR).deformations[0].contact
    assert c.shape == "sphere" and c.indentation == pytest.approx(0.004, rel=0.03)
    assert c.force == pytest.approx(hertz_load(0.02, 0.004, modulus=E_STAR), rel=0.05)


def test_cli_sequence_from_a_bag_with_its_wrench_topic(tmp_path):
    # a 6-frame sphere press as PointCloud2 messages, and the simulator's forces as WrenchStamped
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    traj = Trajectory(n_frames=6, approach=1, press=3, hold=1, release=1, max_depth=0.006)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = simulate_sequence(
            Sphere(0.02), traj, sheet=Sheet(size=(0.12, 0.12)), spacing=0.002, rng=2
        )
    ts = get_typestore(Stores.ROS1_NOETIC)
    t = ts.types
    path = tmp_path / "press.bag"
    with Writer(path) as writer:
        cloud = writer.add_connection("/points", "sensor_msgs/msg/PointCloud2", typestore=ts)
        ft = writer.add_connection("/ft", "geometry_msgs/msg/WrenchStamped", typestore=ts)
        for i, (frame, truth) in enumerate(zip(seq.frames, seq.truth["frames"], strict=True)):
            stamp = t["builtin_interfaces/msg/Time"](sec=1000 + i, nanosec=0)
            header = t["std_msgs/msg/Header"](seq=i, stamp=stamp, frame_id="sheet")
            xyz = np.ascontiguousarray(frame.cloud.points, dtype="<f4")
            fields = [
                t["sensor_msgs/msg/PointField"](name=c, offset=4 * j, datatype=7, count=1)
                for j, c in enumerate("xyz")
            ]
            msg = t["sensor_msgs/msg/PointCloud2"](
                header=header,
                height=1,
                width=len(xyz),
                fields=fields,
                is_bigendian=False,
                point_step=12,
                row_step=12 * len(xyz),
                data=xyz.view(np.uint8).reshape(-1),
                is_dense=True,
            )
            writer.write(
                cloud, (1000 + i) * 10**9, ts.serialize_ros1(msg, "sensor_msgs/msg/PointCloud2")
            )
            vec = t["geometry_msgs/msg/Vector3"]
            newtons = sum(d["force"] or 0.0 for d in truth["deformations"])
            wrench = t["geometry_msgs/msg/WrenchStamped"](
                header=header,
                wrench=t["geometry_msgs/msg/Wrench"](
                    force=vec(x=0.0, y=0.0, z=-newtons), torque=vec(x=0.0, y=0.0, z=0.0)
                ),
            )
            writer.write(
                ft, (1000 + i) * 10**9, ts.serialize_ros1(wrench, "geometry_msgs/msg/WrenchStamped")
            )
    out = tmp_path / "out"
    assert (
        main(
            [
                "sequence",
                str(path),
                "--topic",
                "/points",
                "--out",
                str(out),
                "--reference",
                "first",
                "--up",
                "0,0,1",
                "--force-topic",
                "/ft",
                "--quiet",
            ]
        )
        == 0
    )
    fit = json.loads((out / "sequence.json").read_text())["contact"]["stiffness"]
    assert fit["shape"] == "sphere" and fit["modulus"]["value"] == pytest.approx(1.0e6, rel=0.15)


def test_cli_json_summary_leaves_out_the_pressure_cells(hertz_file, tmp_path, capsys):
    # with --out, --json prints the brief summary; analysis.json keeps the cells
    assert (
        main(
            ["analyze", str(hertz_file), "--json", "--modulus", "1e6", "--out", str(tmp_path / "r")]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    c = doc["deformations"][0]["contact"]
    assert c["indenter"]["shape"] == "sphere" and "per_modulus" not in c["pressure"]
    assert c["force"]["value"] == pytest.approx(hertz_load(0.02, 0.004, modulus=1e6), rel=0.05)
    full = json.loads((tmp_path / "r" / "analysis.json").read_text())["deformations"][0]["contact"]
    assert full["pressure"]["per_modulus"]
