"""The package's structure holds (issue 13): no import circle, no module over
600 lines, nothing imports the CLI or the package facade, the compiled
kernels import nothing of curvskel but each other and the shared helpers, no
module outside ``_kernels/`` compiles a function with numba, and the command
line uses the subpackages' public functions only (issue 31).

The import graph is read from the source with :mod:`ast` (every ``import``,
at module level or inside a function, so that a circle cannot hide in a
function body); run ``python tests/test_layout.py`` to print it.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "curvskel"
MAX_LINES = 600
#: What a compiled kernel may import besides the other kernels.
SHARED_HELPERS = {"curvskel._validation"}
#: Private modules of a subpackage the command line still imports, each with why (none left:
#: live/'s sinks and sources were made public in issue 31).
CLI_PRIVATE_ALLOWED: dict[tuple[str, str], str] = {}


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _resolve(name: str, is_package: bool, level: int, target: str | None) -> str:
    base = name.split(".") if is_package else name.split(".")[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([target] if target else []))


def imports(known: dict[str, Path]) -> dict[str, set[str]]:
    """Module → the curvskel modules it imports (a ``from package import sub`` is an
    edge to ``package.sub`` when ``sub`` is a module, else to ``package``)."""
    graph: dict[str, set[str]] = {}
    for name, path in known.items():
        is_package = path.name == "__init__.py"
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.split(".")[0] == "curvskel"]
                edges.update(t for t in targets)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    mod = _resolve(name, is_package, node.level, node.module)
                elif node.module and node.module.split(".")[0] == "curvskel":
                    mod = node.module
                else:
                    continue
                for alias in node.names:
                    sub = f"{mod}.{alias.name}"
                    edges.add(sub if sub in known else mod)
        edges.discard(name)
        graph[name] = {e for e in edges if e in known}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    sys.setrecursionlimit(10_000)

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    assert cycles(imports(modules())) == []


def test_nothing_imports_the_cli_or_the_facade():
    graph = imports(modules())
    # The facade itself; `python -m curvskel` runs the CLI
    entry_points = {
        "curvskel",
        "curvskel.__main__",
    }
    bad = {
        m: sorted(e & {"curvskel", "curvskel.cli"})
        for m, e in graph.items()
        if m not in entry_points
    }
    assert {m: e for m, e in bad.items() if e} == {}


def test_kernels_import_only_kernels_and_shared_helpers():
    graph = imports(modules())
    bad = {
        m: sorted(e - SHARED_HELPERS - {x for x in graph if x.startswith("curvskel._kernels")})
        for m, e in graph.items()
        if m.startswith("curvskel._kernels")
    }
    assert {m: e for m, e in bad.items() if e} == {}


#: numba's compiling decorators and functions (``numba.njit``, ``from numba import vectorize``, ...).
NUMBA_COMPILERS = {
    "jit",
    "njit",
    "generated_jit",
    "vectorize",
    "guvectorize",
    "stencil",
    "cfunc",
    "jitclass",
    "overload",
    "overload_method",
    "overload_attribute",
    "intrinsic",
    "register_jitable",
}


def _numba_names(tree: ast.AST) -> tuple[set[str], set[str]]:
    """The names a module binds to numba's modules (``numba``, ``nb``, ``numba.experimental``)
    and to its compilers (``njit``, an ``as`` alias of one)."""
    modules: set[str] = set()
    compilers: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "numba":
                    modules.add(a.asname or a.name.split(".")[0])
        elif (
            isinstance(node, ast.ImportFrom)
            and not node.level
            and node.module
            and node.module.split(".")[0] == "numba"
        ):
            for a in node.names:
                (compilers if a.name in NUMBA_COMPILERS else modules).add(a.asname or a.name)
    return modules, compilers


def _is_compiler(expr: ast.AST, modules: set[str], compilers: set[str]) -> bool:
    """Whether ``expr`` (a decorator, or the function of a call) names one of numba's compilers."""
    if isinstance(expr, ast.Call):
        expr = expr.func
    if isinstance(expr, ast.Name):
        return expr.id in compilers
    if isinstance(expr, ast.Attribute) and expr.attr in NUMBA_COMPILERS:
        root = expr.value
        while isinstance(root, ast.Attribute):
            root = root.value
        return isinstance(root, ast.Name) and root.id in modules
    return False


def numba_compiled(path: Path) -> list[str]:
    """``name:line`` of every function or class of ``path`` that numba compiles: decorated by one
    of :data:`NUMBA_COMPILERS` (bare or called with options) or passed to one (``njit(f)``)."""
    tree = ast.parse(path.read_text(), str(path))
    modules, compilers = _numba_names(tree)
    found = []
    decorators = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            decorators |= {id(d) for d in node.decorator_list}
            if any(_is_compiler(d, modules, compilers) for d in node.decorator_list):
                found.append(f"{node.name}:{node.lineno}")
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Call)
            and id(node) not in decorators
            and node.args
            and _is_compiler(node.func, modules, compilers)
        ):
            # Njit(f), njit(cache=True)(f)
            found.append(f"{ast.unparse(node.args[0])}:{node.lineno}")
    return sorted(set(found))


def test_numba_compiles_only_in_the_kernels():
    """Every numba-compiled function lives in ``curvskel._kernels`` (issue 31). Importing numba to
    configure it (``_threads``: the threading layer, the thread count) compiles nothing."""
    outside = {
        m: numba_compiled(p) for m, p in modules().items() if not m.startswith("curvskel._kernels")
    }
    assert {m: f for m, f in outside.items() if f} == {}, (
        "move the kernel into a module of curvskel/_kernels/"
    )
    inside = [
        f
        for m, p in modules().items()
        if m.startswith("curvskel._kernels")
        for f in numba_compiled(p)
    ]
    assert len(inside) > 50  # the rule reads the decorators the kernels are written with


def test_the_numba_rule_catches_a_compiled_function(tmp_path):
    cases = {
        "plain.py": "import numba\n@numba.njit(cache=True)\ndef f(x):\n    return x\n",
        "bare.py": "import numba\n@numba.njit\ndef f(x):\n    return x\n",
        "alias.py": "import numba as nb\n@nb.jit(nopython=True)\ndef f(x):\n    return x\n",
        "names.py": "from numba import guvectorize, njit as fast, stencil, vectorize\n"
        "@fast\ndef f(x):\n    return x\n@vectorize(['f8(f8)'])\ndef g(x):\n    return x\n"
        "@guvectorize(['f8[:], f8[:]'], '(n)->(n)')\ndef h(x, y):\n    y[:] = x\n"
        "@stencil\ndef s(a):\n    return a[0, 1]\n",
        "submodule.py": "import numba.experimental\n@numba.experimental.jitclass([])\nclass C:\n    pass\n",
        "called.py": "import numba\ndef f(x):\n    return x\ng = numba.njit(cache=True)(f)\nh = numba.njit(f)\n",
        "inner.py": "def outer():\n    from numba import njit\n    @njit\n    def f(x):\n        return x\n    return f\n",
        "config.py": "import numba\nnumba.config.THREADING_LAYER_PRIORITY = ['omp']\n"
        "def threads():\n    return numba.get_num_threads(), numba.threading_layer()\n"
        "def njit(f):\n    return f\n@njit\ndef g(x):\n    return x\n",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
    found = {name: numba_compiled(tmp_path / name) for name in cases}
    assert found == {
        "plain.py": ["f:3"],
        "bare.py": ["f:3"],
        "alias.py": ["f:3"],
        "names.py": ["f:3", "g:6", "h:9", "s:12"],
        "submodule.py": ["C:3"],
        "called.py": ["f:4", "f:5"],
        "inner.py": ["f:4"],
        "config.py": [],
    }


#: Module names (leading underscores aside) that two subpackages share for the same idea.
SAME_IDEA = {
    "__init__": "every package's own",
    "scene": "a scene of several surfaces: analysed (core) and generated (simulate)",
    "reference": "what a deformation is measured against: the surface (core), a sequence's frames (sequence)",
    "sequence": "a pressing sequence: simulated (simulate), its contact mechanics (contact)",
    "run": "a run into a result folder, resumable: of a sequence (sequence), of a survey's tiles (tiles)",
    "camera": "a depth camera: its files' scales and intrinsics (io), simulated (simulate)",
}


def test_no_two_modules_share_a_name_for_two_ideas():
    """``_kernels/nearest.py`` and ``core/_nearest.py`` were two ideas under one name."""
    by_name: dict[str, list[str]] = {}
    for name, path in modules().items():
        by_name.setdefault(
            path.stem.lstrip("_") if path.stem != "__init__" else "__init__", []
        ).append(name)
    shared = {n: sorted(ms) for n, ms in by_name.items() if len(ms) > 1}
    assert {n: ms for n, ms in shared.items() if n not in SAME_IDEA} == {}, (
        "rename one module (a name saying what it does), or list the name in SAME_IDEA with why"
    )
    assert set(SAME_IDEA) <= set(shared), "a name in SAME_IDEA is no longer shared: drop it"


def is_cli(module: str) -> bool:
    return module == "curvskel.cli" or module.startswith("curvskel._cli_")


def is_private_in_subpackage(module: str) -> bool:
    """``curvskel.io._atomic``, ``curvskel._kernels.graph``: private, and not a module of the
    top level (``curvskel._terminal`` is the command line's own package's)."""
    parts = module.split(".")[1:]
    return len(parts) >= 2 and any(p.startswith("_") for p in parts)


def cli_private_imports(known: dict[str, Path]) -> set[tuple[str, str]]:
    """(CLI module, what it imports) for every private module of a subpackage it imports and
    every ``_name`` it takes from a subpackage's module."""
    graph = imports(known)
    found = {
        (m, e)
        for m, edges in graph.items()
        if is_cli(m)
        for e in edges
        if is_private_in_subpackage(e)
    }
    for m in filter(is_cli, known):
        for node in ast.walk(ast.parse(known[m].read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.level
                and node.module
                and "." in node.module
            ):
                mod = _resolve(m, False, node.level, node.module)
                found |= {(m, f"{mod}.{a.name}") for a in node.names if a.name.startswith("_")}
    return found


def test_the_cli_imports_no_private_module_of_a_subpackage():
    found = cli_private_imports(modules())
    assert found - set(CLI_PRIVATE_ALLOWED) == set(), (
        "make what the CLI needs public (in the subpackage's __all__)"
    )
    assert set(CLI_PRIVATE_ALLOWED) - found == set(), (
        "an allowed private import is gone: drop it from the list"
    )


def test_the_cli_rule_catches_a_private_import(tmp_path):
    package = tmp_path / "curvskel"
    (package / "io").mkdir(parents=True)
    for name in ("__init__.py", "io/__init__.py", "io/_atomic.py", "io/output.py", "_terminal.py"):
        (package / name).write_text("")
    (package / "cli.py").write_text(
        "from .io._atomic import x\nfrom .io.output import _clean, fine\n"
        "from ._terminal import log\nfrom .io import output\n"
    )
    known = {_module_name_under(p, tmp_path): p for p in sorted(package.rglob("*.py"))}
    assert cli_private_imports(known) == {
        ("curvskel.cli", "curvskel.io._atomic"),
        ("curvskel.cli", "curvskel.io.output._clean"),
    }


def _module_name_under(path: Path, root: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def test_no_module_over_600_lines():
    sizes = {m: len(p.read_text().splitlines()) for m, p in modules().items()}
    assert {m: n for m, n in sizes.items() if n > MAX_LINES} == {}


if __name__ == "__main__":
    known = modules()
    graph = imports(known)
    for m in sorted(graph):
        print(
            f"{m} ({len(known[m].read_text().splitlines())} lines) -> {', '.join(sorted(graph[m]))}"
        )
    print("circles:", cycles(graph) or "none")
