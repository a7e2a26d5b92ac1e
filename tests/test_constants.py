"""Tuning constants: in no package's ``__all__``, each documented by its ``#:`` comment, and
all of them on the site's one page of constants (``docs/_constants.py``), with the values the
code holds."""

from __future__ import annotations

import importlib
import pkgutil
import re
import sys
from pathlib import Path

import pytest

import curvskel

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs"))
constants = pytest.importorskip("_constants")

UPPER = re.compile(r"[A-Z][A-Z0-9_]*")


def _packages() -> list[str]:
    return ["curvskel"] + [
        f"curvskel.{m.name}"
        for m in pkgutil.iter_modules(curvskel.__path__)
        if m.ispkg and not m.name.startswith("_")
    ]


@pytest.mark.parametrize("package", _packages())
def test_no_constant_in_a_package_all(package):
    names = getattr(importlib.import_module(package), "__all__", [])
    assert [n for n in names if UPPER.fullmatch(n) and n != "__version__"] == []


def test_the_constants_taken_out_of_all_are_still_importable():
    from curvskel.contact._estimate import FIT_WINDOW, SHAPE_MISFIT
    from curvskel.io import DEFAULT_MAX_POINTS
    from curvskel.nominal import MAX_OFFSET_FRACTION, MIN_OVERLAP
    from curvskel.sequence.tracking import ONSET_PERSISTENCE, TRACK_GATE_RADII
    from curvskel.tiles._run import PLAN_POINTS, PLAN_TILES

    for value in (
        FIT_WINDOW,
        SHAPE_MISFIT,
        DEFAULT_MAX_POINTS,
        MAX_OFFSET_FRACTION,
        MIN_OVERLAP,
        ONSET_PERSISTENCE,
        TRACK_GATE_RADII,
        PLAN_POINTS,
        PLAN_TILES,
    ):
        assert constants.is_tuning_value(value)


def test_every_tuning_constant_has_its_comment():
    groups = constants.tuning_constants()
    assert len(groups) > 50
    assert [(g.module, g.names) for g in groups if not g.comment] == []


def test_the_scan_misses_no_constant():
    """Read independently of the AST grouping: every upper-case attribute a tuned module binds at
    the start of a line to a number is in one group, with the value the module holds."""
    found = {
        (g.module, n): v
        for g in constants.tuning_constants()
        for n, v in zip(g.names, g.values, strict=True)
    }
    expected = {}
    for path in constants.tuned_files():
        name = constants.module_name(path)
        module = importlib.import_module(name)
        for line in path.read_text().splitlines():
            m = re.match(r"([A-Z][A-Z0-9_]*)\s*(?::[^=]+)?=[^=]", line)
            if (
                m
                and constants.is_tuning_value(getattr(module, m[1], None))
                and f"{name}.{m[1]}" not in constants.CODES
            ):
                expected[(name, m[1])] = getattr(module, m[1])
    assert set(found) == set(expected)
    assert all(found[k] == expected[k] for k in expected)


def test_a_comment_block_documents_the_assignments_under_it():
    groups = {
        g.names: g for g in constants.tuning_constants() if g.module == "curvskel.core.describe"
    }
    pair = groups[("SLOPE_FLAT", "SLOPE_STEEP")]
    assert "SLOPE_STEEP" in pair.comment and "SLOPE_FLAT" in pair.comment


def test_the_page_lists_every_constant_with_its_value():
    page = constants.constants_page()
    for g in constants.tuning_constants():
        package = ".".join(g.module.split(".")[:2])
        where = g.module[len(package) + 1 :]
        for n, v in zip(g.names, g.values, strict=True):
            assert f"``{where + '.' if where else ''}{n}``" in page
            assert constants._value(v) in page
        assert g.comment in page
    assert "``curvskel.core``" in page and "``curvskel.tiles``" in page


def test_the_page_is_in_the_api_reference(tmp_path):
    from _generate import write_api_pages

    written = write_api_pages(tmp_path)
    assert tmp_path / "constants.rst" in written
    assert "   constants" in (tmp_path / "index.rst").read_text().splitlines()
    assert (tmp_path / "constants.rst").read_text() == constants.constants_page()
