"""The documentation site, opened in a headless browser: its index and one gallery page render.

The site is the one ``.ci/run`` builds (``python -m sphinx -W -b html docs docs/_build/html``),
given by ``CURVSKEL_DOCS_HTML=<folder>``; a folder named there that holds no built site fails
the test. Without the variable the site is built here, into a temporary folder, with the
same command (warnings as errors; about a minute and a half: the gallery's examples run), and
the test skips only when Sphinx or the browser is not installed (``pip install '.[docs]'``,
``apt-get install chromium``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    given = os.environ.get("CURVSKEL_DOCS_HTML")
    if given:
        html = Path(given)
        assert (html / "index.html").is_file(), (
            f"CURVSKEL_DOCS_HTML={given} holds no built site (no index.html)"
        )
        return html
    for module in ("sphinx", "pydata_sphinx_theme", "numpydoc", "myst_parser", "sphinx_gallery"):
        pytest.importorskip(
            module, reason="building the site needs the docs extra: pip install '.[docs]'"
        )
    html = tmp_path_factory.mktemp("site") / "html"
    doctrees = html.parent / "doctrees"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "-q",
            "-b",
            "html",
            "-d",
            str(doctrees),
            str(ROOT / "docs"),
            str(html),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, MPLBACKEND="Agg"),
    )
    assert run.returncode == 0, f"the site did not build:\n{run.stderr[-4000:]}"
    return html


def _open(browser, page: Path):
    assert page.is_file(), f"{page} was not built"
    browser.call("Page.navigate", url=page.resolve().as_uri())
    assert browser.wait("document.readyState === 'complete'"), f"{page.name} never finished loading"
    time.sleep(0.2)


def _images(browser, pattern: str) -> list[dict]:
    """The page's images whose src contains ``pattern``: their src and natural size (0 = not loaded)."""
    return browser.js(f"""Array.from(document.images).filter(i => i.src.includes({pattern!r}))
        .map(i => ({{src: i.src, width: i.naturalWidth, height: i.naturalHeight, complete: i.complete}}))""")


def _problems(browser) -> list[str]:
    # a page opened from file:// may not fetch what the theme asks for over http (a version
    # switcher, none here); anything else the console reports as an error is a problem
    return [
        p for p in browser.problems() if "file://" not in p or "Failed to load resource" not in p
    ]


def test_index_renders(site, browser):
    _open(browser, site / "index.html")
    assert browser.js("document.title").startswith("curvskel")
    assert (
        browser.js("document.querySelector('article h1').textContent")
        .strip()
        .startswith("curvskel")
    )
    # the theme's navigation bar links the parts of the site
    nav = browser.js(
        "Array.from(document.querySelectorAll('nav a')).map(a => a.textContent.trim())"
    )
    for part in (
        "Getting started",
        "User guide",
        "Gallery",
        "Explanation",
        "Benchmarks",
        "Developer guide",
        "API reference",
    ):
        assert part in nav, f"{part!r} missing from the navigation: {nav}"
    (shot,) = _images(browser, "report_screenshot.png")
    assert shot["complete"] and shot["width"] > 600 and shot["height"] > 300, shot
    assert browser.js("getComputedStyle(document.body).fontFamily") != ""  # the theme's CSS applied
    assert browser.js("document.querySelectorAll('link[rel=stylesheet]').length") >= 1
    assert _problems(browser) == []


def test_gallery_page_renders(site, browser):
    _open(browser, site / "gallery" / "plot_01_dented_sheet.html")
    assert (
        browser.js("document.querySelector('article h1').textContent")
        .strip()
        .startswith("A dented sheet")
    )
    figures = _images(browser, "sphx_glr_plot_01_dented_sheet_001")
    assert figures, "the example's figure is not on its page"
    assert all(f["complete"] and f["width"] > 400 and f["height"] > 100 for f in figures), figures
    # the example ran: its printed output is on the page, with the depths it measured
    output = browser.js(
        "Array.from(document.querySelectorAll('.sphx-glr-script-out')).map(e => e.textContent).join('')"
    )
    assert "dent: depth -9.9" in output and "(true -10.00 mm)" in output, output[:500]
    assert _problems(browser) == []
