"""Page pieces of the HTML report: style, the 3-D viewer script, tables and figures.

Everything is inlined (no external file, font or script), so the page works
offline, from a ``file://`` URL, with nothing beside it.
"""

from __future__ import annotations

import html
import json

__all__ = [
    "CSS",
    "VIEWER_JS",
    "page",
    "table",
    "key_values",
    "figure",
    "json_script",
    "inline_script",
    "esc",
    "plotly_text",
]

CSS = """
:root { --fg:#1d1d1f; --muted:#5f6368; --line:#d9d9de; --band:#f5f6f8; --accent:#1f5fa8; }
* { box-sizing: border-box; }
body { margin:0; color:var(--fg); background:#fff;
       font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,"Helvetica Neue",Arial,sans-serif; }
main { max-width:1400px; margin:0 auto; padding:18px 28px 60px; }
header { border-bottom:2px solid var(--line); margin-bottom:10px; }
h1 { font-size:26px; margin:8px 0 2px; }
h2 { font-size:20px; margin:28px 0 8px; padding-top:8px; border-top:1px solid var(--line); }
h3 { font-size:16px; margin:18px 0 6px; }
.meta { color:var(--muted); margin:0 0 10px; font-size:13px; }
.lead { font-size:16px; margin:10px 0 14px; }
nav a { margin-right:16px; color:var(--accent); text-decoration:none; font-size:14px; }
.grid { display:flex; flex-wrap:wrap; gap:18px 34px; align-items:flex-start; }
table { border-collapse:collapse; font-size:14px; margin:4px 0 10px; }
th, td { border-bottom:1px solid var(--line); padding:4px 10px; text-align:left; vertical-align:top; }
thead th { background:var(--band); font-weight:600; }
td.num, th.num { text-align:right; font-variant-numeric:tabular-nums; white-space:nowrap; }
table.kv th { font-weight:500; color:var(--muted); white-space:nowrap; }
figure { margin:14px 0 22px; }
figure img { max-width:100%; height:auto; display:block; border:1px solid var(--line); }
figcaption { color:var(--muted); font-size:13px; margin-top:4px; max-width:1000px; }
.controls { display:flex; flex-wrap:wrap; gap:10px 22px; align-items:center; padding:8px 12px;
            background:var(--band); border:1px solid var(--line); border-bottom:none; font-size:14px; }
.controls label { display:flex; gap:6px; align-items:center; }
.controls input[type=range] { width:min(520px, 50vw); }
.controls button { font:inherit; padding:2px 10px; }
#cs-plot { width:100%; height:660px; border:1px solid var(--line); }
.note { color:var(--muted); font-size:13px; }
details { margin:8px 0; }
pre { background:var(--band); padding:10px; overflow:auto; font-size:12px; max-height:420px; }
.frame-panel[hidden] { display:none; }
"""

VIEWER_JS = r"""
(function () {
  "use strict";
  var DATA = JSON.parse(document.getElementById("cs-data").textContent);
  var plot = document.getElementById("cs-plot");
  var cache = {};
  var TYPES = {f4: Float32Array, f8: Float64Array, i2: Int16Array, i1: Int8Array};
  function decode(a) {
    if (!a) { return null; }
    if (a._arr) { return a._arr; }
    var bin = atob(a.b64), n = bin.length, bytes = new Uint8Array(n);
    for (var i = 0; i < n; i++) { bytes[i] = bin.charCodeAt(i); }
    if (a.dtype === "q2") {  // 16-bit steps of the range, 65535 = NaN
      var q = new Uint16Array(bytes.buffer), out = new Float64Array(q.length);
      for (var j = 0; j < q.length; j++) { out[j] = q[j] === 65535 ? NaN : a.lo + q[j] * a.step; }
      a._arr = out;
    } else {
      a._arr = new TYPES[a.dtype](bytes.buffer);
    }
    return a._arr;
  }
  function xyz(o) { return {x: decode(o.x), y: decode(o.y), z: decode(o.z)}; }
  var state = {frame: 0, mode: DATA.default_mode, exag: DATA.exaggeration.default};
  var units = DATA.units;
  var hoverXYZ = "x %{x:.4g} " + units + "<br>y %{y:.4g} " + units + "<br>z %{z:.4g} " + units + "<br>";

  function traces() {
    var f = DATA.frames[state.frame], m = f.modes[state.mode], p = xyz(f.points);
    var bar = {title: {text: m.title, side: "right"}, len: 0.75, thickness: 16};
    if (m.tickvals) { bar.tickvals = m.tickvals; bar.ticktext = m.ticktext; }
    var t = [{type: "scatter3d", mode: "markers", name: "points", showlegend: false,
      x: p.x, y: p.y, z: p.z,
      marker: {size: f.marker_size, color: decode(f.values[m.key]), colorscale: m.colorscale,
               cmin: m.cmin, cmax: m.cmax, showscale: true, colorbar: bar},
      hovertemplate: hoverXYZ + m.hover + "<extra></extra>"}];
    if (f.undefined) {
      var u = xyz(f.undefined);
      t.push({type: "scatter3d", mode: "markers", name: "undefined curvature", x: u.x, y: u.y, z: u.z,
              marker: {size: f.marker_size, color: "#ff00ff"}, hoverinfo: "skip"});
    }
    if (f.boundary) {
      var b = xyz(f.boundary);
      t.push({type: "scatter3d", mode: "markers", name: "boundary points", x: b.x, y: b.y, z: b.z,
              marker: {size: 2.2, color: "#111111"}, hoverinfo: "skip"});
    }
    f.deformations.forEach(function (d) {
      var s = xyz(d.paths), group = "deformation " + d.id;
      t.push({type: "scatter3d", mode: "lines", name: d.text, legendgroup: group, x: s.x, y: s.y, z: s.z,
              line: {color: "#e8112d", width: 5}, connectgaps: false, hoverinfo: "skip"});
      t.push({type: "scatter3d", mode: "markers", name: "critical point " + d.id, legendgroup: group,
              showlegend: false, x: [d.critical[0]], y: [d.critical[1]], z: [d.critical[2]],
              marker: {size: 7, symbol: "diamond", color: "#ffd400", line: {color: "#000000", width: 1}},
              hovertemplate: "critical point of " + d.text + "<extra></extra>"});
    });
    return t;
  }

  function layout() {
    var r = DATA.ranges, span = r.map(function (a) { return a[1] - a[0]; });
    var k = DATA.exaggeration.axis;
    if (k !== null) { span[k] = span[k] * state.exag; }
    var big = Math.max(span[0], span[1], span[2]);
    var axis = function (i) {
      return {title: {text: DATA.axes[i] + (i === k && state.exag > 1 ? " (×" + state.exag + ")" : "")},
              range: r[i], backgroundcolor: "#f7f7f9", showbackground: true};
    };
    return {uirevision: "keep", margin: {l: 0, r: 0, t: 8, b: 0}, paper_bgcolor: "#ffffff",
            legend: {x: 0.01, y: 0.98, bgcolor: "rgba(255,255,255,0.75)"},
            scene: {aspectmode: "manual",
                    aspectratio: {x: span[0] / big, y: span[1] / big, z: span[2] / big},
                    xaxis: axis(0), yaxis: axis(1), zaxis: axis(2), camera: DATA.camera}};
  }

  var CONFIG = {responsive: true, displaylogo: false, scrollZoom: true,
                modeBarButtonsToRemove: ["sendDataToCloud"]};
  var drawing = Promise.resolve();
  function draw() {
    drawing = drawing.then(function () {
      plot.removeAttribute("data-ready");
      return Plotly.react(plot, traces(), layout(), CONFIG);
    }).then(function () {
      plot.setAttribute("data-frame", String(state.frame));
      plot.setAttribute("data-mode", state.mode);
      plot.setAttribute("data-ready", "1");
    });
    return drawing;
  }

  function byId(id) { return document.getElementById(id); }
  var modeSel = byId("cs-mode"), exagSel = byId("cs-exag"), slider = byId("cs-frame");
  modeSel.value = state.mode;
  modeSel.addEventListener("change", function () { state.mode = modeSel.value; draw(); });
  if (exagSel) {
    exagSel.value = String(state.exag);
    exagSel.addEventListener("change", function () { state.exag = Number(exagSel.value); draw(); });
  }
  function showFrame(i) {
    i = Math.max(0, Math.min(DATA.frames.length - 1, i));
    state.frame = i;
    if (slider) { slider.value = String(i); }
    var lab = byId("cs-frame-label");
    if (lab) { lab.textContent = DATA.frames[i].label; }
    var panels = document.querySelectorAll(".frame-panel");
    for (var j = 0; j < panels.length; j++) {
      panels[j].hidden = panels[j].getAttribute("data-frame") !== String(i);
    }
    return draw();
  }
  if (slider) {
    slider.addEventListener("input", function () { showFrame(Number(slider.value)); });
    byId("cs-prev").addEventListener("click", function () { showFrame(state.frame - 1); });
    byId("cs-next").addEventListener("click", function () { showFrame(state.frame + 1); });
    var timer = null, play = byId("cs-play");
    play.addEventListener("click", function () {
      if (timer) { clearInterval(timer); timer = null; play.textContent = "play"; return; }
      if (state.frame >= DATA.frames.length - 1) { showFrame(0); }
      play.textContent = "pause";
      timer = setInterval(function () {
        if (state.frame >= DATA.frames.length - 1) {
          clearInterval(timer); timer = null; play.textContent = "play"; return;
        }
        showFrame(state.frame + 1);
      }, 800);
    });
  }
  window.curvskelView = {showFrame: showFrame, state: state, draw: draw};
  showFrame(DATA.initial_frame || 0);
})();
"""


def esc(text) -> str:
    return html.escape(str(text), quote=True)


def plotly_text(text) -> str:
    """A user string (units, names) for a plotly title, legend or hover text, shown as written.

    Plotly reads ``<a href>``, ``<b>``, ``<br>`` ... in those strings as
    markup and decodes ``&lt;`` ``&gt;`` ``&amp;`` (not ``&quot;``), so the
    three are escaped and nothing the user wrote becomes a link or a tag.
    """
    return html.escape(str(text), quote=False)


def table(headers, rows, *, numeric=(), cls: str = "") -> str:
    """An HTML table; ``numeric`` lists the column positions to right-align."""

    def cell(tag, i, value):
        c = ' class="num"' if i in numeric else ""
        return f"<{tag}{c}>{esc(value)}</{tag}>"

    head = "".join(cell("th", i, h) for i, h in enumerate(headers))
    body = "".join(
        "<tr>" + "".join(cell("td", i, v) for i, v in enumerate(r)) + "</tr>" for r in rows
    )
    c = f' class="{cls}"' if cls else ""
    return f"<table{c}><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def key_values(rows) -> str:
    """A two-column table of (name, value) rows."""
    body = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>'


def figure(png_b64: str, caption: str, alt: str) -> str:
    return (
        f'<figure><img src="data:image/png;base64,{png_b64}" alt="{esc(alt)}">'
        f"<figcaption>{esc(caption)}</figcaption></figure>"
    )


def json_script(element_id: str, payload) -> str:
    """Data for the page script; ``</`` is escaped so the JSON cannot end the script element."""
    text = json.dumps(payload, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return f'<script type="application/json" id="{element_id}">{text}</script>'


def inline_script(code: str) -> str:
    if "</script" in code.lower():
        code = code.replace("</script", "<\\/script").replace("</SCRIPT", "<\\/SCRIPT")
    return f"<script>{code}</script>"


def page(title: str, body: str, scripts: str) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{esc(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n{body}\n</main>\n"
        f"{scripts}\n</body>\n</html>\n"
    )
