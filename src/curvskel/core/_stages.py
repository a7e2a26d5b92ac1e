"""Stages 2-3 of :func:`~curvskel.analyze` on one surface: neighbourhoods (given, or chosen
from the spacing and noise), the base plane, PCA curvature and normals, and what the later
stages need of the neighbourhoods. The scene's crease test reads them
(:mod:`curvskel.core.scene`) and the analysis goes on from them."""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._kernels.compiling import method_clock
from .._kernels.stats import median
from ..cloud import PointCloud
from ..errors import CurvskelWarning
from ._spacing import _spacing
from .curvature import CurvatureField, compute_curvature
from .describe import point_areas
from .plan import base_plane as _base_plane
from .plan import plane_sample as _plane_sample
from .reference import Plane
from .scale import NOISE_CURVATURE_TARGET, ScaleChoice, _neighborhood_reach, _neighborhoods, _noise
from .surfaces import crease_curvature, fine_grid, probe_step

__all__ = ["NOISE_WARNING_CURVATURE"]

#: A user-given neighbourhood in which the noise alone would give more curvature
#: than this earns a warning (the automatic scale aims at NOISE_CURVATURE_TARGET).
NOISE_WARNING_CURVATURE = 4 * NOISE_CURVATURE_TARGET


@contextmanager
def _timed(timings: dict, name: str):
    t = method_clock()
    yield
    timings[name] = method_clock() - t


def _curvature(cloud: PointCloud, nb, plane: Plane) -> CurvatureField:
    """Curvature and normals (facing the viewpoint, else the plane's side); an error if no
    neighbourhood is fitted, a warning if most are degenerate."""
    if cloud.viewpoint is not None:
        field_ = compute_curvature(cloud.points, nb, viewpoint=cloud.viewpoint)
    else:
        field_ = compute_curvature(cloud.points, nb, direction=plane.normal)
    if not field_.defined.any():
        raise ValueError(
            "no neighbourhood could be fitted with a plane (all are degenerate: fewer than 3 "
            "distinct points or collinear); use a larger `k` or `radius`"
        )
    if field_.n_degenerate > 0.5 * cloud.n_valid:
        warnings.warn(
            f"{field_.n_degenerate} of {cloud.n_valid} neighbourhoods are degenerate "
            "(collinear or fewer than 3 points); increase `k` or `radius`",
            CurvskelWarning,
            stacklevel=3,
        )
    return field_


class _Scale(NamedTuple):
    """What the later stages need of the neighbourhoods, taken before listed ones are freed."""

    median_size: float  # of the valid points' neighbourhoods (the sizes themselves are not kept)
    reach: float  # the typical neighbourhood radius: the scale the curvature sees
    spacing: float
    noise: float
    method: str
    parameters: dict
    areas: NDArray[np.float64] | None  # per-point areas (None for pixel windows: computed later)


def _measure_scale(cloud: PointCloud, nb, choice, rng) -> _Scale:
    pts, valid = cloud.points, cloud.valid
    sizes = nb.sizes
    reach = _neighborhood_reach(pts, nb, sizes, rng)
    # every point valid: said so (None), not by a mask the spacing's check copies the points by
    some = None if cloud.n_valid == cloud.n_points else valid
    if choice is not None:
        spacing, noise = choice.spacing, choice.noise
    else:  # the probes' rows read (or found again) once for both
        spacing, probed = _spacing(pts, some, rng, cloud.shape, nb)
        noise = _noise(pts, some, rng, cloud.shape, nb, probed)
    areas = point_areas(pts, nb) if nb.grid is None else None
    return _Scale(median(sizes[valid]), reach, spacing, noise, nb.method, nb.parameters, areas)


def _noise_curvature(noise, reach, choice, units) -> float:
    """The curvature the sensor noise alone gives at this reach (a warning if a given scale
    drowns shallow deformations in it)."""
    noise_curvature = 2.0 * noise * noise / (reach * reach) if reach > 0 else float("inf")
    if choice is None and noise_curvature > NOISE_WARNING_CURVATURE:
        warnings.warn(
            f"at this neighbourhood size (reach {reach:.3g} {units}) the sensor noise "
            f"(sigma ~ {noise:.2g} {units}) alone gives curvature ~ {noise_curvature:.2g}: shallow "
            f"deformations drown in it (the paper's Fig. 5); use a larger radius or k, or leave them "
            f"out for the automatic scale",
            CurvskelWarning,
            stacklevel=3,
        )
    return noise_curvature


class _Stages(NamedTuple):
    """Stages 2-3 of one surface: what the crease test reads and the analysis goes on from."""

    nb: object  # the neighbourhoods; None once freed (per-point areas already taken)
    choice: ScaleChoice | None
    field: CurvatureField
    local: _Scale
    plane: Plane
    sample: NDArray[np.float64] | None
    timings: dict

    @property
    def noise_curvature(self) -> float:
        """The curvature the sensor noise alone gives at this scale (no warning: the analysis
        that goes on from these stages gives it)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return _noise_curvature(self.local.noise, self.local.reach, self.choice, "")


def _first_stages(cloud: PointCloud, k, radius, window, rng, scale, plan, t0) -> _Stages:
    """§2 and Eq. 1-5: neighbourhoods (given or chosen from the spacing and noise), the
    surface's plane, then PCA curvature and normals facing the sensor."""
    timings: dict[str, float] = {}
    vpts = cloud.points if cloud.n_valid == cloud.n_points else cloud.points[cloud.valid]
    nb, choice = _neighborhoods(cloud, k, radius, window, rng, scale)
    timings["neighborhoods"] = method_clock() - t0
    with _timed(timings, "curvature"):
        sample = _plane_sample(vpts, rng) if plan is None else None
        plane = _base_plane(cloud, sample) if plan is None else plan.plane
        if nb.method == "knn":
            # the scale first, off the search's grid (the rows are implied, not listed: the
            # probes' are found again there), which is freed before the graph is built
            local = _measure_scale(cloud, nb, choice, rng)
            field_ = _curvature(cloud, nb, plane)
        else:  # radius balls and windows: the curvature's pass counts the sizes the scale reads
            field_ = _curvature(cloud, nb, plane)
            local = _measure_scale(cloud, nb, choice, rng)
        if (
            local.areas is not None
        ):  # neighbourhoods (listed or a grid) freed before the graph is built
            nb = None
    return _Stages(nb, choice, field_, local, plane, sample, timings)


def _crease_probe(part: PointCloud, *, k, radius, window, scale, rng):
    """The crease test's curvature per point, its noise curvature, the noise, and stages the
    analysis can go on from (or None): radius balls, not pixel windows, which invalid pixels cut (a
    crease they see as flat leaves a gap between two faces). A frame is probed on a coarser
    pixel grid (:func:`~curvskel.core.surfaces.probe_step`); an unstructured cloud's stages
    serve its analysis when no crease splits it (the common case)."""
    step = probe_step(part.shape) if part.organized else 1
    if step > 1 and (window is not None or getattr(scale, "window", None) is not None):
        # a frame analysed on pixel windows: its own window curvature, cheap, first; where
        # it reaches no crease level anywhere nothing splits it, and it serves the analysis
        own = _first_stages(part, k, radius, window, rng, scale, None, method_clock())
        if not np.any(own.field.curvature > crease_curvature(own.noise_curvature)):
            return own.field.curvature, own.noise_curvature, own.local.noise, own
    if step > 1:
        st = _first_stages(part.decimate(step), k, radius, None, rng, None, None, method_clock())
        return (
            fine_grid(st.field.curvature, part.shape, step),
            st.noise_curvature,
            st.local.noise,
            None,
        )
    st = _first_stages(
        part, k, radius, None, rng, scale if window is None else None, None, method_clock()
    )
    return st.field.curvature, st.noise_curvature, st.local.noise, st if window is None else None
