"""The tuning constants of the analysis, read off the source, and the page that lists them.

A tuning constant is a module-level ``UPPER_CASE`` name bound to a number (or a tuple of
numbers) in a module of :data:`TUNED` (the analysis and what feeds it; the simulator's and
the figures' constants are left out). Its documentation is the ``#:`` comment block above it;
a block followed by several assignments documents them together. ``docs/conf.py`` writes the
page at every build, and ``tests/test_constants.py`` checks that every such constant has its
comment, so the page says what the code holds and cannot go stale.
"""

from __future__ import annotations

import ast
import importlib
import numbers
import re
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "curvskel"

#: The packages (and top-level modules) whose constants tune what the analysis measures or accepts.
TUNED = ("core", "sequence", "contact", "nominal", "tiles", "io", "_kernels", "_validation.py")

#: Numbers that name a code, not a tuned value (``_kernels.edgelength``'s sentinel index).
CODES = {"curvskel._kernels.edgelength.NO_POINTS"}

_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


@dataclass(frozen=True)
class ConstantGroup:
    """Constants documented by one ``#:`` comment block.

    Attributes
    ----------
    module : str
        The module that defines them (``curvskel.core.threshold``).
    names : tuple of str
    values : tuple
        Their values once the module is imported.
    comment : str
        The ``#:`` block's text, joined into one paragraph ("" when there is none).
    line : int
        The line of the first assignment.
    """

    module: str
    names: tuple
    values: tuple
    comment: str
    line: int


def is_tuning_value(value) -> bool:
    """A number (not a bool) or a non-empty tuple of numbers."""

    def number(v):
        return isinstance(v, numbers.Real) and not isinstance(v, bool)

    return (
        number(value) or isinstance(value, tuple) and bool(value) and all(number(v) for v in value)
    )


def tuned_files() -> list[Path]:
    files = []
    for entry in TUNED:
        path = SRC / entry
        files += sorted(path.rglob("*.py")) if path.is_dir() else [path]
    return files


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _assigned(node) -> list[str]:
    targets = node.targets if isinstance(node, ast.Assign) else [node.target]
    return [t.id for t in targets if isinstance(t, ast.Name) and _NAME.fullmatch(t.id)]


def _groups_of(path: Path) -> list[ConstantGroup]:
    lines = path.read_text().splitlines()
    tree = ast.parse("\n".join(lines))
    name = module_name(path)
    module = importlib.import_module(name)
    groups, current, previous_end = [], None, None
    for node in tree.body:
        if not isinstance(node, (ast.Assign, ast.AnnAssign)) or not _assigned(node):
            current = None
            continue
        names = [
            n
            for n in _assigned(node)
            if f"{name}.{n}" not in CODES and is_tuning_value(getattr(module, n, None))
        ]
        comment = []
        k = node.lineno - 2
        while k >= 0 and lines[k].lstrip().startswith("#:"):
            comment.insert(0, lines[k].lstrip()[2:].strip())
            k -= 1
        follows = current is not None and not comment and node.lineno == previous_end + 1
        previous_end = node.end_lineno
        if not names:
            current = current if follows else None
            continue
        values = tuple(getattr(module, n) for n in names)
        if follows:
            groups[-1] = ConstantGroup(
                name,
                current.names + tuple(names),
                current.values + values,
                current.comment,
                current.line,
            )
            current = groups[-1]
        else:
            current = ConstantGroup(name, tuple(names), values, " ".join(comment), node.lineno)
            groups.append(current)
    return groups


def tuning_constants() -> list[ConstantGroup]:
    """Every tuning constant of :data:`TUNED`, in module order then source order."""
    return [g for path in tuned_files() for g in _groups_of(path)]


def _number(v) -> str:
    return str(int(v)) if isinstance(v, numbers.Integral) else f"{float(v):.6g}"


def _value(v) -> str:
    return (
        f"``({', '.join(map(_number, v))}{',' if len(v) == 1 else ''})``"
        if isinstance(v, tuple)
        else f"``{_number(v)}``"
    )


def _cell(lines: list[str]) -> list[str]:
    return [f"     - {lines[0]}"] + [f"       {line}" for line in lines[1:]]


def constants_page() -> str:
    """The reStructuredText of the page: one table per package."""
    text = [
        "Tuning constants",
        "================",
        "",
        "Every number the analysis is tuned by, as the code holds it (this page is written from",
        "the source at every build). Each is importable from the module named in its section",
        "(none is in a package's ``__all__``: they are not part of the API and may change",
        "between versions); what it controls and where its value comes from is the comment the",
        "source gives it. The parameters a user chooses (``analyze(...)``'s arguments) are in",
        "the API reference; what each run used is recorded in its ``analysis.json``.",
        "",
    ]
    by_package: dict[str, list[ConstantGroup]] = {}
    for g in tuning_constants():
        by_package.setdefault(".".join(g.module.split(".")[:2]), []).append(g)
    for package, groups in by_package.items():
        text += [
            f"``{package}``",
            "-" * (len(package) + 4),
            "",
            ".. list-table::",
            "   :header-rows: 1",
            "   :widths: 30 15 55",
            "",
            "   * - Constant",
            "     - Value",
            "     - What it controls, and why this value",
        ]
        for g in groups:
            rest = g.module[len(package) + 1 :]
            where = f"{rest}." if rest else ""
            text += [f"   * - ``{where}{g.names[0]}``"] + [
                f"       | ``{where}{n}``" for n in g.names[1:]
            ]
            if len(g.names) > 1:
                text[-len(g.names)] = f"   * - | ``{where}{g.names[0]}``"
                text += _cell(["| " + _value(v) for v in g.values])
            else:
                text += _cell([_value(g.values[0])])
            text += _cell([g.comment or "(no comment)"])
        text.append("")
    return "\n".join(text) + "\n"


def write_constants_page(path: Path) -> Path:
    text = constants_page()
    if not path.exists() or path.read_text() != text:
        path.write_text(text)
    return path
