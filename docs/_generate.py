"""Write the API reference pages (``docs/api/*.rst``) from the packages' ``__all__``.

Run by ``conf.py`` at every build, so the reference lists exactly what the code
exports: the top level's names, each public subpackage's ``__all__``, and for
``curvskel.core`` and ``curvskel.viz`` (which export nothing themselves) the
public functions and classes of each public module. A name the top level
exports is documented there only, so that a short cross-reference has one target
(in a subpackage's page, a class only: Sphinx describes a class under its
canonical name too, which two pages cannot both do; a function keeps its entry).
The tuning constants, which no ``__all__`` lists, get one page of their own
(:mod:`_constants`).
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from pathlib import Path

from _constants import write_constants_page

SUBPACKAGES = {
    "io": "Reading clouds, depth images, bags and surveys; writing results",
    "sequence": "Frames over time, many inputs, scores against ground truth",
    "live": "In the robot's loop: the monitor, live sources and sinks",
    "nominal": "Inspection against a reference mesh or scan",
    "tiles": "One survey in tiles",
    "contact": "Contact mechanics from a measured dent",
    "simulate": "Scenes with ground truth",
}
MODULE_PACKAGES = {
    "core": "The pipeline's stages, one module each",
    "viz": "Figures and HTML reports",
}


def _documentable(obj) -> bool:
    return (
        inspect.isclass(obj)
        or inspect.isfunction(obj)
        or callable(obj)
        and hasattr(obj, "__wrapped__")
    )


def _section(title: str, module: str, names: list[str], level: str = "-") -> str:
    lines = [
        title,
        level * len(title),
        "",
        f".. currentmodule:: {module}",
        "",
        ".. autosummary::",
        "   :toctree: generated/",
        "",
    ]
    lines += [f"   {n}" for n in names]
    return "\n".join(lines) + "\n\n"


def _public(module_name: str) -> list[str]:
    module = importlib.import_module(module_name)
    names = getattr(module, "__all__", None)
    if names is None:
        names = [
            n
            for n, v in vars(module).items()
            if not n.startswith("_") and getattr(v, "__module__", None) == module_name
        ]
    return [n for n in names if _documentable(getattr(module, n, None))]


def _top_level() -> list[str]:
    import curvskel

    return [
        n for n in curvskel.__all__ if n != "__version__" and _documentable(getattr(curvskel, n))
    ]


def write_api_pages(out: Path) -> list[Path]:
    """Write ``index.rst`` and one page per package into *out*; return the pages."""
    out.mkdir(parents=True, exist_ok=True)
    top = _top_level()
    pages = {
        "curvskel": "The top level\n=============\n\n"
        "Everything a typical analysis needs, as ``curvskel.<name>`` "
        "(each name is imported on first use).\n\n" + _section("Names", "curvskel", top)
    }
    for sub, title in SUBPACKAGES.items():
        module = f"curvskel.{sub}"
        doc = f"``{module}``: {title}\n" + "=" * (len(module) + len(title) + 6) + "\n\n"
        doc += f".. automodule:: {module}\n   :no-members:\n\n"
        package = importlib.import_module(module)
        names = [
            n for n in _public(module) if not (n in top and inspect.isclass(getattr(package, n)))
        ]
        pages[sub] = doc + _section("Names", module, names)
    for sub, title in MODULE_PACKAGES.items():
        package = importlib.import_module(f"curvskel.{sub}")
        doc = f"``curvskel.{sub}``: {title}\n" + "=" * (len(sub) + len(title) + 15) + "\n\n"
        doc += f".. automodule:: curvskel.{sub}\n   :no-members:\n\n"
        for info in sorted(pkgutil.iter_modules(package.__path__), key=lambda i: i.name):
            if info.name.startswith("_"):
                continue
            name = f"curvskel.{sub}.{info.name}"
            names = [n for n in _public(name) if n not in top]
            if names:
                doc += _section(f"``{name}``", name, names)
        pages[sub] = doc
    index = (
        [
            "API reference",
            "=============",
            "",
            "Generated from the docstrings at every build.",
            "",
            ".. toctree::",
            "   :maxdepth: 1",
            "",
        ]
        + [f"   {p}" for p in pages]
        + ["   constants"]
    )
    written = []
    for name, text in {"index": "\n".join(index) + "\n", **pages}.items():
        path = out / f"{name}.rst"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        written.append(path)
    written.append(write_constants_page(out / "constants.rst"))
    return written


def write_benchmark_pages(benchmarks: Path, out: Path) -> list[Path]:
    """One page per results file ``benchmarks/**/*.md``, which includes it as it is.

    The results files stay where the scripts write them (with the machine and
    date of their run); the site shows their current text. A page is named by the
    file's path under ``benchmarks/`` (``speed/bench_analyze.md`` -> ``speed_bench_analyze``),
    and pages of files that no longer exist are removed.
    """
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for source in sorted(benchmarks.rglob("*.md")):
        relative = source.relative_to(benchmarks)
        name = "_".join(relative.with_suffix("").parts)
        path = out / f"{name}.md"
        back = Path(*[".."] * len(path.relative_to(benchmarks.parent).parent.parts))
        text = f"```{{include}} {(back / source.relative_to(benchmarks.parent)).as_posix()}\n```\n"
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        written.append(path)
    for stale in set(out.glob("*.md")) - set(written):
        stale.unlink()
    return written
