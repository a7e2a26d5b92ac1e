"""Start-up: `curvskel analyze` on a 10 000-point file from a new process (run by hand).

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/speed/bench_startup.py [--repeat 9] [--out benchmarks/speed/bench_startup.md]
        [--stages] [--against [NAME=]SRC] [--against-without-bytecode [NAME=]SRC]

Writes a seeded 10 201-point sheet (``dented_sheet``, 0.2 x 0.2 m at 2 mm) as
XYZ, runs the command once to fill numba's cache (the first run after an
install compiles), then ``--repeat`` times in fresh processes, and reports the
median wall time of the whole command (interpreter start, imports, reading,
analysis, writing the result files), of ``curvskel --version`` and
``curvskel --help``, of ``import curvskel.cli`` alone, and the floor any
command that runs one cached numba function pays here (``import numba`` and
loading numba's target, which imports ``scipy.linalg``). The kinds of run are
interleaved (one of each, then again) so that a shared machine's load hits
them alike; the 1-minute load average before and after is recorded.

The commands run with Python's bytecode written and read as an installed
package has it (``PYTHONDONTWRITEBYTECODE`` is dropped from their
environment, so the first run writes ``__pycache__/*.pyc`` beside the
sources): without it every run compiles again the ~55 curvskel modules an analysis imports.
``--against [NAME=]SRC`` (repeatable) runs another checkout's code (``SRC``: its
``src`` folder) in the same rounds, ``--against-without-bytecode SRC`` the same with
``PYTHONDONTWRITEBYTECODE=1`` (``SRC`` must hold no ``.pyc``: the condition of a
checkout used with that variable set), for a before/after under the same load.
``--stages`` also times, in ``--repeat`` more new processes, where one
analysis's start-up goes (imports, numba's first call, reading, the first
and a second analysis, the outline's ``scipy.spatial``, writing).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(Path(__file__).resolve().parent))


def _wall(cmd, env=None) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env)
    return time.perf_counter() - t


def _line(label, times) -> str:
    return f"| {label} | {statistics.median(times):.2f} | {min(times):.2f}–{max(times):.2f} |"


#: ``curvskel`` as its console script runs it, for another checkout's code (``--against``).
_CONSOLE = "import sys; from curvskel.cli import console; sys.exit(console())"


def _named(arg: str) -> tuple[str, Path]:
    """``NAME=SRC`` or ``SRC`` (named by its path) of ``--against``."""
    name, _, src = arg.rpartition("=")
    return (name or f"the code in {src}"), Path(src).resolve()


def _ratio(ours, theirs) -> str:
    """Median of ours over median of theirs."""
    return f"{statistics.median(ours) / statistics.median(theirs):.2f}"


#: One analysis's start-up in steps, in a new process (``--stages``): prints a JSON dict of
#: seconds per step, in order, and the cached numba specialisations the analysis loaded.
_STAGES = """\
import gc, json, sys, time
collector = [0.0, 0.0]
def timed(phase, info):  # time spent in the cycle collector
    if phase == "start":
        collector[1] = time.perf_counter()
    else:
        collector[0] += time.perf_counter() - collector[1]
gc.callbacks.append(timed)
gc.disable()  # as curvskel's console script does (cli._freeze_imports)
t = [time.perf_counter()]
def step():
    t.append(time.perf_counter())
    return t[-1] - t[-2]
out = {}
import numpy as np
out["import numpy"] = step()
import numba
out["import numba"] = step()
import curvskel.cli, curvskel.core.outline, curvskel.core.pipeline, curvskel.io, curvskel.io.output
gc.freeze()
gc.enable()
out["import curvskel (cli, io, core.pipeline, io.output, core.outline)"] = step()
@numba.njit(cache=True)
def f(a):
    return a.sum()
f(np.ones(3))
out["numba's first call of a cached function (its target; scipy.linalg)"] = step()
from pathlib import Path
cloud = curvskel.io.read_cloud(Path(sys.argv[1]))
out["read the XYZ file"] = step()
result = curvskel.core.pipeline.analyze(cloud)
out["analyze(): first call (loads the cached kernels)"] = step()
curvskel.core.pipeline.analyze(cloud)
out["analyze(): a second call (the computation alone)"] = step()
import scipy.spatial
out["import scipy.spatial (the outline's Delaunay and kd-tree)"] = step()
curvskel.io.output.write_result_files(result, Path(sys.argv[2]), las=False, outlines=True)
out["write the five result files (outlines traced)"] = step()
loaded = set()
for name, mod in list(sys.modules.items()):
    if name.startswith("curvskel"):
        for obj in vars(mod).values():
            if isinstance(obj, numba.core.registry.CPUDispatcher) and obj.stats.cache_hits:
                loaded |= {(obj.py_func.__module__, obj.__name__, str(sig)) for sig in obj.stats.cache_hits}
print(json.dumps({"steps": out, "loaded": len(loaded), "collector": collector[0]}))
"""


def _stages(tmp: Path, cloud: Path, env: dict, repeat: int) -> list[str]:
    """The table of ``_STAGES``'s steps: medians over ``repeat`` new processes."""
    import json

    script = tmp / "stages.py"
    script.write_text(_STAGES, encoding="utf-8")
    runs = []
    for i in range(repeat + 1):  # the first fills the cache of the script's own function
        folder = tmp / f"s{i}"
        folder.mkdir()
        done = subprocess.run(
            [sys.executable, str(script), str(cloud), str(folder)],
            check=True,
            capture_output=True,
            text=True,
            env=env,
        )
        runs.append(json.loads(done.stdout.splitlines()[-1]))
    runs = runs[1:]
    lines = ["| step | median s | min–max s |", "|---|---:|---:|"]
    for key in runs[0]["steps"]:
        lines.append(_line(key, [r["steps"][key] for r in runs]))
    lines.append(_line("sum of the steps", [sum(r["steps"].values()) for r in runs]))
    lines.append(
        _line("of which in Python's cycle collector (all steps)", [r["collector"] for r in runs])
    )
    lines += [
        "",
        f"The analysis loaded {runs[0]['loaded']} cached numba specialisations of curvskel's "
        "kernels (its first call less its second is what loading them costs). The imports run with "
        "the cycle collector off and are then frozen out of its passes, as in the console script.",
    ]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=9)
    ap.add_argument("--out", default=str(Path(__file__).with_name("bench_startup.md")))
    ap.add_argument(
        "--stages", action="store_true", help="also time one analysis's start-up step by step"
    )
    ap.add_argument(
        "--against",
        action="append",
        default=[],
        metavar="[NAME=]SRC",
        help="also run `analyze` from this checkout's src folder, in the same rounds",
    )
    ap.add_argument(
        "--against-without-bytecode",
        action="append",
        default=[],
        metavar="[NAME=]SRC",
        help="the same, with PYTHONDONTWRITEBYTECODE=1 (SRC must hold no .pyc)",
    )
    args = ap.parse_args()
    peers = [(*_named(src), True) for src in args.against] + [
        (*_named(src), False) for src in args.against_without_bytecode
    ]
    for _, src, bytecode in peers:
        if not (src / "curvskel" / "cli.py").exists():
            ap.error(f"{src} holds no curvskel package (give a checkout's src folder)")
        if not bytecode and next(src.rglob("*.pyc"), None) is not None:
            ap.error(
                f"{src} holds .pyc files: --against-without-bytecode needs a tree without them"
            )
    # bytecode written and read, as an installed package has it
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    import numpy as np
    from bench_analyze import machine_info

    from curvskel.simulate import dented_sheet

    start = datetime.now(timezone.utc)
    with tempfile.TemporaryDirectory() as tmp:
        cloud = Path(tmp) / "sheet.xyz"
        np.savetxt(cloud, dented_sheet(size=(0.2, 0.2), spacing=0.002, rng=1).cloud.points)
        # the console script installed beside this interpreter (else the one on PATH)
        exe = str(Path(sys.executable).with_name("curvskel"))
        if not Path(exe).exists():
            exe = shutil.which("curvskel") or "curvskel"
        cmd = [exe, "analyze", str(cloud), "--out", str(Path(tmp) / "r0"), "--quiet"]
        first = _wall(cmd, env)
        floor_py = Path(tmp) / "floor.py"
        floor_py.write_text(
            "import numba, numpy as np\n@numba.njit(cache=True)\ndef f(a):\n    return a.sum()\n"
            "f(np.ones(3))\n",
            encoding="utf-8",
        )
        _wall([sys.executable, str(floor_py)], env)  # fills its cache
        # the same with the collector off during the imports, then frozen (cli._freeze_imports)
        frozen_py = Path(tmp) / "floor_frozen.py"
        frozen_py.write_text(
            "import gc\ngc.disable()\nimport numba, numpy as np\ngc.freeze()\ngc.enable()\n"
            "@numba.njit(cache=True)\ndef f(a):\n    return a.sum()\nf(np.ones(3))\n",
            encoding="utf-8",
        )
        _wall([sys.executable, str(frozen_py)], env)
        peer_cmds = {}
        for name, src, bytecode in peers:
            peer_env = (
                {**env, "PYTHONPATH": str(src)}
                if bytecode
                else {**env, "PYTHONPATH": str(src), "PYTHONDONTWRITEBYTECODE": "1"}
            )
            label = f"`analyze`, {name}" + ("" if bytecode else ", no bytecode")
            peer_cmds[label] = (
                peer_env,
                [sys.executable, "-c", _CONSOLE, "analyze", str(cloud), "--quiet"],
            )
            # Fills its cache
            _wall(peer_cmds[label][1] + ["--out", str(Path(tmp) / "p0")], peer_env)
        load_before = os.getloadavg()[0]
        kinds = {
            "analyze": [],
            "version": [],
            "help": [],
            "import": [],
            "floor": [],
            "frozen": [],
            **{k: [] for k in peer_cmds},
        }
        for i in range(args.repeat):
            kinds["analyze"].append(
                _wall(
                    [exe, "analyze", str(cloud), "--out", str(Path(tmp) / f"r{i + 1}"), "--quiet"],
                    env,
                )
            )
            kinds["version"].append(_wall([exe, "--version"], env))
            kinds["help"].append(_wall([exe, "--help"], env))
            kinds["import"].append(_wall([sys.executable, "-c", "import curvskel.cli"], env))
            kinds["floor"].append(_wall([sys.executable, str(floor_py)], env))
            kinds["frozen"].append(_wall([sys.executable, str(frozen_py)], env))
            for label, (peer_env, peer_cmd) in peer_cmds.items():
                kinds[label].append(
                    _wall(
                        peer_cmd + ["--out", str(Path(tmp) / f"p{len(kinds[label]) + 1}")], peer_env
                    )
                )
        load_after = os.getloadavg()[0]
        stages = _stages(Path(tmp), cloud, env, args.repeat) if args.stages else []
        load_stages = os.getloadavg()[0]
        n_points = sum(1 for _ in cloud.open())
    info = machine_info()
    lines = [
        "# curvskel: start-up",
        "",
        f"Written by `benchmarks/speed/bench_startup.py --repeat {args.repeat}`, started {start:%Y-%m-%d %H:%M} UTC. "
        f"Machine: {info['cpu']}, {info['usable_cores']} usable cores; Python {info['python']}, "
        f"numba {info['versions']['numba']}; `NUMBA_CACHE_DIR` "
        f"{os.environ.get('NUMBA_CACHE_DIR', 'unset (caches beside the sources)')}: run with an empty one "
        "to see the first run's compilation.",
        "",
        f"`curvskel analyze sheet.xyz --out DIR --quiet` on a {n_points:,}-point XYZ file, each run a new "
        "process (interpreter start, imports, reading, analysis, the result files).",
        "",
        "| run | median s | min–max s |",
        "|---|---:|---:|",
        f"| first run (fills numba's cache in this environment; compiles if empty) | {first:.2f} | — |",
        _line(f"later runs, cache warm (x{args.repeat})", kinds["analyze"]),
        _line(f"`curvskel --version` (x{args.repeat})", kinds["version"]),
        _line(f"`curvskel --help` (x{args.repeat})", kinds["help"]),
        _line(f'`python -c "import curvskel.cli"` (x{args.repeat})', kinds["import"]),
        _line(
            f"floor: a script calling one cached numba function (x{args.repeat})", kinds["floor"]
        ),
        _line(
            f"the same, its imports under a disabled then frozen collector, as `curvskel` does (x{args.repeat})",
            kinds["frozen"],
        ),
        *[
            _line(
                f"{label} (x{args.repeat}; this code's median / its: {_ratio(kinds['analyze'], kinds[label])})",
                kinds[label],
            )
            for label in peer_cmds
        ],
        "",
        f"1-minute load average {load_before:.2f} before the timed runs, {load_after:.2f} after "
        f"(this machine's {info['usable_cores']} cores are shared with other jobs). Bytecode written and "
        "read (`PYTHONDONTWRITEBYTECODE` dropped from the commands' environment), as an installed package has it.",
    ]
    if stages:
        lines += [
            "",
            f"Where one analysis's start-up goes (`--stages`: each step timed inside a new process, "
            f"x{args.repeat}, after the runs above; load average {load_stages:.2f} after them):",
            "",
        ] + stages
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
