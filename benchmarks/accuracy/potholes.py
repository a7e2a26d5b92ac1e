"""The real road potholes of Fan et al. against their hand-made masks (run by hand).

    python benchmarks/accuracy/potholes.py [--method default|paper|both]

Each disparity map of ``../shared/data/fan_stereo_pothole`` is read as a height field
in pixel units (x = column, y = row, z = value / 1000), subsampled 4x, as
``tests/test_real_data.py::test_road_potholes_against_their_masks`` does; the
deepest deformation is scored against the mask over the valid pixels (IoU), and
every deformation is counted.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
DATA = ROOT.parent / "shared" / "data" / "fan_stereo_pothole"
NAMES = ["dataset1_01", "dataset1_05", "dataset2_01", "dataset3_01"]


def score(name: str, method: str) -> dict:
    from PIL import Image

    import curvskel
    from curvskel import PointCloud

    raw = np.asarray(Image.open(DATA / f"{name}_disp_tg.png"), dtype=float)[::4, ::4]
    mask = (np.asarray(Image.open(DATA / f"{name}_label.png"))[::4, ::4, 0] > 0).ravel()
    h, w = raw.shape
    v, u = np.mgrid[0:h, 0:w].astype(float)
    z = np.where(raw > 0, raw / 1000.0, np.nan)
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = curvskel.analyze(
            PointCloud.from_grid(np.stack([u, v, z], axis=-1), units="px", viewpoint=None),
            method=method,
        )
    secs = time.perf_counter() - t
    truth = mask & (raw > 0).ravel()
    row = {
        "name": name,
        "method": method,
        "n_found": result.n_deformations,
        "iou": 0.0,
        "kind": None,
        "depth": None,
        "s": secs,
    }
    if result.deformations:
        deepest = max(result.deformations, key=lambda d: abs(d.description.depth))
        found = np.zeros(h * w, dtype=bool)
        found[deepest.region.indices] = True
        row.update(
            iou=float((found & truth).sum() / (found | truth).sum()),
            kind=deepest.description.kind,
            depth=float(deepest.description.depth),
        )
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", choices=["default", "paper", "both"], default="both")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"{DATA} is absent", file=sys.stderr)
        return 1
    methods = ["default", "paper"] if args.method == "both" else [args.method]
    for m in methods:
        rows = [score(n, m) for n in NAMES]
        for r in rows:
            print(
                f"{m:8s} {r['name']:12s} found {r['n_found']:4d}  deepest IoU {r['iou']:.2f} "
                f"{r['kind']} depth {r['depth']}  {r['s']:.1f} s",
                flush=True,
            )
        print(
            f"{m:8s} mean IoU {np.mean([r['iou'] for r in rows]):.2f}, "
            f"mean count {np.mean([r['n_found'] for r in rows]):.1f}",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
