"""What the extensions buy: the paper mode against the default, from the benchmarks' outputs (run by hand).

    python benchmarks/robustness.py --json rob_default.json --out ROBUSTNESS.md
    python benchmarks/robustness.py --method paper --json rob_paper.json --out ROBUSTNESS_paper.md
    python benchmarks/evaluate_scenes.py --out SCENES.md
    python benchmarks/evaluate_scenes.py --method paper --out SCENES_paper.md
    python benchmarks/potholes.py > potholes.txt
    python benchmarks/paper_vs_default.py rob_default.json rob_paper.json SCENES.md SCENES_paper.md potholes.txt

prints the README's table: per suite and method, the count (scenes with the right number
of deformations; false positives), IoU, depth error and onset error.
"""

from __future__ import annotations

import json
import re
import sys

import numpy as np


def zoo(path):
    rows = json.load(open(path))["scenes"]
    right = sum(r["n_found"] == r["n_true"] for r in rows)
    fp = sum(len(r["false_positives"]) for r in rows)
    ious = [i for r in rows for i in r["iou"]]
    errs = [abs(e) for r in rows for e in r["depth_error"] if e is not None]
    passed = sum(r["passed"] for r in rows)
    return (f"right count {right}/{len(rows)}, {fp} false positives; passed {passed}/{len(rows)}",
            f"{np.mean(ious):.2f}", f"{100 * np.median(errs):.1f} % (median)", "–")


def _cells(path):
    rows = []
    for line in open(path):
        if line.startswith("| ") and not line.startswith("| indenter") and "---" not in line:
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows


def _num(text):
    m = re.match(r"^[+-]?\d+(\.\d+)?", text.replace("%", ""))
    return None if m is None else float(m.group(0))


def scenes(path):
    rows = _cells(path)
    col = {name: i for i, name in enumerate(["indenter", "sampling", "iou", "iou_found", "recall", "precision",
                                             "centre", "depth", "area", "onset", "s"])}
    def mean(key):
        v = [_num(r[col[key]]) for r in rows]
        v = [x for x in v if x is not None]
        return np.mean(v) if v else float("nan")
    onset = [_num(r[col["onset"]]) for r in rows]
    missed = sum(x is None for x in onset)
    onset = [abs(x) for x in onset if x is not None]
    return (f"recall {mean('recall'):.2f}, precision {mean('precision'):.2f}", f"{mean('iou'):.2f}",
            f"{mean('depth'):.0f} % (mean)",
            f"{np.mean(onset):.1f} frames (mean abs){f', none in {missed}' if missed else ''}")


def potholes(path, method):
    line = next(ln for ln in open(path) if ln.startswith(method) and "mean IoU" in ln)
    iou, count = re.search(r"mean IoU ([\d.]+), mean count ([\d.]+)", line).groups()
    return f"{count} found per road (1 pothole)", f"{iou} (deepest)", "– (no truth)", "–"


def main(argv):
    rob_d, rob_p, sc_d, sc_p, pot = argv
    print("| suite | method | count | mean IoU | depth error | onset error |")
    print("|---|---|---|---:|---:|---:|")
    for suite, fn, args in (("robustness zoo (62 scenes)", zoo, (rob_d, rob_p)),
                            ("pressing scenes (20 sequences)", scenes, (sc_d, sc_p))):
        for method, a in zip(("default", "paper"), args, strict=True):
            print(f"| {suite} | {method} | " + " | ".join(fn(a)) + " |")
    for method in ("default", "paper"):
        print("| real potholes (4) | " + method + " | " + " | ".join(potholes(pot, method)) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
