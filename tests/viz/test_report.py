"""HTML reports: self-contained, carrying the analysis' numbers, and working in a real browser.

The browser tests drive a headless Chromium over its DevTools protocol (a
small client on ``websocket-client``); they skip when no Chromium binary is
found. Set ``CURVSKEL_SCREENSHOTS=1`` to also save the screenshots into
``docs/`` (``report_screenshot.png``, ``sequence_report_screenshot.png``).
"""

from __future__ import annotations

import base64
import html.parser
import io
import json
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("matplotlib")
pytest.importorskip("plotly")

from curvskel import analyze  # noqa: E402
from curvskel.errors import OutputError  # noqa: E402
from curvskel.io.output import write_results  # noqa: E402
from curvskel.simulate import Bump, dented_sheet  # noqa: E402
from curvskel.viz.report import write_report, write_sequence_report  # noqa: E402

DOCS = Path(__file__).resolve().parents[2] / "docs"
_DEPTHS = (0.0, -0.006, -0.010)


@pytest.fixture(scope="module")
def folder(analysis, tmp_path_factory):
    out = tmp_path_factory.mktemp("result")
    write_results(analysis, out)
    return out


@pytest.fixture(scope="module")
def report(folder):
    return write_report(folder)


@pytest.fixture(scope="module")
def frames():
    """Three frames of a press: flat, 6 mm, 10 mm."""
    out = []
    for i, depth in enumerate(_DEPTHS):
        bumps = [Bump((0.0, 0.0), depth, (0.012, 0.012))] if depth else []
        out.append(
            (f"frame_{i:02d}.ply", analyze(dented_sheet(bumps, size=(0.1, 0.1), rng=10 + i).cloud))
        )
    assert [a.n_deformations for _, a in out] == [0, 1, 1]
    return out


@pytest.fixture(scope="module")
def sequence_report(frames, tmp_path_factory):
    return write_sequence_report(frames, tmp_path_factory.mktemp("seq") / "sequence.html")


class _Tags(html.parser.HTMLParser):
    """Every start tag and its attributes (script and style bodies are not parsed as tags)."""

    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))


def _tags(text):
    parser = _Tags()
    parser.feed(text)
    return parser.tags


def _payload(text) -> dict:
    m = re.search(r'<script type="application/json" id="cs-data">(.*?)</script>', text, re.S)
    return json.loads(m.group(1))


def _decode(a):
    if a["dtype"] == "q2":  # 16-bit steps of the range (sequence reports), 65535 = NaN
        q = np.frombuffer(base64.b64decode(a["b64"]), dtype="<u2")
        return np.where(q == 65535, np.nan, a["lo"] + q * a["step"])
    return np.frombuffer(base64.b64decode(a["b64"]), dtype="<" + a["dtype"])


def _section(text, name):
    m = re.search(rf'<section id="{name}">(.*?)</section>', text, re.S)
    return m.group(1)


# --- the file ----------------------------------------------------------------------------------


def test_report_goes_into_the_result_folder(folder, report):
    assert report == folder / "report.html"
    assert report.stat().st_size < 8_000_000
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_report_is_self_contained(report):
    text = report.read_text(encoding="utf-8")
    assert "<script src" not in text.lower() and "<link" not in text.lower()
    outside_scripts = re.sub(r"<script\b[^>]*>.*?</script>", "", text, flags=re.S | re.I)
    for needle in ('src="http', "src='http", 'href="http', "href='http", "url(http", "@import"):
        assert needle not in outside_scripts
    for tag, attrs in _tags(text):
        assert tag not in ("link", "iframe", "object", "embed"), tag
        if "src" in attrs:
            assert attrs["src"].startswith("data:"), (tag, attrs["src"][:40])
        if "href" in attrs:
            assert attrs["href"].startswith("#"), (tag, attrs["href"])
    assert "plotly.js v" in text  # the 3-D library is inlined, not fetched


def test_report_carries_the_summary_numbers(analysis, report):
    text = report.read_text(encoding="utf-8")
    summary = _section(text, "summary")
    d = analysis.deformations[0]
    s = d.description
    for value in (
        f"{s.depth * 1e3:.2f}",
        f"{s.area * 1e4:.2f}",
        f"{s.volume * 1e6:.2f}",
        str(d.region.indices.size),
        str(d.region.boundary_indices.size),
        str(len(s.paths)),
    ):
        assert f'<td class="num">{value}</td>' in summary, value
    for header in ("depth [mm]", "area [cm²]", "volume [cm³]"):
        assert f'<th class="num">{header}</th>' in summary
    assert "homogeneous" in summary and "dent" in summary
    th = analysis.thresholds.to_dict()
    for key in ("otsu", "noise_floor", "seed", "boundary"):
        assert f"<td>{th[key]:.3g}</td>" in summary, key
    radius = analysis.parameters["neighborhood"]["value"]
    assert f"radius {radius * 1e3:.2f} mm (automatic" in summary
    assert f"{analysis.cloud.n_valid} valid of {analysis.cloud.n_points}" in summary


def test_report_from_analysis_equals_report_from_folder(analysis, report, tmp_path):
    mine = write_report(analysis, tmp_path / "mem.html").read_text(encoding="utf-8")
    theirs = report.read_text(encoding="utf-8")
    assert _section(mine, "summary") == _section(theirs, "summary")
    assert _payload(mine)["frames"][0]["values"] == _payload(theirs)["frames"][0]["values"]


def test_report_embeds_every_figure(analysis, report):
    text = report.read_text(encoding="utf-8")
    pngs = re.findall(r'<img src="data:image/png;base64,([A-Za-z0-9+/=]+)"', text)
    # curvature + levels, histograms, deformations, one row per deformation
    assert len(pngs) == 3 + analysis.n_deformations
    from PIL import Image

    for b64 in pngs:
        img = Image.open(io.BytesIO(base64.b64decode(b64)))
        assert img.format == "PNG" and img.width >= 800
        assert np.asarray(img.convert("L")).std() > 5  # not blank


def test_view_payload_is_the_analysis(analysis, report):
    frame = _payload(report.read_text(encoding="utf-8"))["frames"][0]
    n = analysis.cloud.n_valid
    assert frame["n_shown"] == n  # 3721 < 60 000: nothing decimated
    xyz = np.column_stack([_decode(frame["points"][k]) for k in "xyz"])
    np.testing.assert_allclose(xyz, analysis.cloud.points, rtol=0, atol=1e-7)
    np.testing.assert_allclose(
        _decode(frame["values"]["curvature"]), analysis.curvature.curvature, rtol=1e-6
    )
    np.testing.assert_array_equal(_decode(frame["values"]["region"]), analysis.region)
    np.testing.assert_array_equal(_decode(frame["values"]["level"]), analysis.levels)
    (d,) = frame["deformations"]
    lines = _decode(d["paths"]["x"])
    # one trace for all paths, separated by NaN gaps
    assert np.isnan(lines).sum() == len(analysis.deformations[0].description.paths)
    np.testing.assert_allclose(
        d["critical"], analysis.cloud.points[analysis.deformations[0].critical_point]
    )
    assert set(frame["modes"]) == {"curvature", "level", "region", "height"}


def test_view_decimation_keeps_every_deformation_point(analysis, tmp_path):
    text = write_report(analysis, tmp_path / "small.html", max_points=1000).read_text(
        encoding="utf-8"
    )
    frame = _payload(text)["frames"][0]
    region = _decode(frame["values"]["region"])
    assert frame["n_shown"] == 1000
    assert np.count_nonzero(region == 0) == analysis.deformations[0].region.indices.size
    assert "1,000 of 3,721 points shown" in text


def test_report_is_written_atomically(analysis, tmp_path, monkeypatch):
    target = tmp_path / "report.html"
    target.write_text("old report")

    real_replace = os.replace

    def fail(src, dst, *args, **kwargs):
        if Path(dst) == target:  # only the report's final rename fails (a full disk)
            raise OSError(28, "No space left on device")
        return real_replace(src, dst, *args, **kwargs)

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError, match="cannot write the report .*No space left on device"):
        write_report(analysis, target)
    assert target.read_text() == "old report"
    assert [p.name for p in tmp_path.iterdir()] == ["report.html"]


def test_report_errors(analysis, tmp_path, folder):
    with pytest.raises(ValueError, match="`path` is required when `source` is an Analysis"):
        write_report(analysis)
    with pytest.raises(ValueError, match="`path` must be an .html file or an existing folder"):
        write_report(analysis, tmp_path / "report.txt")
    with pytest.raises(ValueError, match="`max_points` must be at least 1"):
        write_report(analysis, tmp_path / "r.html", max_points=0)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_report(tmp_path / "missing")
    partial = tmp_path / "partial"
    partial.mkdir()
    shutil.copy(folder / "analysis.json", partial)
    with pytest.raises(FileNotFoundError, match="has no points.npz"):
        write_report(partial)


def test_report_into_a_folder_path(analysis, tmp_path):
    assert write_report(analysis, tmp_path) == tmp_path / "report.html"


# --- sequences ---------------------------------------------------------------------------------


def test_sequence_report_has_a_slider_and_the_series(frames, sequence_report):
    text = sequence_report.read_text(encoding="utf-8")
    slider = [a for t, a in _tags(text) if t == "input" and a.get("id") == "cs-frame"]
    assert slider and slider[0]["max"] == str(len(frames) - 1)
    payload = _payload(text)
    assert [f["label"] for f in payload["frames"]] == [
        f"{i}: {lab}" for i, (lab, _) in enumerate(frames)
    ]
    summary = _section(text, "summary")
    for label, _ in frames:
        assert f"<td>{label}</td>" in summary
    deepest = abs(frames[2][1].deformations[0].description.depth)
    assert f'<td class="num">{deepest * 1e3:.2f}</td>' in summary
    assert "onset at frame 1, peak at frame 2" in summary
    panels = [a for t, a in _tags(text) if t == "div" and a.get("class") == "frame-panel"]
    assert [p["data-frame"] for p in panels] == ["0", "1", "2"]
    # it opens on the peak (the deepest frame), where something happens, not on frame 0
    assert payload["initial_frame"] == 2 and slider[0]["value"] == "2"
    assert ["hidden" in p for p in panels] == [True, True, False]
    # sequence chart + strip + one overview per frame
    assert text.count('<img src="data:image/png;base64,') == 2 + len(frames)


def test_report_escapes_user_strings(tmp_path):
    """Units, file names and field names reach the page as text, never as markup plotly or a browser reads."""
    evil = '<a href="https://evil.example/">x</a>'
    scene = dented_sheet([Bump((0.0, 0.0), -0.01, (0.012, 0.012))], size=(0.1, 0.1), rng=4)
    cloud = scene.cloud
    cloud = type(cloud)(
        points=cloud.points,
        valid=cloud.valid,
        shape=None,
        units=evil,
        source=f"{evil}.ply",
        fields={evil.replace(" ", "_"): np.zeros(cloud.n_points)},
    )
    result = analyze(cloud)
    for path in (
        write_report(result, tmp_path / "one.html"),
        write_sequence_report([(f"{evil}.ply", result), ("b", result)], tmp_path / "seq.html"),
    ):
        text = path.read_text(encoding="utf-8")
        assert '<a href="https://evil' not in text and "<a href=https://evil" not in text
        assert [t for t, a in _tags(text) if t == "a" and "evil" in a.get("href", "")] == []
        payload = _payload(text)
        assert payload["units"] == '&lt;a href="https://evil.example/"&gt;x&lt;/a&gt;'
        assert all(evil not in m["title"] for f in payload["frames"] for m in f["modes"].values())
        assert all(evil not in d["text"] for f in payload["frames"] for d in f["deformations"])
        # Shown as text in the tables
        assert "&lt;a href=&quot;https://evil.example/&quot;&gt;" in text


def test_compact_view_keeps_skeleton_and_boundary_within_budget(frames):
    from curvskel.viz._plot_data import as_view
    from curvskel.viz._report_view3d import display_indices

    v = as_view(frames[2][1])
    core = set(np.flatnonzero(v.boundary & v.valid))
    for d in v.deformations:
        core |= {int(d.critical), *(int(i) for p in d.paths for i in p.indices)}
    budget = len(core) + 50
    idx = display_indices(v, budget, strict=True)
    assert len(idx) == budget and core <= set(idx.tolist())
    assert len(display_indices(v, budget)) > budget  # not strict: every deformation point


class _Sequence:
    """Shaped like curvskel.sequence.SequenceAnalysis, as far as the report reads it."""

    onset, peak, release = 2, 2, None

    def series(self, name):
        return {
            "n_boundary": np.array([0.0, 10.0, 20.0]),
            "max_depth": np.array([0.0, 0.004, 0.009]),
            "total_area": np.array([0.0, 1e-4, 2e-4]),
        }[name]


def test_sequence_report_series_from_a_sequence_analysis(frames, tmp_path):
    text = write_sequence_report(
        frames, tmp_path / "s.html", series=_Sequence(), frame_figures=False
    ).read_text(encoding="utf-8")
    summary = _section(text, "summary")
    assert "onset at frame 2, peak at frame 2" in summary and "release" not in summary
    assert '<td class="num">9.00</td>' in summary  # max_depth 0.009 m in mm


def test_sequence_report_from_result_folders(folder, analysis, tmp_path):
    text = write_sequence_report(
        [("saved", folder), ("in memory", analysis)], tmp_path, frame_figures=False
    ).read_text(encoding="utf-8")
    frames = _payload(text)["frames"]
    assert [f["label"] for f in frames] == ["0: saved", "1: in memory"]
    assert frames[0]["values"] == frames[1]["values"]


def test_sequence_report_errors(frames, tmp_path):
    with pytest.raises(ValueError, match="`frames` is empty"):
        write_sequence_report([], tmp_path / "s.html")
    with pytest.raises(
        TypeError, match=r"`frames\[0\]` must be a \(label, Analysis or result folder\) pair"
    ):
        write_sequence_report([frames[0][1]], tmp_path / "s.html")
    with pytest.raises(
        ValueError, match=r"`series\['depth'\]` must have one value per frame \(3\); got 2"
    ):
        write_sequence_report(frames, tmp_path / "s.html", series={"depth": [0, 1]})
    with pytest.raises(ValueError, match="unknown key"):
        write_sequence_report(frames, tmp_path / "s.html", series={"speed": [0, 1, 2]})


# --- in a real browser -------------------------------------------------------------------------

_READY = "document.getElementById('cs-plot') && document.getElementById('cs-plot').getAttribute('data-ready') === '1'"


def _open(browser, path: Path):
    browser.call("Page.navigate", url=path.resolve().as_uri())
    assert browser.wait(_READY), "the 3-D view never finished drawing"
    browser.js("document.getElementById('view3d').scrollIntoView()")
    time.sleep(0.3)


def _pixels(png: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(float)


def _check_clean(browser, path: Path):
    assert browser.problems() == []
    urls = browser.requests()
    assert path.resolve().as_uri() in urls
    assert [u for u in urls if u != path.resolve().as_uri() and not u.startswith("data:")] == []


def _save(png: bytes, name: str):
    if os.environ.get("CURVSKEL_SCREENSHOTS"):
        DOCS.mkdir(exist_ok=True)
        (DOCS / name).write_bytes(png)


def test_browser_renders_the_report(browser, report, analysis):
    _open(browser, report)
    _check_clean(browser, report)
    assert browser.js("document.querySelectorAll('#cs-plot canvas').length") > 0
    names = browser.js(
        "document.getElementById('cs-plot').data.map(function (t) { return t.name; })"
    )
    d = analysis.deformations[0].description
    assert names == [
        "points",
        "boundary points",
        f"0: dent, {abs(d.depth) * 1e3:.2f} mm deep",
        "critical point 0",
    ]
    assert (
        browser.js("document.getElementById('cs-plot').data[0].x.length") == analysis.cloud.n_valid
    )
    before = _pixels(browser.screenshot("#cs-plot"))
    # a rendered scene, not a blank canvas: many colours, strong variance in the plot area
    assert before.std() > 20 and len(np.unique(before.reshape(-1, 3), axis=0)) > 200
    # switching the colouring recolours the points
    browser.js(
        "var s = document.getElementById('cs-mode'); s.value = 'region'; "
        "s.dispatchEvent(new Event('change'))"
    )
    assert browser.wait(
        _READY + " && document.getElementById('cs-plot').getAttribute('data-mode') === 'region'"
    )
    after = _pixels(browser.screenshot("#cs-plot"))
    assert np.abs(after - before).max(axis=2).__gt__(30).mean() > 0.02
    assert browser.problems() == []
    browser.js("window.scrollTo(0, 0)")
    browser.call(
        "Emulation.setDeviceMetricsOverride",
        width=1400,
        height=1900,
        deviceScaleFactor=1,
        mobile=False,
    )
    browser.js(
        "var s = document.getElementById('cs-mode'); s.value = 'curvature'; "
        "s.dispatchEvent(new Event('change'))"
    )
    assert browser.wait(
        _READY + " && document.getElementById('cs-plot').getAttribute('data-mode') === 'curvature'"
    )
    time.sleep(0.5)
    _save(browser.screenshot(), "report_screenshot.png")


def test_browser_sequence_slider_steps_through_frames(browser, sequence_report, frames):
    _open(browser, sequence_report)
    _check_clean(browser, sequence_report)
    plot = "document.getElementById('cs-plot')"
    assert browser.js(f"{plot}.getAttribute('data-frame')") == "2"  # the peak
    first = _pixels(browser.screenshot("#cs-plot"))
    assert first.std() > 20
    # a user moving the slider: focus it and press the left arrow key twice, back to the flat frame 0
    browser.js("document.getElementById('cs-frame').focus()")
    browser.key("ArrowLeft", "ArrowLeft", 37)
    assert browser.wait(_READY + f" && {plot}.getAttribute('data-frame') === '1'", timeout=30)
    assert browser.js("document.getElementById('cs-frame').value") == "1"
    assert (
        browser.js("document.getElementById('cs-frame-label').textContent") == f"1: {frames[1][0]}"
    )
    hidden = browser.js(
        "Array.from(document.querySelectorAll('.frame-panel')).map(function (p) { return p.hidden; })"
    )
    assert hidden == [True, False, True]
    browser.key("ArrowLeft", "ArrowLeft", 37)
    assert browser.wait(_READY + f" && {plot}.getAttribute('data-frame') === '0'", timeout=30)
    names = browser.js(f"{plot}.data.map(function (t) {{ return t.name; }})")
    assert not any(n.startswith("0: dent") for n in names)  # frame 0 is flat, the peak had the dent
    second = _pixels(browser.screenshot("#cs-plot"))
    assert np.abs(second - first).max(axis=2).__gt__(30).mean() > 0.005
    assert browser.problems() == []
    if os.environ.get("CURVSKEL_SCREENSHOTS"):  # the top of the page: summary, charts, 3-D view
        browser.call(
            "Emulation.setDeviceMetricsOverride",
            width=1400,
            height=2500,
            deviceScaleFactor=1,
            mobile=False,
        )
        browser.js("window.scrollTo(0, 0)")
        time.sleep(0.8)
        _save(browser.screenshot(), "sequence_report_screenshot.png")


def test_report_shows_the_displacement_and_the_lod_of_a_run_against_a_reference(tmp_path):
    """Against a reference the view gains a displacement colouring, and with M3C2 its LoD95 and
    significance; the values are the result's, in the view's length unit."""
    from curvskel.nominal import analyze_against
    from curvskel.viz._plot_style import display_units

    before = dented_sheet([], size=(0.1, 0.1), rng=5).cloud
    after = dented_sheet([Bump((0.0, 0.0), -0.006, (0.012, 0.012))], size=(0.1, 0.1), rng=6).cloud
    runs = [("nearest", ["displacement"])]
    try:
        import py4dgeo  # noqa: F401 - the m3c2 extra

        runs.append(("m3c2", ["displacement", "lod95", "significant"]))
    except ImportError:
        pass
    unit, hf = display_units("m")["length"]
    for distance, layers in runs:
        result = analyze_against(after, before, distance=distance)
        payload = _payload(
            write_report(result, tmp_path / f"{distance}.html").read_text(encoding="utf-8")
        )
        assert payload["modes"] == ["curvature", "level", "region", "height"] + layers
        frame = payload["frames"][0]
        # Nothing decimated here
        shown = np.isfinite(result.curvature.curvature) & result.cloud.valid
        assert frame["n_shown"] == result.cloud.n_valid
        np.testing.assert_allclose(
            _decode(frame["values"]["displacement"]),
            np.nan_to_num(result.displacement[shown]) * hf,
            rtol=1e-6,
            atol=1e-6,
        )
        mode = frame["modes"]["displacement"]
        assert mode["cmax"] == pytest.approx(np.nanmax(np.abs(result.displacement)) * hf, rel=1e-9)
        assert mode["title"] == f"displacement [{unit}]"
        if distance == "m3c2":
            lod = result.cloud.fields["lod95"]
            np.testing.assert_allclose(
                _decode(frame["values"]["lod95"]), np.nan_to_num(lod[shown]) * hf, rtol=1e-6
            )
            np.testing.assert_array_equal(
                _decode(frame["values"]["significant"]),
                np.nan_to_num(result.cloud.fields["significant"][shown]) > 0,
            )
    plain = _payload(
        write_report(analyze(after), tmp_path / "plain.html").read_text(encoding="utf-8")
    )
    # Nothing measured, nothing added
    assert plain["modes"] == [
        "curvature",
        "level",
        "region",
        "height",
    ]
