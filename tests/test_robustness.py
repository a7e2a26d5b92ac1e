"""curvskel's detection on the robustness zoo's fast subset (GitHub issue "Any cloud, any dent").

Each scene of ``curvskel.simulate._zoo.zoo_specs("fast")`` is built from its seed and analysed with
``analyze()``'s default settings; ``curvskel.simulate._zoo.score`` compares the result with the truth:
the right number of deformations, no false positive, each true one matched with footprint
IoU >= 0.85 (truth footprint: own displacement >= max(10 % of the depth, 2 noise sigma)), its
|depth| within 5 % and the right kind; a noise-only scene passes iff nothing is found. The
generator and scorer themselves are tested in ``tests/test_zoo.py``; the whole zoo (62 scenes,
up to a million points) is ``benchmarks/accuracy/robustness.py``'s.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from curvskel import analyze
from curvskel.core.multiscale import MAX_OCTAVES
from curvskel.simulate._zoo import build, score, zoo_specs

FAST = zoo_specs("fast")

# Measured with the final code of this change (benchmarks/accuracy/robustness.md has every scene):
# (scene, points, IoU per true deformation, depth error)
#   poisson-2mm                  22310  0.961          0.3 %
#   scan-lines-small             25000  0.937          0.8 %
#   flat-punch-a25mm             22254  0.916          1.4 %
#   two-dents-3sigma             22271  0.942, 0.943   0.0 %, 1.5 %
#   footprint-8sp                22290  0.889          1.2 %
#   noise-1mm                    22303  0.925          0.7 %
#   tilted-22deg-survey          22236  0.960          1.5 %
#   cylinder-R1m                 22337  0.920          3.5 %
#   units-m                      12509  0.949          0.2 %
#   units-mm                     12509  0.949          0.2 %
#   noise-only-flat              22316  nothing found
#   noise-only-cylinder-R0.5m    22274  nothing found
# about 0.7 s a scene on the 2-core machine (8 s for the 12).


def test_the_fast_subset_is_the_documented_one():
    assert [s.name for s in FAST] == [
        "poisson-2mm",
        "scan-lines-small",
        "flat-punch-a25mm",
        "two-dents-3sigma",
        "footprint-8sp",
        "noise-1mm",
        "tilted-22deg-survey",
        "cylinder-R1m",
        "units-m",
        "units-mm",
        "noise-only-flat",
        "noise-only-cylinder-R0.5m",
    ]


@pytest.mark.parametrize("spec", FAST, ids=lambda s: s.name)
def test_default_analysis_passes_the_zoo_scene(spec):
    scene = build(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the automatic scale never warns on these scenes
        result = analyze(scene.cloud)
    s = score(result, scene)
    assert s["passed"], f"{spec.name}: {s['why']} (IoU {s['iou']}, depth error {s['depth_error']})"
    assert s["n_found"] == s["n_true"] == len(spec.deformations)
    assert s["false_positives"] == []
    if spec.axis == "noise-only":
        assert result.n_deformations == 0
    else:
        assert min(s["iou"]) >= 0.85 and max(s["depth_error"]) <= 0.05
        assert all(s["kind_ok"])
    # the automatic scale searched the ladder, but over a curved surface's own quadric, whose
    # heights' candidates stand for the coarser scales as a reference's do (core._base);
    # unstructured: the leaf that connects the sheet
    curved = result.parameters["base"] == "quadric"
    assert curved == spec.name.startswith(("cylinder", "noise-only-cylinder"))
    assert result.parameters["octaves"] == (0 if curved else MAX_OCTAVES)
    assert result.parameters["adjacency"]["largest_fraction"] >= 0.99


def _scene(name):
    return build(next(s for s in zoo_specs("full") if s.name == name))


def test_unequal_neighbours_each_reach_their_own_edge():
    """Two Gaussian dents, 12 and 8 mm deep (sigma 18 mm, 57.6 mm apart), displace one
    connected patch that is split at its saddle. The footprint was cut at 10 % of the deeper
    dent's depth; the shallower lobe must reach its own 10 % edge (0.8 mm, the truth's
    rule), not stop at the deeper one's (1.2 mm): its points between the two thresholds
    are in it, and both footprints match the truth."""
    scene = _scene("two-dents-unequal")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze(scene.cloud)
    s = score(result, scene)
    assert s["n_found"] == 2 and s["false_positives"] == []
    assert min(s["iou"]) >= 0.85, s["iou"]
    shallow = max(result.deformations, key=lambda d: d.description.depth)  # the -8 mm one
    assert shallow.description.depth == pytest.approx(-8e-3, rel=0.05)
    own = abs(scene.displacement) if scene.displacement.ndim == 1 else None
    # the truth points of the shallow dent displaced by 0.8-1.2 mm: mostly found now
    truth = scene.labels == int(np.argmax(scene.depths))  # depths are negative: -8 is the max
    fringe = truth & (own >= 0.8e-3) & (own < 1.2e-3)
    found = np.zeros(scene.cloud.n_points, dtype=bool)
    found[shallow.region.indices] = True
    assert fringe.sum() > 50
    assert (found & fringe).sum() >= 0.7 * fringe.sum()


def test_a_dent_on_a_wavy_panel_is_measured_from_a_ring_that_fits():
    """A 6 mm cos^2 dent (radius 40 mm) on an egg-crate panel (1 mm, wavelength 150 mm).
    The coarse scale's wide ring spans most of a wave: neither its plane nor any smooth
    surface follows it to within the noise, so it is no flat surface that should keep its
    measurement; the finer scale's nearer ring is fitted by a curved reference down to the
    sensor noise and measures the dent (footprint and depth as the truth)."""
    scene = _scene("wavy-L150mm-cos2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = analyze(scene.cloud)
    s = score(result, scene)
    assert s["passed"], s["why"]
    (d,) = result.deformations
    assert d.region.plane.quadric is not None
    assert d.region.noise <= 1.5 * result.parameters["noise"]
    assert d.region.radius == result.parameters["scales"][0]["radius"]  # the finest
