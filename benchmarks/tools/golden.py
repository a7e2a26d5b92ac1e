"""Bit-for-bit fingerprints of curvskel's results on a fixed set of configurations (run by hand).

    python benchmarks/tools/golden.py --write benchmarks/tools/golden.json     # record the fingerprints
    python benchmarks/tools/golden.py --check benchmarks/tools/golden.json     # compare, list what differs
    python benchmarks/tools/golden.py --check golden.json --src ../old/src   # another tree's package

For a change that must not change any result (a refactoring, a faster kernel
that claims the same numbers): record before, check after. Each configuration
is one ``analyze`` call (or one ``analyze_sequence``) and its fingerprint is
the SHA-256 of everything the result holds:

- ``Analysis.to_dict()`` without the stage timings and compile time, the threading record,
  the method's name (``parameters.method``, added after the fingerprints
  were first recorded; a test checks it) and the scene's records
  (orientation rule, surfaces; :func:`_drop_scene_records`) (parameters, thresholds,
  histogram, reference plane, rejections, every deformation's descriptors),
  as canonical JSON;
- every per-point array (curvature, normals, eigenvalues, levels, region,
  boundary, height, displacement) as raw bytes with dtype and shape;
- every deformation's footprint indices, boundary, critical point and
  skeleton (distances, predecessors, targets, each path and its length).

Configurations: every scene of the robustness zoo with default settings
(62), the same at ``k=30`` on the first ten, the real frames of
``../shared/data`` (mOSD, TUM, PCL table, bunny range scan, potholes) with
the automatic radius and with ``k=30``, and two simulated 60-frame pressing
runs (camera sampling with the reference frame, and three fingers without).
A scene whose data is absent is skipped and named.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src"))
SHARED = ROOT.parent / "shared" / "data"

REAL = {
    "mosd-test0": "pcl_data_mosd/test0.pcd",
    "mosd-test9": "pcl_data_mosd/test9.pcd",
    "mosd-test16": "pcl_data_mosd/test16.pcd",
    "mosd-learn3": "pcl_data_mosd/learn3.pcd",
    "tum-depth": "open3d_tum_rgbd/TUM_depth.png",
    "pcl-table-mug": "pcl_test/table_scene_mug_stereo_textured.pcd",
    "bunny-range": "stanford_bunny_range/bun000.ply",
    "pothole-gypsum": "fan_pothole_gypsum_laserscan/model3_gt_model_1.ply",
}

INTRINSICS = {"tum-depth": "open3d_tum_rgbd/camera_primesense.json"}
#: Raw depth units per metre where the file does not say it: the TUM RGB-D convention is 5000.
DEPTH_SCALE = {"tum-depth": 5000}


def _update_array(h, name: str, a) -> None:
    a = np.ascontiguousarray(a)
    h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
    h.update(a.tobytes())


def _drop_scene_records(doc: dict) -> None:
    """Leave out the records added with the scene's surfaces and the orientation rule (issue
    "The camera sees a scene"), after the fingerprints were first recorded: which rule
    decided the side, the surfaces listed, each deformation's surface. What they decide (the
    side of every normal and height, which points are analysed together) is in the numbers
    and arrays that stay."""
    doc["parameters"].pop("orientation", None)
    doc["parameters"].pop("scene", None)
    # recorded later still (issue "The camera sees a scene", session 43): the surface the heights
    # are over ("plane" or "quadric", whose heights are in the arrays) and a fixed camera's
    # measured smooth part of its noise (whose use is in the deformations)
    doc["parameters"].pop("base", None)
    change = doc["parameters"].get("change") or {}
    for record in [change] + list((change.get("gate") or {}).get("crop_change") or []):
        record.pop("smoothed_noise_excess", None)
    doc.get("input", {}).pop("up", None)
    for key in ("surfaces", "n_outliers", "why_nothing"):
        doc.pop(key, None)
    for d in doc.get("deformations", []):
        d.pop("surface", None)


#: The version the fingerprints were first recorded under. The version is a record of which
#: code ran, not a result: every fingerprint is taken as if that version had run, so a
#: version bump alone changes none of them.
RECORDED_VERSION = "0.1.0"


def _as_recorded(doc):
    """``doc`` with every ``curvskel_version`` set to :data:`RECORDED_VERSION` (in place)."""
    if isinstance(doc, dict):
        for key, value in doc.items():
            if key == "curvskel_version":
                doc[key] = RECORDED_VERSION
            else:
                _as_recorded(value)
    elif isinstance(doc, list):
        for value in doc:
            _as_recorded(value)
    return doc


def fingerprint(result) -> str:
    """SHA-256 of everything an ``Analysis`` holds but its timings."""
    h = hashlib.sha256()
    doc = _as_recorded(result.to_dict())
    doc.pop("timings_s", None)
    doc.pop("compile_s", None)  # numba's compilation of a first run: a timing too
    doc["parameters"].pop("threads", None)  # how the kernels ran, not what they computed
    doc["parameters"].pop("method", None)  # which algorithm ran: a record, checked by its own tests
    _drop_scene_records(doc)
    h.update(json.dumps(doc, sort_keys=True, default=lambda o: np.asarray(o).tolist()).encode())
    f = result.curvature
    arrays = {
        "curvature": f.curvature,
        "normals": f.normals,
        "eigenvalues": f.eigenvalues,
        "levels": result.levels,
        "region": result.region,
        "boundary": result.boundary,
        "height": result.height,
    }
    if result.displacement is not None:
        arrays["displacement"] = result.displacement
    for name, a in arrays.items():
        _update_array(h, name, a)
    for d in result.deformations:
        r, s = d.region, d.skeleton
        _update_array(h, f"d{d.id}.indices", r.indices)
        _update_array(h, f"d{d.id}.rim", r.boundary_indices)
        h.update(f"d{d.id}.critical={int(r.critical)}".encode())
        for name, attr in (
            ("region", "region"),
            ("distance", "distance"),
            ("predecessor", "predecessor"),
            ("boundary", "boundary_indices"),
            ("targets", "targets"),
            ("lengths", "lengths"),
        ):
            _update_array(h, f"d{d.id}.skeleton.{name}", getattr(s, attr))
        for j, p in enumerate(s.paths):
            _update_array(h, f"d{d.id}.path{j}", p)
    return h.hexdigest()


def sequence_fingerprint(seq) -> str:
    h = hashlib.sha256()
    doc = _as_recorded(seq.to_dict())
    doc["parameters"].pop("method", None)
    doc.pop("compile_s", None)  # numba's compilation of a first run: a timing
    h.update(json.dumps(doc, sort_keys=True, default=lambda o: np.asarray(o).tolist()).encode())
    for a in seq.analyses:
        h.update(fingerprint(a).encode())
    return h.hexdigest()


def configurations():
    """(name, callable returning a fingerprint) for every configuration."""
    import curvskel
    from curvskel.io import read_cloud
    from curvskel.sequence import analyze_sequence
    from curvskel.simulate import Camera, Sphere, Trajectory, _zoo, hand_grasp, simulate_sequence

    specs = _zoo.zoo_specs("full")
    for spec in specs:
        yield (
            f"zoo/{spec.name}",
            lambda spec=spec: fingerprint(curvskel.analyze(_zoo.build(spec).cloud)),
        )
    for spec in specs[:10]:
        yield (
            f"zoo-k30/{spec.name}",
            lambda spec=spec: fingerprint(curvskel.analyze(_zoo.build(spec).cloud, k=30)),
        )
    for name, rel in REAL.items():
        path = SHARED / rel
        if not path.exists():
            yield name, None
            continue
        read = {"intrinsics": SHARED / INTRINSICS[name]} if name in INTRINSICS else {}
        read.update({"depth_scale": DEPTH_SCALE[name]} if name in DEPTH_SCALE else {})
        yield (
            f"real/{name}",
            lambda path=path, read=read: fingerprint(curvskel.analyze(read_cloud(path, **read))),
        )
        yield (
            f"real-k30/{name}",
            lambda path=path, read=read: fingerprint(
                curvskel.analyze(read_cloud(path, **read), k=30)
            ),
        )

    def press_camera():
        traj = Trajectory(n_frames=60, approach=10, press=20, hold=15, release=15, max_depth=0.008)
        sim = simulate_sequence(
            Sphere(0.03),
            traj,
            sampling="camera",
            camera=Camera(width=320, height=240, fx=285.0, depth_noise=1.5e-3),
            rng=0,
        )
        return sequence_fingerprint(
            analyze_sequence([f.cloud for f in sim.frames], reference="first", keep_analyses=True)
        )

    def press_fingers():
        traj = Trajectory(n_frames=60, approach=10, press=20, hold=15, release=15, max_depth=0.006)
        sim = simulate_sequence(hand_grasp(3), traj, rng=1)
        return sequence_fingerprint(
            analyze_sequence([f.cloud for f in sim.frames], keep_analyses=True)
        )

    yield "press/sphere-camera-60", press_camera
    yield "press/three-fingers-60", press_fingers


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", type=Path)
    g.add_argument("--check", type=Path)
    ap.add_argument("--only", default=None, help="Only configurations whose name contains this.")
    ap.add_argument(
        "--src",
        type=Path,
        default=None,
        help="Fingerprint the curvskel package in this directory (another revision's `src`, "
        "e.g. of a `git worktree`) instead of this tree's; PYTHONPATH cannot, as this "
        "script puts its own tree first.",
    )
    args = ap.parse_args(argv)
    if args.src is not None:
        if not (args.src / "curvskel" / "__init__.py").is_file():
            ap.error(
                f"--src {args.src}: no curvskel package there (give the directory that holds `curvskel/`)"
            )
        if "curvskel" in sys.modules:
            ap.error(
                "--src must be given before curvskel is imported (run this script, not its main())"
            )
        sys.path.remove(str(ROOT / "src"))
        sys.path.insert(0, str(args.src.resolve()))
    import curvskel

    print(f"curvskel {curvskel.__version__} from {Path(curvskel.__file__).parent}", flush=True)
    known = json.loads(args.check.read_text()) if args.check else {}
    got, differ, t0 = {}, [], time.perf_counter()
    for name, run in configurations():
        if args.only and args.only not in name:
            continue
        if run is None:
            print(f"{name}: skipped (no data)", flush=True)
            continue
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                got[name] = run()
            except Exception as exc:  # noqa: BLE001 - an exception is a result too
                got[name] = f"error: {type(exc).__name__}: {exc}"
        mark = ""
        if args.check:
            mark = " same" if known.get(name) == got[name] else " DIFFERS"
            if mark == " DIFFERS":
                differ.append(name)
        print(f"{name}: {got[name][:16]} ({time.perf_counter() - t:.1f} s){mark}", flush=True)
    print(f"{len(got)} configurations in {time.perf_counter() - t0:.0f} s")
    if args.write:
        args.write.write_text(json.dumps(got, indent=1) + "\n")
        return 0
    missing = [n for n in known if n not in got and not args.only]
    print(
        f"{len(got) - len(differ)} same, {len(differ)} differ"
        + (f", {len(missing)} not run" if missing else "")
    )
    for n in differ:
        print(f"  differs: {n}")
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
