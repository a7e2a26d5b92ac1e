"""The command line, run in-process through ``curvskel.cli.main``."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from curvskel.cli import main
from curvskel.io import read_ply
from curvskel.io.output import OUTPUT_FILES
from curvskel.simulate import dented_sheet


@pytest.fixture(scope="module")
def xyz_file(tmp_path_factory):
    scene = dented_sheet(size=(0.14, 0.14), rng=11)
    path = tmp_path_factory.mktemp("in") / "sheet.xyz"
    np.savetxt(path, scene.cloud.points)
    return path, scene


def test_demo_runs_everything(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--frames", "6"]) == 0
    text = capsys.readouterr().out
    assert "deformation 0: dent" in text and "deformation 1: dent" in text
    assert "against the ground truth: mean IoU" in text
    sheet = out / "sheet"
    assert set(OUTPUT_FILES) <= {p.name for p in sheet.iterdir()}
    doc = json.loads((sheet / "analysis.json").read_text())
    assert doc["n_deformations"] == 2
    kinds = sorted(d["shape"] for d in doc["deformations"])
    assert kinds == ["heterogeneous", "homogeneous"]  # the round dent and the 3:1 one
    for indenter in ("sphere", "cube"):
        result = out / indenter / "result"
        seq = json.loads((result / "sequence.json").read_text())
        assert seq["n_frames"] == 6
        ev = json.loads((result / "evaluation.json").read_text())["summary"]
        assert ev["n_frames"] == 6 and ev["precision"] == 1.0
        assert (out / indenter / "scene" / "truth.json").is_file()


def test_analyze_output_contract(tmp_path, xyz_file):
    path, scene = xyz_file
    out = tmp_path / "r"
    assert main(["analyze", str(path), "--radius", "0.015", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["input"]["n_points"] == scene.cloud.n_points and doc["input"]["organized"] is False
    assert doc["input"]["source"] == str(path)
    assert doc["parameters"]["neighborhood"] == {
        **doc["parameters"]["neighborhood"],
        "method": "radius",
        "value": 0.015,
        "automatic": False,
    }
    assert doc["curvskel_version"] == doc["parameters"]["curvskel_version"]
    (d,) = doc["deformations"]
    for key in (
        "id",
        "n_points",
        "critical_point",
        "boundary_indices",
        "paths",
        "depth",
        "area",
        "volume",
        "centroid",
        "ellipse",
        "homogeneous",
        "group_curvature",
        "dominant_paths",
    ):
        assert key in d
    assert d["depth"]["unit"] == "m" and d["area"]["unit"] == "m^2" and d["volume"]["unit"] == "m^3"
    crit = d["critical_point"]
    np.testing.assert_allclose(crit["xyz"], scene.cloud.points[crit["index"]])
    for p in d["paths"]:
        assert p["indices"][0] == crit["index"] and p["indices"][-1] in d["boundary_indices"]
        assert p["length"] == pytest.approx(p["distance"][-1])
        assert len(p["curvature"]) == len(p["height"]) == len(p["indices"])

    arrays = np.load(out / "points.npz")
    n = scene.cloud.n_points
    assert arrays["curvature"].shape == (n,) and arrays["normals"].shape == (n, 3)
    assert arrays["region"].dtype == np.int32 and arrays["boundary"].dtype == bool
    assert (arrays["region"] == 0).sum() == d["n_points"]
    np.testing.assert_array_equal(np.flatnonzero(arrays["boundary"]), sorted(d["boundary_indices"]))
    assert arrays["curvature"][crit["index"]] == pytest.approx(crit["curvature"])
    assert arrays["curvature"][crit["index"]] == np.nanmax(
        arrays["curvature"][arrays["region"] == 0]
    )

    ply = read_ply(out / "points.ply")
    np.testing.assert_allclose(ply.points, scene.cloud.points)
    # CloudCompare's scalar-field names (scalar_<name>)
    np.testing.assert_allclose(ply.fields["scalar_curvature"], arrays["curvature"])
    np.testing.assert_array_equal(ply.fields["scalar_region"], arrays["region"])


def test_json_flag_prints_parseable_summary(tmp_path, xyz_file, capsys):
    path, _ = xyz_file
    assert main(["analyze", str(path), "--k", "150", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["parameters"]["neighborhood"]["method"] == "knn"
    assert doc["n_deformations"] == 1


def test_organized_npy_keeps_pixel_order(tmp_path):
    scene = dented_sheet(size=(0.1, 0.1), jitter=0.0, noise=0.0002, rng=1)
    side = int(round(np.sqrt(scene.cloud.n_points)))
    grid = scene.cloud.points.reshape(side, side, 3).copy()
    grid[0, :5] = np.nan  # invalid pixels
    path = tmp_path / "grid.npy"
    np.save(path, grid)
    out = tmp_path / "r"
    assert main(["analyze", str(path), "--out", str(out), "--quiet"]) == 0
    arrays = np.load(out / "points.npz")
    assert arrays["curvature"].shape == (side * side,)
    assert np.isnan(arrays["points"][:5]).all() and (arrays["region"][:5] == -1).all()
    assert not arrays["valid"][:5].any()
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["input"]["organized"] and doc["input"]["shape"] == [side, side]
    assert doc["parameters"]["adjacency"]["method"] == "pixel-8"
    assert doc["n_deformations"] == 1
    # the fast path: a pixel window spanning the automatic radius
    fast = tmp_path / "w"
    assert main(["analyze", str(path), "--window", "auto", "--out", str(fast), "--quiet"]) == 0
    nb = json.loads((fast / "analysis.json").read_text())["parameters"]["neighborhood"]
    assert (
        nb["method"] == "window" and nb["value"] == nb["choice"]["window"] and nb["value"] % 2 == 1
    )
    assert json.loads((fast / "analysis.json").read_text())["n_deformations"] == 1


@pytest.mark.parametrize(
    "args, message",
    [
        (["analyze", "missing.ply"], "no such file"),
        (["analyze", "{xyz}", "--radius", "-1"], "`radius` must be a finite number > 0"),
        (["analyze", "{xyz}", "--k", "10", "--radius", "0.01"], "at most one of"),
        (["analyze", "{xyz}", "--window", "5"], "needs an organized cloud"),
        (["analyze", "{xyz}", "--footprint-fraction", "2"], "footprint_fraction"),
        (["analyze", "{png}"], "camera intrinsics are needed"),
        (["analyze", "{png}", "--fx", "500"], "missing --fy, --cx, --cy"),
        (["analyze", "{bad}"], "unknown extension"),
    ],
)
def test_errors_are_one_clear_line(tmp_path, xyz_file, capsys, args, message):
    from PIL import Image

    png = tmp_path / "depth.png"
    Image.fromarray(np.full((8, 8), 1000, dtype=np.uint16)).save(png)
    bad = tmp_path / "cloud.weird"
    bad.write_text("1 2 3\n")
    args = [a.format(xyz=xyz_file[0], png=png, bad=bad) for a in args]
    out = tmp_path / "out"
    assert main(args + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("curvskel: error:") and message in err
    assert "Traceback" not in err
    assert not out.exists()


def test_out_is_an_existing_file(tmp_path, xyz_file, capsys):
    target = tmp_path / "taken"
    target.write_text("keep me")
    assert main(["analyze", str(xyz_file[0]), "--radius", "0.015", "--out", str(target)]) == 2
    assert "is an existing file" in capsys.readouterr().err
    assert target.read_text() == "keep me"


def test_failed_write_leaves_no_partial_output(tmp_path, xyz_file, monkeypatch, capsys):
    import curvskel.io

    out = tmp_path / "r"
    out.mkdir()
    (out / "analysis.json").write_text('{"old": true}')

    def broken(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(curvskel.io, "write_ply", broken)
    assert main(["analyze", str(xyz_file[0]), "--radius", "0.015", "--out", str(out)]) == 2
    assert "No space left on device" in capsys.readouterr().err
    # the previous result is untouched and nothing new or temporary is left behind
    assert sorted(p.name for p in out.iterdir()) == ["analysis.json"]
    assert json.loads((out / "analysis.json").read_text()) == {"old": True}


def test_interrupt_leaves_no_partial_output(tmp_path, xyz_file, monkeypatch, capsys):
    import curvskel.io.output

    out = tmp_path / "r"

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(curvskel.io.output.np, "savez_compressed", interrupted)
    assert main(["analyze", str(xyz_file[0]), "--radius", "0.015", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []


def _in_new_process(code: str) -> str:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout


@pytest.mark.parametrize(
    "argv",
    [["--version"], ["--help"], ["analyze", "--help"], ["sequence", "-h"], [], ["report", "r"]],
)
def test_console_leaves_the_collector_alone_without_an_analysis(argv):
    # help, version and the commands that do not analyse import no numba and freeze nothing
    out = _in_new_process(
        "import gc, sys; from curvskel._startup import freeze_imports; "
        f"print(freeze_imports({argv!r}), gc.isenabled(), gc.get_freeze_count(), 'numba' in sys.modules)"
    )
    assert out.split() == ["False", "True", "0", "False"]


def test_console_freezes_the_imports_of_an_analysis():
    # analyze: numba and the pipeline imported under a disabled collector, then frozen
    # (tens of thousands of objects) with the collector on again
    out = _in_new_process(
        "import gc, sys; from curvskel._startup import freeze_imports; "
        "print(freeze_imports(['analyze', 'sheet.xyz', '--out', 'r']), gc.isenabled(), "
        "gc.get_freeze_count(), 'numba' in sys.modules, 'curvskel.core.pipeline' in sys.modules)"
    )
    done, enabled, frozen, numba, pipeline = out.split()
    assert (done, enabled, numba, pipeline) == ("True", "True", "True", "True")
    assert int(frozen) > 50_000


def test_console_result_files_equal_mains(xyz_file, tmp_path):
    # the installed script's process (collector frozen after the imports) writes the same
    # files, byte for byte, as main() in this process (analysis.json: all but the timings)
    path = xyz_file[0]
    ours = tmp_path / "main"
    assert main(["analyze", str(path), "--radius", "0.015", "--out", str(ours), "--quiet"]) == 0
    theirs = tmp_path / "console"
    _in_new_process(
        "import sys; from curvskel.cli import console; "
        f"sys.argv = ['curvskel', 'analyze', {str(path)!r}, '--radius', '0.015', '--out', "
        f"{str(theirs)!r}, '--quiet']; console()"
    )
    names = sorted(p.name for p in ours.iterdir())
    assert names == sorted(p.name for p in theirs.iterdir()) and "points.npz" in names
    for name in names:
        a, b = (ours / name).read_bytes(), (theirs / name).read_bytes()
        if name == "analysis.json":
            a, b = (json.loads(x) for x in (a, b))
            for d in (a, b):
                d.pop("timings_s"), d.pop("compile_s")
        assert a == b, name


def test_version(capsys):
    import curvskel

    assert main(["--version"]) == 0
    assert curvskel.__version__ in capsys.readouterr().out


def test_simulate_sequence_evaluate_report(tmp_path, capsys):
    scene = tmp_path / "scene"
    assert main(["simulate", "--indenter", "punch", "--frames", "8", "--out", str(scene)]) == 0
    truth = json.loads((scene / "truth.json").read_text())
    assert len(truth["frames"]) == 8 and (scene / "frame_0007.ply").is_file()
    result = tmp_path / "result"
    assert (
        main(["sequence", str(scene), "--out", str(result), "--reference", "first", "--quiet"]) == 0
    )
    assert main(["evaluate", str(result), str(scene), "--out", str(result)]) == 0
    text = capsys.readouterr().out
    assert "mean IoU" in text and "onset: true" in text
    ev = json.loads((result / "evaluation.json").read_text())
    assert ev["summary"]["true_onset"] == truth["onset_frame"]
    pytest.importorskip("matplotlib")
    pytest.importorskip("plotly")
    assert main(["report", str(result)]) == 0
    html = (result / "sequence_report.html").read_text()
    assert "<html" in html.lower() and 'src="http' not in html


def test_decimated_camera_sequence_is_scored_at_the_kept_pixels(tmp_path, capsys, xyz_file):
    scene = tmp_path / "scene"
    assert main(["simulate", "--frames", "8", "--sampling", "camera", "--out", str(scene)]) == 0
    capsys.readouterr()
    scores = {}
    for step in (1, 2):
        result = tmp_path / f"r{step}"
        assert (
            main(
                [
                    "sequence",
                    str(scene),
                    "--out",
                    str(result),
                    "--reference",
                    "first",
                    "--window",
                    "auto",
                    "--decimate",
                    str(step),
                    "--quiet",
                ]
            )
            == 0
        )
        assert json.loads((result / "sequence.json").read_text())["parameters"]["decimate"] == step
        frame = json.loads((result / "frames" / "0005" / "analysis.json").read_text())["input"]
        assert frame["decimation"] == step
        h, w = frame["shape"]
        assert np.load(result / "frames" / "0005" / "points.npz")["region"].size == h * w
        assert main(["evaluate", str(result), str(scene), "--json"]) == 0
        scores[step] = json.loads(capsys.readouterr().out)["summary"]
    assert scores[2]["recall"] == scores[1]["recall"] == 1.0
    assert scores[2]["mean_iou"] >= max(0.7, scores[1]["mean_iou"] - 0.1)
    assert scores[2]["detected_onset"] == scores[2]["true_onset"]
    # an unstructured file cannot be decimated: a clear error, nothing written
    assert (
        main(["analyze", str(xyz_file[0]), "--decimate", "2", "--out", str(tmp_path / "no")]) == 2
    )
    assert "only an organized" in capsys.readouterr().err and not (tmp_path / "no").exists()
    assert main(["analyze", str(xyz_file[0]), "--decimate", "0"]) == 2


def test_report_needs_out(tmp_path, xyz_file, capsys):
    assert main(["analyze", str(xyz_file[0]), "--report"]) == 2
    assert "--report needs --out" in capsys.readouterr().err


def test_simulate_too_few_frames(tmp_path, capsys):
    assert main(["simulate", "--frames", "2", "--out", str(tmp_path / "s")]) == 2


def test_output_never_overwrites_the_input(tmp_path, xyz_file, capsys):
    from curvskel.io import write_ply

    src = tmp_path / "points.ply"
    write_ply(src, xyz_file[1].cloud.points)
    before = src.read_bytes()
    assert main(["analyze", str(src), "--out", str(tmp_path)]) == 2
    assert "would replace the input" in capsys.readouterr().err
    assert src.read_bytes() == before


def test_window_option_takes_a_number_or_auto(tmp_path, xyz_file, capsys):
    # a usage error, reported by click before anything runs
    assert (
        main(["analyze", str(xyz_file[0]), "--window", "wide", "--out", str(tmp_path / "o")]) == 2
    )
    err = capsys.readouterr().err
    assert "Invalid value for '--window'" in err and "odd number of pixels or 'auto'" in err
    assert not (tmp_path / "o").exists()


def test_method_paper_is_recorded_and_bad_methods_list_the_choices(tmp_path, xyz_file, capsys):
    path, _ = xyz_file
    out = tmp_path / "paper"
    assert main(["analyze", str(path), "--method", "paper", "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "analysis.json").read_text())
    assert doc["parameters"]["method"] == "paper" and doc["level_clusters"]["n_clusters"] > 0
    d = doc["deformations"][0]
    assert d["paper"]["n_branches"] >= 1 and len(d["paper"]["transversal_paths"]) == 12
    # the paper's boundary: the curvature region's points next to one below epsilon
    assert min(d["boundary_indices"]) >= 0 and d["n_boundary"] == d["paper"]["n_boundary"]
    assert main(["analyze", str(path), "--method", "ours", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "'ours' is not one of 'default', 'paper'" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()


def test_sequence_method_paper_takes_the_boundary_growth_onset(tmp_path, capsys):
    from curvskel.sequence.tracking import onset_boundary_growth

    scene = tmp_path / "scene"
    assert main(["simulate", "--indenter", "punch", "--frames", "8", "--out", str(scene)]) == 0
    result = tmp_path / "result"
    assert (
        main(
            [
                "sequence",
                str(scene),
                "--out",
                str(result),
                "--reference",
                "first",
                "--method",
                "paper",
                "--quiet",
            ]
        )
        == 0
    )
    seq = json.loads((result / "sequence.json").read_text())
    assert seq["parameters"]["method"] == "paper"
    at = onset_boundary_growth([f["n_boundary"] for f in seq["frames"]])
    assert seq["events"]["onset_frame"] == (None if at is None else seq["frames"][at]["index"])
    frame = json.loads((result / "frames" / "0005" / "analysis.json").read_text())
    assert frame["parameters"]["method"] == "paper"
