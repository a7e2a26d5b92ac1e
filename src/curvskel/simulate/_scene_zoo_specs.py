"""The catalogue of the scene zoo (:mod:`curvskel.simulate._scene_zoo`): one :class:`SceneSpec` a frame.

Every axis holds several scenes whose camera, noise, positions and sizes
vary together, so that no single constant of the detector can be fitted to
one configuration. Its values are not those of the pressing-scene table
(``benchmarks/accuracy/evaluate_scenes.py``) nor of the robustness zoo.
"""

from __future__ import annotations

import dataclasses
import math

from ._indenters import Fingertip, Sphere
from ._scene_zoo_shapes import Box, Can, SceneSpec
from ._zoo_shapes import Cap, Compact, Gaussian

__all__ = ["scene_zoo_specs"]

MM = 1e-3


def _camera_angle():
    out = []
    for i, (tilt, dist, k, shape, at) in enumerate(
        (
            (30.0, 0.65, 1.5e-3, Gaussian(-11 * MM, 20 * MM), (0.02, -0.01)),
            (38.0, 0.75, 2.5e-3, Gaussian(-13 * MM, 22 * MM), (-0.03, 0.02)),
            (45.0, 0.70, 2.0e-3, Cap(-8 * MM, 38 * MM), (0.01, 0.03)),
            (52.0, 0.60, 3.0e-3, Gaussian(10 * MM, 19 * MM), (-0.02, -0.02)),
            (60.0, 0.65, 2.0e-3, Gaussian(-12 * MM, 24 * MM), (0.03, -0.04)),
        )
    ):
        out.append(
            SceneSpec(
                f"tilt-{tilt:.0f}deg",
                "camera-angle",
                (_at(shape, at),),
                tilt=tilt,
                distance=dist,
                depth_noise=k,
                seed=1001 + i,
                fast=i == 2,
            )
        )
    return out


def _at(shape, center):
    """``shape`` placed at ``center``."""
    return dataclasses.replace(shape, center=tuple(center))


def _floor():
    # the table's near edge below the image, its far edge 0.12-0.3 m beyond the target
    out = []
    for i, (tilt, far, flying, shape, at) in enumerate(
        (
            (48.0, 0.30, 0.0, Gaussian(-12 * MM, 21 * MM), (0.02, -0.06)),
            (56.0, 0.15, 0.0, Gaussian(-10 * MM, 18 * MM), (-0.04, -0.05)),
            (50.0, 0.24, 0.8, Gaussian(-12 * MM, 21 * MM), (0.0, -0.07)),
            (58.0, 0.12, 0.6, Compact(-9 * MM, 48 * MM), (0.05, -0.08)),
        )
    ):
        ly = far + 1.0
        out.append(
            SceneSpec(
                f"floor-{'flying' if flying else 'clean'}-{tilt:.0f}deg",
                "floor",
                (_at(shape, at),),
                tilt=tilt,
                distance=0.75,
                depth_noise=(2.0e-3, 2.5e-3, 1.8e-3, 2.2e-3)[i],
                table_size=(1.6, ly),
                table_center=(0.0, far - ly / 2),
                floor=True,
                flying=flying,
                seed=1101 + i,
                fast=i == 2,
            )
        )
    return out


def _objects():
    cereal = (0.19, 0.07, 0.26)
    out = [
        SceneSpec(
            "box-beside",
            "objects",
            (Gaussian(-12 * MM, 20 * MM, center=(-0.06, -0.03)),),
            boxes=(Box(cereal, (0.12, 0.06), 25.0),),
            tilt=45.0,
            seed=1201,
            fast=True,
        ),
        SceneSpec(
            "two-boxes",
            "objects",
            (Gaussian(-11 * MM, 19 * MM, center=(0.0, -0.06)),),
            boxes=(Box(cereal, (-0.16, 0.10), -15.0), Box((0.12, 0.12, 0.10), (0.17, 0.06), 40.0)),
            tilt=50.0,
            depth_noise=2.5e-3,
            seed=1202,
        ),
        SceneSpec(
            "can-beside",
            "objects",
            (Gaussian(-12 * MM, 21 * MM, center=(0.04, -0.02)),),
            cans=(Can(0.033, 0.12, (-0.09, 0.06)),),
            tilt=40.0,
            distance=0.65,
            seed=1203,
        ),
        SceneSpec(
            "box-and-cans",
            "objects",
            (Cap(-9 * MM, 36 * MM, center=(0.0, -0.05)),),
            boxes=(Box((0.16, 0.06, 0.22), (0.15, 0.10), 10.0),),
            cans=(Can(0.033, 0.12, (-0.14, 0.04)), Can(0.04, 0.09, (-0.03, 0.16))),
            tilt=55.0,
            distance=0.8,
            depth_noise=1.8e-3,
            seed=1204,
        ),
    ]
    return out


def _on_object():
    shoebox = (0.30, 0.20, 0.11)
    return [
        SceneSpec(
            "dent-on-box-top",
            "on-object",
            boxes=(
                Box(shoebox, (0.0, 0.0), 10.0, (Gaussian(-9 * MM, 18 * MM, center=(0.02, -0.01)),)),
            ),
            tilt=42.0,
            distance=0.7,
            seed=1301,
            fast=True,
        ),
        SceneSpec(
            "bulge-on-box-top-beside-dent",
            "on-object",
            (Gaussian(-12 * MM, 20 * MM, center=(-0.10, -0.12)),),
            boxes=(
                Box(
                    (0.26, 0.18, 0.08),
                    (0.08, 0.06),
                    -20.0,
                    (Gaussian(7 * MM, 16 * MM, center=(0.0, 0.0)),),
                ),
            ),
            tilt=50.0,
            distance=0.75,
            depth_noise=1.8e-3,
            seed=1302,
        ),
        SceneSpec(
            "dent-on-can",
            "on-object",
            cans=(Can(0.06, 0.20, (0.0, 0.05), (Gaussian(-7 * MM, 14 * MM, center=(0.0, 0.10)),)),),
            tilt=38.0,
            distance=0.6,
            depth_noise=1.5e-3,
            seed=1303,
        ),
        SceneSpec(
            "dent-on-can-beside-box",
            "on-object",
            boxes=(Box((0.12, 0.08, 0.20), (0.14, 0.10), 30.0),),
            cans=(Can(0.055, 0.18, (-0.03, 0.02), (Cap(-6 * MM, 26 * MM, center=(0.01, 0.08)),)),),
            tilt=45.0,
            distance=0.62,
            depth_noise=1.8e-3,
            seed=1304,
        ),
    ]


def _indenter():
    dent = Gaussian(-12 * MM, 22 * MM, center=(0.0, 0.0))
    return [
        SceneSpec(
            "sphere-in-dent",
            "indenter",
            (dent,),
            indenter=Sphere(0.012, center=(0.0, 0.0)),
            tilt=45.0,
            seed=1401,
        ),
        SceneSpec(
            "finger-vertical",
            "indenter",
            (Gaussian(-10 * MM, 20 * MM, center=(0.02, 0.0)),),
            indenter=Fingertip(0.009, 0.09, angle=math.pi / 2, center=(0.02, 0.0)),
            tilt=40.0,
            distance=0.65,
            seed=1402,
        ),
        SceneSpec(
            "finger-tilted-sideways",
            "indenter",
            (dent,),
            indenter=Fingertip(0.009, 0.09, angle=math.radians(45.0), center=(0.0, 0.0), yaw=0.0),
            tilt=50.0,
            depth_noise=2.5e-3,
            seed=1403,
            fast=True,
        ),
        SceneSpec(
            "finger-tilted-away",
            "indenter",
            (Gaussian(-11 * MM, 21 * MM, center=(-0.02, 0.01)),),
            indenter=Fingertip(
                0.008, 0.08, angle=math.radians(35.0), center=(-0.02, 0.01), yaw=math.radians(110.0)
            ),
            tilt=55.0,
            distance=0.7,
            depth_noise=1.8e-3,
            seed=1404,
        ),
    ]


def _outliers():
    out = []
    for i, (frac, clusters, shape) in enumerate(
        (
            (0.0002, 0, Gaussian(-12 * MM, 20 * MM, center=(0.01, 0.0))),
            (0.002, 0, Gaussian(-11 * MM, 22 * MM, center=(-0.03, 0.02))),
            (0.02, 0, Gaussian(-12 * MM, 21 * MM, center=(0.02, -0.02))),
            (0.001, 6, Gaussian(-12 * MM, 20 * MM, center=(0.0, 0.03))),
            (0.0, 14, Cap(-8 * MM, 36 * MM, center=(-0.02, -0.03))),
        )
    ):
        name = (
            f"outliers-{100 * frac:g}pct"
            if not clusters
            else f"clusters-{clusters}" + (f"-outliers-{100 * frac:g}pct" if frac else "")
        )
        out.append(
            SceneSpec(
                name,
                "outliers",
                (shape,),
                outliers=frac,
                clusters=clusters,
                tilt=(40.0, 47.0, 44.0, 52.0, 36.0)[i],
                depth_noise=(2.0e-3, 1.6e-3, 2.4e-3, 2.0e-3, 2.8e-3)[i],
                seed=1501 + i,
                fast=i == 2,
            )
        )
    return out


def _weak_strong():
    # the weak dent 6.5-7.5 depth sigmas deep, which the defaults find when it is alone
    out = []
    for i, (sep, angle, tilt, k, dist) in enumerate(
        (
            (0.16, 0.0, 40.0, 1.5e-3, 0.6),
            (0.22, 35.0, 48.0, 2e-3, 0.5),
            (0.28, -20.0, 44.0, 1.8e-3, 0.55),
        )
    ):
        c = (math.cos(math.radians(angle)) * sep / 2, math.sin(math.radians(angle)) * sep / 2)
        out.append(
            SceneSpec(
                f"weak-4mm-strong-15mm-{sep * 100:.0f}cm",
                "weak-strong",
                (
                    Gaussian(-15 * MM, 22 * MM, center=c),
                    Gaussian(-4 * MM, 17 * MM, center=(-c[0], -c[1])),
                ),
                tilt=tilt,
                distance=dist,
                depth_noise=k,
                seed=1601 + i,
                fast=i == 0,
            )
        )
    return out


def _broad_shallow():
    # depth / depth noise about 5 at the dent: sigma_z(0.7 m) = 1.03 mm for k = 2e-3, q = 2.5e-3
    return [
        SceneSpec(
            "broad-gaussian-5mm",
            "broad-shallow",
            (Gaussian(-5 * MM, 45 * MM, center=(0.0, 0.0)),),
            tilt=45.0,
            seed=1701,
        ),
        SceneSpec(
            "broad-compact-4mm",
            "broad-shallow",
            (Compact(-4 * MM, 110 * MM, center=(0.02, -0.02)),),
            tilt=40.0,
            distance=0.65,
            depth_noise=1.8e-3,
            seed=1702,
        ),
        SceneSpec(
            "broad-bulge-6mm",
            "broad-shallow",
            (Gaussian(6 * MM, 50 * MM, center=(-0.02, 0.0)),),
            tilt=50.0,
            distance=0.75,
            depth_noise=2.1e-3,
            seed=1703,
        ),
    ]


def _plate(name, axis, shapes, clamps, *, output="scan", tilt=15.0, seed=0, fast=False):
    return SceneSpec(
        name,
        axis,
        shapes,
        tilt=tilt,
        azimuth=-60.0,
        distance=0.55,
        depth_noise=1.5e-3,
        table_size=(0.45, 0.32),
        table_thickness=0.012,
        boxes=tuple(Box((0.05, 0.035, 0.03), c, yaw) for c, yaw in clamps),
        output=output,
        seed=seed,
        fast=fast,
    )


_CLAMPS = (((0.215, 0.08), 0.0), ((0.215, -0.08), 0.0), ((-0.215, 0.0), 0.0))


def _unorganized():
    return [
        _plate(
            "plate-clamps-scan",
            "unorganized",
            (Gaussian(-7 * MM, 17 * MM, center=(0.03, 0.02)),),
            _CLAMPS,
            seed=1801,
            fast=True,
        ),
        _plate(
            "plate-clamps-scan-bulge",
            "unorganized",
            (Cap(5 * MM, 30 * MM, center=(-0.05, -0.03)),),
            _CLAMPS + (((0.0, 0.15), 90.0),),
            tilt=25.0,
            seed=1802,
        ),
        _plate(
            "plate-clamps-camera-coords",
            "unorganized",
            (Gaussian(-8 * MM, 18 * MM, center=(0.0, 0.0)),),
            _CLAMPS[:2],
            output="scan-camera",
            tilt=20.0,
            seed=1803,
        ),
    ]


def _noise_only():
    return [
        SceneSpec("nothing-table", "noise-only", tilt=42.0, seed=1901, fast=True),
        SceneSpec(
            "nothing-floor-flying",
            "noise-only",
            tilt=54.0,
            distance=0.75,
            table_size=(1.6, 1.27),
            table_center=(0.0, 0.27 - 0.635),
            floor=True,
            flying=0.8,
            seed=1902,
        ),
        SceneSpec(
            "nothing-boxes-cans",
            "noise-only",
            boxes=(
                Box((0.19, 0.07, 0.26), (0.12, 0.08), 25.0),
                Box((0.12, 0.12, 0.10), (-0.14, 0.02), -30.0),
            ),
            cans=(Can(0.033, 0.12, (0.0, -0.08)),),
            tilt=48.0,
            seed=1903,
            fast=True,
        ),
        SceneSpec(
            "nothing-finger-hovering",
            "noise-only",
            indenter=Fingertip(
                0.009,
                0.09,
                angle=math.radians(50.0),
                center=(0.0, 0.0),
                yaw=math.radians(30.0),
                lift=0.02,
            ),
            tilt=45.0,
            seed=1904,
        ),
        SceneSpec(
            "nothing-outliers-clusters",
            "noise-only",
            outliers=0.01,
            clusters=8,
            tilt=46.0,
            depth_noise=2.5e-3,
            seed=1905,
        ),
        _plate("nothing-plate-clamps-scan", "noise-only", (), _CLAMPS, seed=1906),
    ]


def scene_zoo_specs(subset: str = "full") -> list[SceneSpec]:
    """The scenes of the scene zoo.

    Parameters
    ----------
    subset : {"full", "fast"}
        ``"fast"``: one or two scenes of each kind, for the unit tests.

    Returns
    -------
    list of SceneSpec
    """
    if subset not in ("full", "fast"):
        raise ValueError(f"`subset` must be 'full' or 'fast'; got {subset!r}")
    specs = (
        _camera_angle()
        + _floor()
        + _objects()
        + _on_object()
        + _indenter()
        + _outliers()
        + _weak_strong()
        + _broad_shallow()
        + _unorganized()
        + _noise_only()
    )
    return [s for s in specs if s.fast] if subset == "fast" else specs
