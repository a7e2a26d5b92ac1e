"""M3C2 distances and their level of detection (LoD95), through py4dgeo (``curvskel[m3c2]``).

M3C2 [1]_ measures the change between two clouds along each core point's
normal (estimated at ``normal_radius``), as the difference of the mean
positions of the two clouds' points inside a cylinder of radius
``cyl_radius`` about that normal, and the 95 % level of detection

.. math:: LoD_{95} = 1.96 \\sqrt{\\sigma_1^2 / n_1 + \\sigma_2^2 / n_2} + reg

from the points' spread :math:`\\sigma_i` and count :math:`n_i` in each
cylinder and the registration error :math:`reg`, Eq. (1) of [1]_; a change
smaller than its LoD95 is not significant. py4dgeo [2]_ computes both.

References
----------
.. [1] D. Lague, N. Brodu and J. Leroux, "Accurate 3D comparison of complex
   topography with terrestrial laser scanner: application to the Rangitikei
   canyon (N-Z)", ISPRS Journal of Photogrammetry and Remote Sensing 82,
   10-26, 2013. https://doi.org/10.1016/j.isprsjprs.2013.04.009
.. [2] K. Anders et al., py4dgeo, https://github.com/3dgeo-heidelberg/py4dgeo
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.reference import ReferenceSurface

__all__ = ["m3c2_distances", "FixedDisplacement"]


def m3c2_distances(
    points,
    reference_points,
    *,
    cyl_radius: float,
    normal_radius: float,
    max_distance: float,
    orientation,
    registration_error: float = 0.0,
):
    """M3C2 distance from ``reference_points`` to ``points`` at every row of ``points``.

    Returns
    -------
    distance : (N,) ndarray of float64
        Signed, positive along the normal oriented to ``orientation``; NaN where a
        cylinder holds no point of one of the clouds.
    lod95 : (N,) ndarray of float64
    """
    try:
        import py4dgeo
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError("--distance m3c2 needs py4dgeo: pip install 'curvskel[m3c2]'") from exc
    log = logging.getLogger("py4dgeo")
    level = log.level
    log.setLevel(logging.WARNING)  # its INFO lines would bypass curvskel's terminal
    try:
        m = py4dgeo.M3C2(
            epochs=(
                py4dgeo.Epoch(np.ascontiguousarray(reference_points, dtype=np.float64)),
                py4dgeo.Epoch(np.ascontiguousarray(points, dtype=np.float64)),
            ),
            corepoints=np.ascontiguousarray(points, dtype=np.float64),
            normal_radii=(float(normal_radius),),
            cyl_radius=float(cyl_radius),
            max_distance=float(max_distance),
            registration_error=float(registration_error),
            orientation_vector=np.asarray(orientation, dtype=np.float64),
        )
        distance, unc = m.run()
    finally:
        log.setLevel(level)
    return np.asarray(distance, dtype=np.float64), np.asarray(unc["lodetection"], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class FixedDisplacement(ReferenceSurface):
    """A displacement computed beforehand (M3C2), handed to :func:`curvskel.analyze` as its reference."""

    values: NDArray[np.float64] | None = None

    def displacement(self, points, valid=None) -> NDArray[np.float64]:
        out = np.array(self.values, dtype=np.float64)
        if valid is not None:
            out[~np.asarray(valid, dtype=bool)] = np.nan
        return out
