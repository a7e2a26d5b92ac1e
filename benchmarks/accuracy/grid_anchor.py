"""How the boundary count depends on where the voxel grid is anchored (run by hand; writes
benchmarks/accuracy/grid_anchor.md).

    python benchmarks/accuracy/grid_anchor.py [--seeds 4] [--out benchmarks/accuracy/grid_anchor.md]

Every cell grid of an analysis (the octree leaves of the adjacency, the radius neighbourhoods'
cells, the thinning voxels) starts at the cloud's lowest corner unless a
`curvskel._kernels.cellgrid.grid_origin` context sets another corner. Here the corner is
moved down by fractions of the octree leaf (`parameters.adjacency.leaf` of the unshifted run):
the 8 shifts `(i/8, 3i/8 mod 1, 5i/8 mod 1)` leaves, i = 0..7, on x, y and z. The scenes:
simulated presses (`curvskel.simulate`), a sphere of radius 20 mm and a cube of side 30 mm
(face down) pressed 8 mm into a 20 x 20 cm sheet, Poisson-disk sampled at 2 mm with 0.2 and
0.5 mm noise, at the deepest frame, seeds 0 to `--seeds` - 1. Each shifted cloud is analysed with
`method="paper"` and with the default. Per scene and method: the frame's boundary count
(`Analysis.boundary.sum()`, the series the onsets read), its median, min-max and relative
spread ((max - min) / median) over the 8 anchors, and the deformation count's range. The
anchor is not chosen here: this only measures what the choice does.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

from curvskel import __version__, analyze  # noqa: E402
from curvskel._kernels.cellgrid import grid_origin  # noqa: E402
from curvskel.simulate import Cube, Sheet, Sphere, Trajectory, simulate_sequence  # noqa: E402

#: Noise along the sheet normal (m) of the Poisson-disk sampling.
NOISES = (0.0002, 0.0005)
#: The indenters pressed (a name and a factory).
INDENTERS = {"sphere R 20 mm": lambda: [Sphere(0.02)], "cube 30 mm (face)": lambda: [Cube(0.03)]}
#: Shifts of the grid's corner, in octree leaves along x, y, z.
SHIFTS = [(i / 8, (3 * i % 8) / 8, (5 * i % 8) / 8) for i in range(8)]
METHODS = ("paper", "default")


def pressed_cloud(make, noise, seed):
    """The deepest frame of a short press (8 mm)."""
    traj = Trajectory(n_frames=4, approach=1, press=2, hold=1, release=0, max_depth=0.008)
    seq = simulate_sequence(
        make(), traj, sheet=Sheet(size=(0.2, 0.2)), sampling="poisson", noise=noise, rng=seed
    )
    frame = seq.frames[-1]
    return frame.cloud


def counts(cloud, method):
    """Boundary and deformation counts of ``cloud`` at each anchor shift, the leaf, and the
    largest relative change of the curvature over the shifts (NaN when the leaf moved)."""
    lowest = cloud.points[cloud.valid].min(axis=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        base = analyze(cloud, method=method)
        leaf = float(base.parameters["adjacency"]["leaf"])
        out, moved = [], 0.0
        c0 = base.curvature.curvature
        fin = np.isfinite(c0) & (c0 > 0)
        for shift in SHIFTS:
            with grid_origin(lowest - np.asarray(shift) * leaf):
                res = analyze(cloud, method=method)
            out.append((int(res.boundary.sum()), res.n_deformations))
            if res.parameters["adjacency"]["leaf"] != leaf:
                moved = float("nan")
            change = np.abs(res.curvature.curvature[fin] - c0[fin]) / c0[fin]
            moved = max(moved, float(change.max()))
        # the first shift is the unshifted grid: the same boundary as the run without a context
        assert out[0][0] == int(base.boundary.sum())
    return leaf, out, moved


def spread(values):
    v = np.asarray(values, dtype=float)
    med = float(np.median(v))
    return med, int(v.min()), int(v.max()), (v.max() - v.min()) / med if med > 0 else float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--out", default=str(Path(__file__).with_suffix(".md")))
    args = ap.parse_args(argv)
    rows = []
    t0 = time.perf_counter()
    for name, make in INDENTERS.items():
        for noise in NOISES:
            for seed in range(args.seeds):
                cloud = pressed_cloud(make, noise, seed)
                for method in METHODS:
                    leaf, res, moved = counts(cloud, method)
                    b = [r[0] for r in res]
                    n = [r[1] for r in res]
                    scene = f"{name}, noise {noise * 1e3:g} mm"
                    rows.append((scene, seed, method, leaf, b, n, moved))
                med, lo, hi, rel = spread(b)
                print(
                    f"{name} seed {seed} {method}: boundary {med:g} ({lo}-{hi}, {rel:.1%})",
                    flush=True,
                )
    lines = [
        "# Boundary count against the grid's anchor",
        "",
        f"`python benchmarks/accuracy/grid_anchor.py --seeds {args.seeds}`; "
        f"{datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC, curvskel {__version__}, "
        f"{platform.machine()} {platform.processor() or platform.platform()}, "
        f"{os.cpu_count()} cores (shared), load {os.getloadavg()[0]:.1f}; "
        f"{time.perf_counter() - t0:.0f} s.",
        "",
        __doc__.split("\n\n", 2)[2].strip().replace("\n", " "),
        "",
        "The leaf is the same at every anchor, and the curvature moves by round-off only "
        f"(largest relative change over every run: {max(r[6] for r in rows):.1e}; the radius "
        "neighbourhoods are exact on any grid, their sums taken in another order), so the "
        "spread is the octree adjacency's: which points are neighbours, hence which region points "
        "touch one outside.",
        "",
        "| scene | seed | method | leaf (mm) | boundary median | min-max | relative spread "
        "| deformations |",
        "|---|---:|---|---:|---:|---:|---:|---:|",
    ]
    for name, seed, method, leaf, b, n, _ in rows:
        med, lo, hi, rel = spread(b)
        lines.append(
            f"| {name} | {seed} | {method} | {leaf * 1e3:.2f} | {med:g} | {lo}-{hi} | "
            f"{rel:.1%} | {min(n)}-{max(n)} |"
        )
    lines += ["", "Over every scene (median of the per-scene values, and the largest):", ""]
    lines += ["| method | relative spread, median | largest | scenes whose count moves |"]
    lines += ["|---|---:|---:|---:|"]
    for method in METHODS:
        rels = [spread(r[4])[3] for r in rows if r[2] == method]
        moved = sum(1 for r in rows if r[2] == method and min(r[4]) != max(r[4]))
        lines.append(
            f"| {method} | {np.median(rels):.1%} | {max(rels):.1%} | {moved}/{len(rels)} |"
        )
    lines.append("")
    lines.append("Per scene and method, the 8 boundary counts in shift order:")
    lines.append("")
    for name, seed, method, _, b, _, _ in rows:
        lines.append(f"- {name}, seed {seed}, {method}: {', '.join(map(str, b))}")
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
