"""How results show themselves and save themselves: short reprs, notebook HTML, Analysis.save,
the top-level readers, ``python -m curvskel``."""

from __future__ import annotations

import base64
import dataclasses
import html.parser
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import curvskel
from curvskel.core.scale import choose_window
from curvskel.io import read_cloud
from curvskel.io.output import analysis_json
from curvskel.simulate import dented_sheet

ROOT = Path(__file__).resolve().parents[2]


def _mm(value: float) -> str:
    return f"{value * 1e3:.2f} mm"


def test_analysis_repr_is_a_few_lines_with_the_numbers(analysis):
    text = repr(analysis)
    (d,) = analysis.deformations
    assert len(text) < 600 and len(text.splitlines()) == 2  # the heading and one deformation
    assert text.startswith(
        "<Analysis: 1 deformation in 3721 valid points (unstructured)"
    ) and text.endswith(">")
    assert f"radius {analysis.parameters['neighborhood']['value']:g} m (automatic)" in text
    assert (
        f"deformation 0: dent, depth {_mm(d.description.depth)}, area {d.description.area * 1e4:.2f} cm², "
        f"volume {d.description.volume * 1e6:.2f} cm³, {d.region.indices.size} points, 12 paths"
    ) in text
    assert "array" not in text  # no per-point arrays
    assert repr([analysis]) == f"[{text}]"


def test_analysis_repr_counts_what_it_does_not_list(analysis):
    many = dataclasses.replace(analysis, deformations=analysis.deformations * 8)
    lines = repr(many).splitlines()
    assert lines[0].startswith("<Analysis: 8 deformations") and len(lines) == 1 + 5 + 1
    assert lines[-1] == "  ... and 3 more>"


def test_analysis_repr_says_why_nothing():
    flat = curvskel.analyze(dented_sheet([], size=(0.1, 0.1), rng=0).cloud)
    assert flat.deformations == []
    text = repr(flat)
    assert (
        text.startswith("<Analysis: 0 deformations")
        and f"no deformation: {flat.why_nothing()}" in text
    )


def test_deformation_repr_is_one_line(analysis):
    (d,) = analysis.deformations
    s = d.description
    assert repr(d) == (
        f"<Deformation 0: dent, depth {s.depth:.4g}, area {s.area:.4g}, volume {s.volume:.4g} "
        f"(cloud units), {d.region.indices.size} points, 12 paths>"
    )
    assert "<table>" in d._repr_html_() and f"<td>{d.region.critical}</td>" in d._repr_html_()


class _Parse(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.cells: list[list[str]] = []
        self.images: list[str] = []
        self._row = None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self._row = []
        elif tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        if tag == "tr":
            self.cells.append(self._row)
            self._row = None

    def handle_data(self, data):
        if self._row is not None and data.strip():
            self._row.append(data.strip())


def test_analysis_html_has_the_table_and_the_curvature_map(analysis):
    pytest.importorskip("matplotlib")
    from PIL import Image

    page = _Parse()
    page.feed(analysis._repr_html_())
    (d,) = analysis.deformations
    header, row = page.cells
    assert header == ["id", "kind", "depth [mm]", "area [cm²]", "volume [cm³]", "points", "paths"]
    assert row == [
        "0",
        "dent",
        f"{d.description.depth * 1e3:.2f}",
        f"{d.description.area * 1e4:.2f}",
        f"{d.description.volume * 1e6:.2f}",
        str(d.region.indices.size),
        "12",
    ]
    (src,) = page.images
    assert src.startswith("data:image/png;base64,")
    image = Image.open(io.BytesIO(base64.b64decode(src.split(",", 1)[1])))
    assert image.size[0] > 200 and image.size[1] > 150
    pixels = np.asarray(image.convert("RGB")).reshape(-1, 3)
    assert len(np.unique(pixels, axis=0)) > 50  # a coloured map, not a blank figure


def test_analysis_html_escapes_the_units(analysis):
    odd = dataclasses.replace(analysis, cloud=dataclasses.replace(analysis.cloud, units="<b>u</b>"))
    text = odd._repr_html_()
    assert "<b>u</b>" not in text and "&lt;b&gt;u&lt;/b&gt;" in text


def test_save_writes_the_cli_result_folder(analysis, tmp_path):
    out = tmp_path / "result"
    written = analysis.save(out)
    names = sorted(p.name for p in written)
    assert names == [
        "analysis.json",
        "deformations.geojson",
        "outlines.csv",
        "points.npz",
        "points.ply",
    ]
    assert sorted(p.name for p in out.iterdir()) == names  # nothing else: no staging folder left
    assert json.loads((out / "analysis.json").read_text()) == json.loads(analysis_json(analysis))
    with np.load(out / "points.npz") as arrays:
        np.testing.assert_array_equal(arrays["curvature"], analysis.curvature.curvature)
        np.testing.assert_array_equal(arrays["region"], analysis.region)
    outline = json.loads((out / "deformations.geojson").read_text())
    assert len(outline["features"]) == 1


def test_save_with_the_report_replaces_the_earlier_result(analysis, tmp_path):
    pytest.importorskip("matplotlib")
    pytest.importorskip("plotly")
    out = tmp_path / "result"
    (out / "frames").mkdir(parents=True)
    (out / "sequence.json").write_text("{}")  # an earlier result of another kind
    (out / "notes.txt").write_text("mine")
    written = analysis.save(out, report=True)
    assert out / "report.html" in written and (out / "report.html").stat().st_size > 10_000
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [p.name for p in written] + ["notes.txt"]
    )


def test_save_refuses_a_file_as_the_folder(analysis, tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    with pytest.raises(curvskel.OutputError):
        analysis.save(blocker)
    assert blocker.read_text() == "x"


def test_read_cloud_and_choose_window_at_the_top_level():
    assert curvskel.read_cloud is read_cloud
    assert curvskel.choose_window is choose_window
    assert {"read_cloud", "choose_window"} <= set(curvskel.__all__) <= set(dir(curvskel))


def _python_m(*args, cwd):
    env = dict(
        os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep + os.environ.get("PYTHONPATH", "")
    )
    return subprocess.run(
        [sys.executable, "-m", "curvskel", *args], capture_output=True, text=True, env=env, cwd=cwd
    )


def test_python_m_curvskel_is_the_command_line(tmp_path):
    run = _python_m("--version", cwd=tmp_path)
    assert run.returncode == 0 and run.stdout.strip() == f"curvskel, version {curvskel.__version__}"
    missing = _python_m("analyze", "nothere.ply", cwd=tmp_path)
    assert missing.returncode == 2 and missing.stdout == ""
    assert re.fullmatch(r"curvskel: error: .*nothere\.ply.*\n", missing.stderr), missing.stderr


def test_a_sequence_shows_itself_in_one_line_and_a_table():
    import warnings

    from curvskel.sequence import analyze_sequence
    from curvskel.simulate import Sheet, Sphere, Trajectory, simulate_sequence

    sim = simulate_sequence(
        Sphere(0.02),
        Trajectory(n_frames=6, approach=1, press=2, hold=2, release=1),
        sheet=Sheet(size=(0.1, 0.1)),
        spacing=0.003,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seq = analyze_sequence([f.cloud for f in sim.frames], reference="first")
    text = repr(seq)
    assert "\n" not in text and len(text) < 200
    deepest = max((f.max_depth for f in seq.frames if f.n_deformations), key=abs)
    assert text == (
        f"<SequenceAnalysis: 6 frames, onset {seq.onset}, peak {seq.peak}, release {seq.release}, "
        f"{len(seq.tracks)} track{'s' if len(seq.tracks) != 1 else ''}, "
        f"deepest {deepest * 1000:.3g} mm>"
    )
    page = seq._repr_html_()
    assert page.count("<tr><td>") == sum(1 for f in seq.frames if f.n_deformations) > 0


def test_deformation_to_dict_needs_no_argument(analysis):
    (d,) = analysis.deformations
    entry = d.to_dict()
    assert entry == analysis.to_dict()["deformations"][0]
    k = d.region.critical  # read off the cloud independently
    assert entry["critical_point"] == {
        "index": int(k),
        "xyz": analysis.cloud.points[k].tolist(),
        "curvature": float(analysis.curvature.curvature[k]),
    }
    assert entry["depth"] == {"value": d.description.depth, "unit": "m"} and d.units == "m"
    json.dumps(entry, allow_nan=False)


def test_an_analysis_locates_its_deformations_on_its_own_cloud(analysis):
    (d,) = analysis.deformations
    stale = dataclasses.replace(
        d, critical_xyz=(9.0, 9.0, 9.0), critical_curvature=-1.0, units="mm"
    )
    again = dataclasses.replace(analysis, deformations=[stale])
    assert again.deformations[0].to_dict() == d.to_dict()  # its cloud's, not the stale copy's


def test_a_deformation_made_by_hand_says_how_to_locate_it(analysis):
    (d,) = analysis.deformations
    loose = dataclasses.replace(d, critical_xyz=None, critical_curvature=None, units=None)
    with pytest.raises(
        ValueError,
        match=r"deformation 0 does not know its cloud.*located\(points, curvature, units\)",
    ):
        loose.to_dict()
    pts = analysis.cloud.points * 1000.0
    entry = loose.located(pts, analysis.curvature.curvature, "mm").to_dict()
    assert (
        entry["critical_point"]["xyz"] == pts[d.region.critical].tolist()
        and entry["depth"]["unit"] == "mm"
    )
