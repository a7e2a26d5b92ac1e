"""The catalogue of the robustness zoo (:mod:`curvskel.simulate._zoo`): one :class:`ZooSpec` a scene."""

from __future__ import annotations

import math

from ._zoo_shapes import (
    FOOTPRINT_FRACTION,
    Cap,
    Compact,
    Gaussian,
    Punch,
    ZooSpec,
)

__all__ = ["zoo_specs"]


# -- the zoo -----------------------------------------------------------------------------------


def _footprint_sigma(radius):
    """Gaussian sigma whose footprint (10 % of the depth) has this radius."""
    return radius / math.sqrt(2.0 * math.log(1.0 / FOOTPRINT_FRACTION))


def _scan_spacing(step, gap):
    return math.sqrt(step * gap)


def zoo_specs(subset: str = "full") -> list[ZooSpec]:
    """The scenes of the zoo.

    Parameters
    ----------
    subset : {"full", "fast"}
        ``"fast"``: 12 scenes of at most 25 000 points spanning every axis.

    Returns
    -------
    list of ZooSpec
    """
    if subset not in ("full", "fast"):
        raise ValueError(f"`subset` must be 'full' or 'fast'; got {subset!r}")
    mm = 1e-3
    g, S = Gaussian, ZooSpec
    lines = {"sampling": "scan-lines", "spacing": _scan_spacing(0.3 * mm, 3 * mm)}
    survey = (1000.0, -2000.0, 500.0)
    specs = [
        # -- sampling: the default dent on differently sampled sheets
        S("poisson-2mm", "sampling", seed=101, fast=True),
        S("poisson-3mm", "sampling", (g(-9 * mm, 22 * mm),), spacing=3 * mm, seed=102),
        S(
            "grid-2.5mm",
            "sampling",
            (g(-8 * mm, 22 * mm),),
            sampling="grid",
            spacing=2.5 * mm,
            seed=103,
        ),
        S(
            "grid-jittered-1.8mm",
            "sampling",
            (g(-9 * mm, 19 * mm),),
            sampling="jittered",
            spacing=1.8 * mm,
            noise=0.25 * mm,
            seed=104,
        ),
        S("uniform-random-2mm", "sampling", (g(-10 * mm, 21 * mm),), sampling="uniform", seed=105),
        S(
            "scan-lines-small",
            "sampling",
            (g(-3 * mm, 12 * mm),),
            size=(0.15, 0.15),
            noise=0.05 * mm,
            seed=106,
            fast=True,
            **lines,
        ),
        S(
            "scan-lines-0.3m",
            "sampling",
            (g(-5 * mm, 25 * mm),),
            size=(0.3, 0.24),
            noise=0.08 * mm,
            seed=107,
            **lines,
        ),
        S(
            "gradient-8x-dent-dense",
            "sampling",
            (g(-10 * mm, 20 * mm, center=(-0.07, 0.03)),),
            sampling="gradient",
            seed=108,
        ),
        S(
            "gradient-8x-dent-sparse",
            "sampling",
            (g(-10 * mm, 20 * mm, center=(0.075, -0.02)),),
            sampling="gradient",
            seed=109,
        ),
        S(
            "holes-4",
            "sampling",
            (g(-10 * mm, 18 * mm),),
            holes=(12 * mm, 18 * mm, 25 * mm, 9 * mm),
            seed=110,
        ),
        # -- shape
        S("compact-cos2-a45mm", "shape", (Compact(-8 * mm, 45 * mm),), seed=201),
        S("spherical-cap-a35mm", "shape", (Cap(-6 * mm, 35 * mm),), seed=202),
        S("flat-punch-a25mm", "shape", (Punch(-4 * mm, 25 * mm),), seed=203, fast=True),
        S("elongated-3to1", "shape", (g(-9 * mm, 33 * mm, 11 * mm, angle=30.0),), seed=204),
        S(
            "elongated-6to1",
            "shape",
            (g(-7 * mm, 42 * mm, 7 * mm, angle=-55.0),),
            size=(0.34, 0.34),
            seed=205,
        ),
        S("bulge-gaussian", "shape", (g(8 * mm, 18 * mm),), seed=206),
        S("bulge-cap", "shape", (Cap(5 * mm, 30 * mm),), seed=207),
        S(
            "two-dents-3sigma",
            "shape",
            (g(-10 * mm, 16 * mm), g(-10 * mm, 16 * mm)),
            layout="pair",
            separation=48 * mm,
            seed=208,
            fast=True,
        ),
        S(
            "two-dents-unequal",
            "shape",
            (g(-12 * mm, 18 * mm), g(-8 * mm, 18 * mm)),
            layout="pair",
            separation=3.2 * 18 * mm,
            seed=209,
        ),
        S("border-cut", "shape", (g(-10 * mm, 20 * mm),), layout="border", inset=10 * mm, seed=210),
        S("dent-and-bulge", "shape", (g(-9 * mm, 17 * mm), Cap(4 * mm, 28 * mm)), seed=211),
        S(
            "three-mixed",
            "shape",
            (Compact(-6 * mm, 40 * mm), Punch(-3 * mm, 18 * mm), g(-7 * mm, 13 * mm)),
            size=(0.36, 0.36),
            seed=212,
        ),
    ]
    # -- scale: footprint radius in mean spacings (a Gaussian's is 2.146 sigma)
    for i, (n_sp, depth, noise, size, spacing) in enumerate(
        (
            (8, -4, 0.2, 0.3, 2),
            (12, -5, 0.2, 0.3, 2),
            (20, -8, 0.3, 0.3, 2),
            (35, -12, 0.3, 0.36, 2),
            (60, -15, 0.3, 0.45, 2),
            (100, -20, 0.3, 0.8, 2.5),
        )
    ):
        specs.append(
            S(
                f"footprint-{n_sp}sp",
                "scale",
                (g(depth * mm, _footprint_sigma(n_sp * spacing * mm)),),
                size=(size, size),
                spacing=spacing * mm,
                noise=noise * mm,
                seed=301 + i,
                fast=n_sp == 8,
            )
        )
    # depth / noise ratio at 0.25 mm noise
    for i, ratio in enumerate((5, 10, 20, 50, 100)):
        specs.append(
            S(
                f"depth-noise-{ratio}",
                "scale",
                (g(-ratio * 0.25 * mm, 22 * mm),),
                noise=0.25 * mm,
                seed=311 + i,
            )
        )
    # noise from 10 micrometres to 1 mm under a 10 mm dent
    for i, (label, sigma) in enumerate(
        (("10um", 0.01), ("40um", 0.04), ("150um", 0.15), ("600um", 0.6), ("1mm", 1.0))
    ):
        specs.append(
            S(
                f"noise-{label}",
                "scale",
                (g(-10 * mm, 24 * mm),),
                noise=sigma * mm,
                seed=321 + i,
                fast=label == "1mm",
            )
        )
    # the same scene at 20k, 100k, 300k and 1M points (one seed: the same dent position)
    for label, n in (("20k", 20_000), ("100k", 100_000), ("300k", 300_000), ("1M", 1_000_000)):
        specs.append(
            S(
                f"points-{label}",
                "scale",
                (g(-8 * mm, 19 * mm),),
                spacing=math.sqrt(0.09 / n),
                noise=0.25 * mm,
                seed=331,
            )
        )
    specs += [
        # -- base surface
        S(
            "tilted-22deg-survey",
            "base",
            tilt=22.0,
            azimuth=40.0,
            offset=survey,
            seed=401,
            fast=True,
        ),
        S(
            "tilted-33deg-survey",
            "base",
            (g(-8 * mm, 18 * mm),),
            tilt=33.0,
            azimuth=-120.0,
            offset=(1012.5, -1987.25, 503.1),
            seed=402,
        ),
        S("cylinder-R0.3m", "base", base="cylinder", radius=0.3, seed=403),
        S("cylinder-R0.5m", "base", base="cylinder", radius=0.5, seed=404),
        S("cylinder-R1m", "base", base="cylinder", radius=1.0, seed=405, fast=True),
        S("cylinder-R2m", "base", (g(-7 * mm, 17 * mm),), base="cylinder", radius=2.0, seed=406),
        S(
            "cylinder-R1m-bulge",
            "base",
            (g(6 * mm, 21 * mm),),
            base="cylinder",
            radius=1.0,
            seed=407,
        ),
        S("sphere-R1m", "base", base="sphere", radius=1.0, seed=408),
        S("wavy-L110mm", "base", base="wavy", wave=(1 * mm, 110 * mm), seed=409),
        S(
            "wavy-L150mm-cos2",
            "base",
            (Compact(-6 * mm, 40 * mm),),
            base="wavy",
            wave=(1 * mm, 150 * mm),
            seed=410,
        ),
    ]
    # -- units: the same scene in metres and in millimetres
    for units in ("m", "mm"):
        specs.append(
            S(
                f"units-{units}",
                "units",
                (g(-7 * mm, 17 * mm),),
                size=(0.28, 0.26),
                spacing=2.4 * mm,
                noise=0.2 * mm,
                units=units,
                seed=501,
                fast=True,
            )
        )
    specs += [
        # -- noise only: nothing to find
        S("noise-only-flat", "noise-only", (), seed=601, fast=True),
        S(
            "noise-only-tilted-survey",
            "noise-only",
            (),
            tilt=28.0,
            azimuth=75.0,
            offset=survey,
            seed=602,
        ),
        S(
            "noise-only-cylinder-R0.5m",
            "noise-only",
            (),
            base="cylinder",
            radius=0.5,
            seed=603,
            fast=True,
        ),
        S("noise-only-cylinder-R2m", "noise-only", (), base="cylinder", radius=2.0, seed=604),
        S("noise-only-sphere-R1m", "noise-only", (), base="sphere", radius=1.0, seed=605),
        S("noise-only-wavy", "noise-only", (), base="wavy", wave=(1 * mm, 130 * mm), seed=606),
        S(
            "noise-only-scan-lines",
            "noise-only",
            (),
            size=(0.15, 0.15),
            noise=0.05 * mm,
            seed=607,
            **lines,
        ),
        S(
            "noise-only-uniform-random",
            "noise-only",
            (),
            sampling="uniform",
            noise=0.4 * mm,
            seed=608,
        ),
    ]
    return [s for s in specs if s.fast] if subset == "fast" else specs


# -- scoring -----------------------------------------------------------------------------------
