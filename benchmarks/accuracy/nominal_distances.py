"""Default (nearest-surface) against M3C2 distances on dented sheets measured against a second scan.

Each scene is a dented sheet (curvskel.simulate.dented_sheet) and its reference
the same sheet undented with another noise draw; both distances are run through
``curvskel.nominal.analyze_against`` and scored against the truth: depth error
and footprint IoU (truth footprint: displaced by at least 10 % of the depth).
Prints a Markdown table (README, *Inspection against a reference*).

    python benchmarks/accuracy/nominal_distances.py
"""

from __future__ import annotations

import time
import warnings

import numpy as np

from curvskel.nominal import analyze_against
from curvskel.simulate import Bump, dented_sheet

SCENES = {
    "round 10 mm, sigma 15 mm": [Bump((0.0, 0.0), -0.010, (0.015, 0.015))],
    "round 8 mm, sigma 30 mm": [Bump((0.0, 0.0), -0.008, (0.03, 0.03))],
    "3:1, 8 mm, 24 x 8 mm": [Bump((0.0, 0.0), -0.008, (0.024, 0.008), angle=0.5)],
    "small 4 mm, sigma 8 mm": [Bump((0.0, 0.0), -0.004, (0.008, 0.008))],
    "bulge 6 mm, sigma 20 mm": [Bump((0.0, 0.0), 0.006, (0.02, 0.02))],
    "two dents": [
        Bump((-0.07, 0.0), -0.010, (0.015, 0.015)),
        Bump((0.07, 0.02), -0.008, (0.024, 0.008), angle=0.5),
    ],
    "flat (nothing changed)": [],
}


def main() -> None:
    rows = []
    for name, bumps in SCENES.items():
        scene = dented_sheet(bumps or [Bump((0.0, 0.0), 0.0, (0.01, 0.01))], rng=1)
        ref = dented_sheet([Bump((0.0, 0.0), 0.0, (0.01, 0.01))], rng=2)
        truth = scene.labels >= 0 if bumps else np.zeros(len(scene.cloud.points), bool)
        true_depth = max((abs(b.depth) for b in bumps), default=0.0)
        cells = [name]
        for distance in ("nearest", "m3c2"):
            t = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = analyze_against(scene.cloud, ref.cloud, distance=distance)
            dt = time.perf_counter() - t
            found = r.region >= 0
            iou = (found & truth).sum() / max((found | truth).sum(), 1) if bumps else float("nan")
            depth = max((abs(d.description.depth) for d in r.deformations), default=0.0)
            err = f"{depth / true_depth - 1:+.1%}" if bumps else "-"
            cells.append(
                f"{r.n_deformations} / {err} / {iou:.2f} / {dt:.1f} s"
                if bumps
                else f"{r.n_deformations} / - / - / {dt:.1f} s"
            )
        rows.append(cells)
    print(
        "| scene | nearest: found / depth error / IoU / time | M3C2: found / depth error / IoU / time |"
    )
    print("|---|---|---|")
    for c in rows:
        print("| " + " | ".join(c) + " |")


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    ).parse_args()
    main()
