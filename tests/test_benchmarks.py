"""The benchmarks' layout (they are run by hand; this only checks that they can be): every
script in ``benchmarks/{speed,accuracy,tools}/``, one results file per script named after it,
no absolute path, the scripts that import another one start, and a results file's runs are
kept apart by ``tools/results_file.py``."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
FOLDERS = ("speed", "accuracy", "tools")
#: Results files written by something other than a script of their folder.
OTHER_WRITERS = {"tools/fuzz.md": "tests/fuzz.py"}

sys.path.insert(0, str(BENCH / "tools"))
results_file = pytest.importorskip("results_file")


def _scripts() -> list[Path]:
    return sorted(p for f in FOLDERS for p in (BENCH / f).glob("*.py"))


def test_every_script_and_results_file_is_in_a_folder():
    assert sorted(p.name for p in BENCH.iterdir() if p.is_file()) == ["README.md"]
    assert {p.name for p in BENCH.iterdir() if p.is_dir() and not p.name.startswith((".", "_"))} - {
        "fuzz_failures"
    } == set(FOLDERS)


def test_one_results_file_per_script_named_after_it():
    for folder in FOLDERS:
        scripts = {p.stem for p in (BENCH / folder).glob("*.py")}
        for result in (BENCH / folder).iterdir():
            if result.suffix in (".md", ".json"):
                name = f"{folder}/{result.name}"
                assert result.stem in scripts or name in OTHER_WRITERS, (
                    f"{name}: no script {result.stem}.py"
                )
    for name, writer in OTHER_WRITERS.items():
        assert (BENCH / name).is_file() and name in (ROOT / writer).read_text()


def test_no_absolute_path_in_a_script():
    pattern = re.compile(r"""["'\s=](/work|/home|/tmp|/Users|/root|[A-Z]:\\)""")
    assert [(p.name, m[0]) for p in _scripts() for m in pattern.finditer(p.read_text())] == []


def _imports_a_sibling(path: Path) -> bool:
    siblings = {p.stem for p in path.parent.glob("*.py")} | {"results_file"}
    for node in ast.walk(ast.parse(path.read_text())):
        names = (
            [a.name for a in node.names]
            if isinstance(node, ast.Import)
            else [node.module]
            if isinstance(node, ast.ImportFrom) and not node.level
            else []
        )
        if any(n and n.split(".")[0] in siblings for n in names):
            return True
    return False


@pytest.mark.parametrize(
    "script",
    [p for p in _scripts() if _imports_a_sibling(p)],
    ids=lambda p: f"{p.parent.name}/{p.name}",
)
def test_a_script_that_imports_another_starts(script, tmp_path):
    """From another folder and with no PYTHONPATH: the script finds what it imports itself."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = subprocess.run(
        [sys.executable, str(script), "--help"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.startswith("usage:")


def test_a_run_replaces_its_own_section_and_keeps_the_others(tmp_path):
    path = tmp_path / "x.md"
    results_file.write_run(path, "default", "# run A\n\n| a | 1 |\n")
    results_file.write_run(path, "paper", "# run B\n")
    results_file.write_run(path, "default", "# run A again\n")
    assert results_file.read_runs(path) == {"default": "# run A again\n", "paper": "# run B\n"}
    assert path.read_text().splitlines()[0] == "<!-- run: default -->"


def test_a_file_without_sections_is_one_default_run(tmp_path):
    path = tmp_path / "old.md"
    path.write_text("# an earlier layout\n")
    results_file.write_run(path, "paper", "# paper\n")
    assert list(results_file.read_runs(path)) == ["default", "paper"]


def test_the_merged_results_files_hold_their_runs():
    runs = {
        name: list(results_file.read_runs(BENCH / name))
        for name in (
            "accuracy/robustness.md",
            "accuracy/evaluate_scenes.md",
            "accuracy/scene_zoo.md",
        )
    }
    assert runs == {
        "accuracy/robustness.md": ["default", "paper", "aad3e7c"],
        "accuracy/evaluate_scenes.md": ["default", "paper", "default, window auto"],
        "accuracy/scene_zoo.md": ["default", "468b573"],
    }


def test_a_script_puts_the_folder_of_every_script_it_imports_on_its_path():
    """Imports inside functions too (``--help`` does not run them): a script imported from
    another folder is found only when the importing script adds that folder to ``sys.path``."""
    where = {p.stem: p.parent.name for p in _scripts()}
    missing = []
    for path in _scripts():
        text = path.read_text()
        for node in ast.walk(ast.parse(text)):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module]
                if isinstance(node, ast.ImportFrom) and not node.level and node.module
                else []
            )
            for name in (n.split(".")[0] for n in names):
                folder = where.get(name)
                if folder and folder != path.parent.name and f'/ "{folder}"' not in text:
                    missing.append(f"{path.parent.name}/{path.name} imports {folder}/{name}.py")
    assert not missing, missing
