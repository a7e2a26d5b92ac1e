"""What the extensions buy: the paper mode against the default, from the benchmarks' outputs (run by hand).

    python benchmarks/accuracy/robustness.py --json rob_default.json
    python benchmarks/accuracy/robustness.py --method paper --json rob_paper.json
    python benchmarks/accuracy/evaluate_scenes.py                  # run "default" of evaluate_scenes.md
    python benchmarks/accuracy/evaluate_scenes.py --method paper   # its run "paper"
    python benchmarks/accuracy/potholes.py > potholes.txt
    python benchmarks/accuracy/paper_vs_default.py rob_default.json rob_paper.json \
        benchmarks/accuracy/evaluate_scenes.md potholes.txt

prints the README's table: per suite and method, the count (scenes with the right number
of deformations; false positives), IoU, depth error and onset error.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from results_file import read_runs  # noqa: E402


def zoo(path):
    rows = json.load(open(path))["scenes"]
    right = sum(r["n_found"] == r["n_true"] for r in rows)
    fp = sum(len(r["false_positives"]) for r in rows)
    ious = [i for r in rows for i in r["iou"]]
    errs = [abs(e) for r in rows for e in r["depth_error"] if e is not None]
    passed = sum(r["passed"] for r in rows)
    return (
        f"right count {right}/{len(rows)}, {fp} false positives; passed {passed}/{len(rows)}",
        f"{np.mean(ious):.2f}",
        f"{100 * np.median(errs):.1f} % (median)",
        "–",
    )


def _cells(text):
    rows = []
    for line in text.splitlines():
        if line.startswith("| ") and not line.startswith("| indenter") and "---" not in line:
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def _num(text):
    m = re.match(r"^[+-]?\d+(\.\d+)?", text.replace("%", ""))
    return None if m is None else float(m.group(0))


def scenes(path, run):
    rows = _cells(read_runs(path)[run])
    col = {
        name: i
        for i, name in enumerate(
            [
                "indenter",
                "sampling",
                "iou",
                "iou_found",
                "recall",
                "precision",
                "centre",
                "depth",
                "area",
                "onset",
                "s",
            ]
        )
    }

    def mean(key):
        v = [_num(r[col[key]]) for r in rows]
        v = [x for x in v if x is not None]
        return np.mean(v) if v else float("nan")

    onset = [_num(r[col["onset"]]) for r in rows]
    missed = sum(x is None for x in onset)
    onset = [abs(x) for x in onset if x is not None]
    return (
        f"recall {mean('recall'):.2f}, precision {mean('precision'):.2f}",
        f"{mean('iou'):.2f}",
        f"{mean('depth'):.0f} % (mean)",
        f"{np.mean(onset):.1f} frames (mean abs){f', none in {missed}' if missed else ''}",
    )


def potholes(path, method):
    line = next(ln for ln in open(path) if ln.startswith(method) and "mean IoU" in ln)
    iou, count = re.search(r"mean IoU ([\d.]+), mean count ([\d.]+)", line).groups()
    return f"{count} found per road (1 pothole)", f"{iou} (deepest)", "– (no truth)", "–"


def main(argv):
    rob_d, rob_p, sc, pot = argv
    print("| suite | method | count | mean IoU | depth error | onset error |")
    print("|---|---|---|---:|---:|---:|")
    for method, rob in (("default", rob_d), ("paper", rob_p)):
        print(f"| robustness zoo (62 scenes) | {method} | " + " | ".join(zoo(rob)) + " |")
    for method in ("default", "paper"):
        print(
            f"| pressing scenes (20 sequences) | {method} | "
            + " | ".join(scenes(sc, method))
            + " |"
        )
    for method in ("default", "paper"):
        print("| real potholes (4) | " + method + " | " + " | ".join(potholes(pot, method)) + " |")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    for name in ("rob_default", "rob_paper", "scenes", "potholes"):
        ap.add_argument(name)
    a = ap.parse_args()
    main([a.rob_default, a.rob_paper, a.scenes, a.potholes])
