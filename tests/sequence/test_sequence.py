"""Sequences: per-frame analysis, events, tracking, reference displacement, sweeps."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.cli import main
from curvskel.io import write_ply
from curvskel.sequence import analyze_sequence, list_frames, radius_sweep
from curvskel.simulate import Bump, dented_sheet

# a press: 3 frames of approach, then deeper, hold, release; the dent slides 5 mm per frame
DEPTHS = [0.0, 0.0, 0.0, -0.006, -0.010, -0.012, -0.012, -0.008, 0.0, 0.0]
NOISE = 0.0003


def _scenes():
    out = []
    for i, depth in enumerate(DEPTHS):
        bumps = [Bump((-0.02 + 0.005 * i, 0.0), depth, (0.015, 0.015))] if depth else []
        out.append(dented_sheet(bumps, size=(0.16, 0.16), noise=NOISE, jitter=0.0, rng=100 + i))
    return out


@pytest.fixture(scope="module")
def scenes():
    return _scenes()


@pytest.fixture(scope="module")
def run(scenes):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seen = []
        seq = analyze_sequence(
            [s.cloud for s in scenes],
            reference="first",
            on_frame=lambda i, label, result, summary, disp: seen.append((i, disp)),
        )
    return seq, seen


def test_events_follow_the_press(run):
    seq, _ = run
    assert [f.n_deformations for f in seq.frames] == [0, 0, 0, 1, 1, 1, 1, 1, 0, 0]
    assert seq.onset == 3  # first frame pressed (and staying pressed)
    assert seq.peak in (5, 6)  # 12 mm in both; noise decides which measures deeper
    assert seq.release == 8
    assert not seq.interrupted


def test_one_stable_track_while_the_dent_slides(run):
    seq, _ = run
    assert list(seq.tracks) == [0]
    assert seq.tracks[0] == [3, 4, 5, 6, 7]
    for f in seq.frames[3:8]:
        (d,) = f.deformations
        assert d["track"] == 0
        # the centroid follows the dent centre, 5 mm per frame
        assert d["centroid"][0] == pytest.approx(-0.02 + 0.005 * f.index, abs=0.002)
        assert d["depth"] == pytest.approx(DEPTHS[f.index], rel=0.1)


def test_displacement_from_reference_matches_truth(run, scenes):
    seq, seen = run
    for i, disp in seen:
        truth = scenes[i].displacement
        err = disp - truth
        # both the frame and the reference carry independent noise of sigma NOISE (the
        # reference is seen through its PCA normal, which averages its noise away)
        assert np.sqrt(np.mean(err**2)) < 1.6 * NOISE
        assert abs(np.mean(err)) < 0.2 * NOISE


def test_series_and_rows(run):
    seq, _ = run
    np.testing.assert_array_equal(seq.series("n_deformations"), [0, 0, 0, 1, 1, 1, 1, 1, 0, 0])
    depth = seq.series("max_depth")
    assert depth[0] == 0 and depth[5] == pytest.approx(0.012, rel=0.1)
    rows = seq.rows()
    assert len(rows) == len(DEPTHS)  # one row per frame here: at most one deformation each
    assert rows[4]["track"] == 0 and rows[0]["track"] is None
    with pytest.raises(ValueError, match="unknown series"):
        seq.series("nope")


def test_scale_is_chosen_once(run):
    seq, _ = run
    radius = seq.parameters["options"]["radius"]
    assert radius == seq.parameters["scale_choice"]["radius"]


def test_interrupt_keeps_frames_done(scenes):
    def stop(i, *args):
        if i == 2:
            raise KeyboardInterrupt

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence([s.cloud for s in scenes[:5]], on_frame=stop)
    assert seq.interrupted and len(seq.frames) == 2


def test_cli_sequence_writes_json_csv_and_frames(tmp_path, scenes):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, s in enumerate(scenes[:6]):
        write_ply(folder / f"frame_{i:04d}.ply", s.cloud.points)
    (folder / "frame_0000_truth.npz").write_bytes(b"ignored")
    out = tmp_path / "out"
    assert (
        main(["sequence", str(folder), "--out", str(out), "--reference", "first", "--quiet"]) == 0
    )
    doc = json.loads((out / "sequence.json").read_text())
    assert doc["n_frames"] == 6 and doc["events"]["onset_frame"] == 3
    with open(out / "sequence.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and rows[4]["kind"] == "dent" and float(rows[4]["depth_m"]) < -0.008
    arrays = np.load(out / "frames" / "0004" / "points.npz")
    assert "displacement" in arrays and arrays["displacement"].shape == (scenes[4].cloud.n_points,)
    assert (arrays["region"] >= 0).sum() == doc["frames"][4]["deformations"][0]["n_points"]


def test_cli_sequence_interrupted_moves_nothing_in_and_resumes(
    tmp_path, scenes, monkeypatch, capsys
):
    import curvskel.sequence._analyze as seqmod

    folder = tmp_path / "frames"
    folder.mkdir()
    for i, s in enumerate(scenes[:4]):
        write_ply(folder / f"f{i}.ply", s.cloud.points)
    real = seqmod.analyze
    calls = {"n": 0}

    def flaky(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(seqmod, "analyze", flaky)
    out = tmp_path / "out"
    assert main(["sequence", str(folder), "--out", str(out), "--quiet"]) == 130
    assert "--resume" in capsys.readouterr().err
    # nothing moved in: only the staging folder, which holds the two frames done
    (stage,) = list(out.iterdir())
    assert stage.name.startswith(".curvskel-tmp-")
    assert sorted(p.name for p in (stage / "frames").iterdir()) == ["0000", "0001"]
    monkeypatch.setattr(seqmod, "analyze", real)
    calls["n"] = 0
    assert main(["sequence", str(folder), "--out", str(out), "--quiet", "--resume"]) == 0
    doc = json.loads((out / "sequence.json").read_text())
    assert doc["n_frames"] == 4 and not doc["interrupted"]
    assert sorted(p.name for p in out.iterdir()) == ["frames", "sequence.csv", "sequence.json"]
    assert sorted(p.name for p in (out / "frames").iterdir()) == ["0000", "0001", "0002", "0003"]


def test_list_frames_errors(tmp_path):
    with pytest.raises(ValueError, match="no frame files found"):
        list_frames(tmp_path)
    with pytest.raises(ValueError, match="no frame files found"):
        list_frames(str(tmp_path / "*.pcd"))


def test_bad_reference(scenes):
    with pytest.raises(ValueError, match="outside the sequence"):
        analyze_sequence([scenes[0].cloud], reference=5)
    with pytest.raises(ValueError, match="`reference` must be"):
        analyze_sequence([scenes[0].cloud], reference="last")


def test_radius_sweep_noise_curvature_falls_as_inverse_square():
    """On a flat noisy disc of radius r the noise curvature is about 2 sigma^2 / r^2."""
    scene = dented_sheet([], size=(0.16, 0.16), noise=0.0005, rng=5)
    radii = [0.008, 0.016]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        points = radius_sweep(scene.cloud, radii)
    assert [p.n_deformations for p in points] == [0, 0]
    ratio = points[0].otsu / points[1].otsu
    assert ratio == pytest.approx((radii[1] / radii[0]) ** 2, rel=0.3)


def test_cli_sweep(tmp_path):
    scene = dented_sheet(size=(0.14, 0.14), noise=0.0005, rng=9)
    path = tmp_path / "sheet.npy"
    np.save(path, scene.cloud.points)
    out = tmp_path / "sw"
    assert main(["sweep", str(path), "--radii", "0.006,0.02", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    # Fig. 5: too small a neighbourhood measures the noise and misses the dent
    assert [p["n_deformations"] for p in doc["sweep"]] == [0, 1]
    assert main(["sweep", str(path), "--radii", "a,b", "--out", str(out)]) == 2


def test_cli_sweep_in_the_paper_mode_is_the_papers_analysis_at_each_radius(tmp_path):
    """Fig. 5 in the paper's own mode: each row is `analyze(method="paper")` at that radius."""
    from curvskel.io import read_cloud

    scene = dented_sheet(size=(0.14, 0.14), noise=0.0005, rng=9)
    path = tmp_path / "sheet.npy"
    np.save(path, scene.cloud.points)
    out = tmp_path / "sw"
    radii = [0.006, 0.02]
    args = ["sweep", str(path), "--radii", "0.006,0.02", "--out", str(out), "--quiet"]
    assert main([*args, "--method", "paper"]) == 0
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["parameters"]["method"] == "paper"
    cloud = read_cloud(path)
    for row, r in zip(doc["sweep"], radii, strict=True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            direct = analyze(cloud, radius=r, method="paper")
        assert row["radius"] == r
        assert row["n_deformations"] == direct.n_deformations
        assert row["n_boundary"] == int(direct.boundary.sum())
        assert row["otsu"] == direct.thresholds.otsu
    # the paper's epsilon is Otsu's alone; the default also floors the seed on the noise
    assert all(row["seed"] == row["otsu"] for row in doc["sweep"])
    assert main([*args, "--method", "nope"]) == 2


def test_sequence_takes_a_given_scale(scenes):
    from curvskel.core.scale import choose_radius

    frames = [s.cloud for s in scenes[:3]]
    choice = choose_radius(frames[0].points)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence(frames, scale=choice, keep_analyses=True)
    assert seq.parameters["scale_choice"] == choice.to_dict()
    assert {a.parameters["neighborhood"]["value"] for a in seq.analyses} == {choice.radius}
    assert {a.parameters["spacing"] for a in seq.analyses} == {choice.spacing}
    with pytest.raises(TypeError, match="ScaleChoice"):
        analyze_sequence(frames, scale={"radius": 0.01})
