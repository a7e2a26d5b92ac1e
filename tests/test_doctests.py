"""The Examples sections of the docstrings run, against the installed package."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import curvskel

MODULES = sorted(m.name for m in pkgutil.walk_packages(curvskel.__path__, "curvskel."))


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    if name.startswith("curvskel.viz."):
        pytest.importorskip("matplotlib")
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples failed in {name}"


def test_examples_exist():
    # the main entry points carry a runnable example
    attempted = sum(
        doctest.testmod(importlib.import_module(n)).attempted
        for n in (
            "curvskel.core.pipeline",
            "curvskel.core.curvature",
            "curvskel.core.levels",
            "curvskel.core.neighbors",
        )
    )
    assert attempted >= 4
