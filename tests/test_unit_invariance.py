"""The unit of the coordinates does not change what is found (GitHub issue 15).

One simulated scene (a 12 x 12 cm sheet, 2 mm spacing, 0.5 mm noise, one round dent 10 mm
deep: 3721 points) is analysed in metres and again with every coordinate multiplied by
``s`` in 10**-3 ... 10**6 and shifted by up to 10**6 (in the new unit). The deformations
must be the same: as many, each the same set of points (IoU = 1), depth scaled by ``s`` and
area by ``s**2``. Float64 carries ~16 digits, so a shift of 10**6 at ``s = 10**-3`` (a
0.1 mm sheet a kilometre from the origin) leaves ~7 digits of the 2-micrometre spacing:
lengths agree to 1e-4 there, to 1e-9 without the shift. Where the shift leaves no digit
of the spacing, the answer is an error that says so, not a result.
"""

from __future__ import annotations

import numpy as np
import pytest

from curvskel import PointCloud, analyze
from curvskel.simulate import dented_sheet

SCALES = [1e-3, 1e-2, 10.0, 1e3, 1e6]
OFFSETS = [0.0, 1e6]
#: The side that is up, said (a shifted sheet seen from the origin at 70 degrees and 9 of its
#: sizes would otherwise face the origin: tests/core/test_orientation.py tests those rules).
UP = (0.0, 0.0, 1.0)


@pytest.fixture(scope="module")
def scene():
    points = dented_sheet(size=(0.12, 0.12), rng=1).cloud.points
    result = analyze(PointCloud.from_points(points, up=UP))
    assert result.n_deformations == 1
    return points, result


def _summary(result):
    return [
        (set(d.region.indices.tolist()), d.description.depth, d.description.area)
        for d in result.deformations
    ]


@pytest.mark.parametrize("offset", OFFSETS)
@pytest.mark.parametrize("scale", SCALES)
def test_same_deformations_in_any_unit(scene, scale, offset):
    points, reference = scene
    shift = np.array([offset, -offset, 0.5 * offset])
    result = analyze(PointCloud.from_points(points * scale + shift, up=UP))
    expected, got = _summary(reference), _summary(result)
    assert len(got) == len(expected)
    rtol = 1e-4 if offset else 1e-9
    for (ref_set, ref_depth, ref_area), (idx, depth, area) in zip(expected, got, strict=True):
        assert len(idx & ref_set) / len(idx | ref_set) == 1.0
        assert depth == pytest.approx(ref_depth * scale, rel=rtol)
        assert area == pytest.approx(ref_area * scale**2, rel=rtol)


def test_a_shift_float64_cannot_represent_is_an_error(scene):
    points, _ = scene
    # at 1e13 the spacing between doubles is 2e-3, above the whole 0.12 mm sheet
    with (
        pytest.warns(UserWarning, match="3720 duplicate point"),
        pytest.raises(ValueError, match="all valid points coincide"),
    ):
        analyze(PointCloud.from_points(points * 1e-3 + 1e13))
