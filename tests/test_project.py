"""The project's own files agree with each other: versions and pins said in two places."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import curvskel

tomllib = pytest.importorskip(
    "tomllib", reason="tomllib is in the standard library from Python 3.11"
)

ROOT = Path(__file__).resolve().parents[1]


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_version_is_the_package_version_and_in_the_changelog():
    assert _pyproject()["project"]["version"] == curvskel.__version__
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## {re.escape(curvskel.__version__)} ", changelog, re.M), (
        f"CHANGELOG.md has no section for {curvskel.__version__}"
    )


def test_mypy_pinned_the_same_in_the_test_extra_and_pre_commit():
    pins = [
        r for r in _pyproject()["project"]["optional-dependencies"]["test"] if r.startswith("mypy")
    ]
    assert len(pins) == 1 and re.fullmatch(r"mypy==\d+\.\d+\.\d+", pins[0]), pins
    rev = re.search(
        r"mirrors-mypy\s*\n\s*rev:\s*v(\S+)", (ROOT / ".pre-commit-config.yaml").read_text()
    )
    assert rev is not None, "no mirrors-mypy repository in .pre-commit-config.yaml"
    assert rev.group(1) == pins[0].removeprefix("mypy==")
    assert _pyproject()["tool"]["mypy"]["files"] == ["src/curvskel"]


def test_ruff_pinned_the_same_in_the_test_extra_and_pre_commit():
    pins = [
        r for r in _pyproject()["project"]["optional-dependencies"]["test"] if r.startswith("ruff")
    ]
    assert len(pins) == 1 and re.fullmatch(r"ruff==\d+\.\d+\.\d+", pins[0]), pins
    config = (ROOT / ".pre-commit-config.yaml").read_text()
    rev = re.search(r"ruff-pre-commit\s*\n\s*rev:\s*v(\S+)", config)
    assert rev is not None, "no ruff-pre-commit repository in .pre-commit-config.yaml"
    assert rev.group(1) == pins[0].removeprefix("ruff==")


def test_blame_ignores_only_commits_of_this_history_that_change_layout_alone():
    """Each revision in .git-blame-ignore-revs is a full hash of a commit of this repository
    whose subject says it reformats; skipped outside a git checkout."""
    import shutil
    import subprocess

    revs = [
        line.strip()
        for line in (ROOT / ".git-blame-ignore-revs").read_text().splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]
    assert revs and all(re.fullmatch(r"[0-9a-f]{40}", r) for r in revs), revs
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: the revisions cannot be looked up")
    for rev in revs:
        shown = subprocess.run(
            ["git", "-C", str(ROOT), "log", "-1", "--format=%s", rev],
            capture_output=True,
            text=True,
        )
        if shown.returncode != 0:
            pytest.skip(f"{rev} is not in this clone's history (a shallow clone?)")
        assert "format" in shown.stdout.lower(), (rev, shown.stdout)
