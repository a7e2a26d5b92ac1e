"""Sampling the frames of a simulated pressing sequence, and their ground truth.

The public entry point is :func:`curvskel.simulate.simulate_sequence`; this
module holds the per-frame work: sample positions or camera rendering, noise,
per-point truth, and the per-deformation integrals on the simulation grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..cloud import PointCloud
from ._camera import cast_rays, noisy_depth, sample_poisson, sample_uniform
from ._mechanics import footprint_labels
from ._tool_view import TOOL_LABEL, tool_depth

__all__ = ["SimFrame"]


@dataclass(frozen=True, eq=False)
class SimFrame:
    """One frame of a simulated sequence and its ground truth.

    Attributes
    ----------
    cloud : PointCloud
        Unstructured (point sampling) or organized (camera; NaN = invalid pixel).
    displacement : (N,) ndarray of float64
        True displacement of each point along the sheet normal (negative =
        into the sheet; noise excluded); NaN at invalid pixels.
    labels : (N,) ndarray of int32
        Deformation (indenter index) whose footprint holds the point, -1 for
        none: where indenter ``i``'s own displacement reaches
        ``max(footprint_fraction * depth_i, noise_sigmas * noise_sigma)``,
        the one displacing the point most if several do; -2 for a pixel that
        sees the tool (``show_indenter``), no point of the sheet.
    contact : (N,) ndarray of bool
        Points touched by an indenter (under pressure, in elastic mode).
    truth : dict
        This frame's entry of the sequence's ``truth["frames"]``.
    contributions : (N, K) ndarray of float64
        Each indenter's own signed displacement at each point (they add up
        to ``displacement`` in elastic mode; the deepest is the surface in
        profile mode).
    noise_sigma : (N,) ndarray of float64
        Standard deviation of the point's noise (depth noise for the camera).
    """

    cloud: PointCloud
    displacement: NDArray[np.float64]
    labels: NDArray[np.int32]
    contact: NDArray[np.bool_]
    truth: dict
    contributions: NDArray[np.float64]
    noise_sigma: NDArray[np.float64]


class _Scene:
    """Samples frames of one sequence: positions, rendering, noise and the truth integrals."""

    def __init__(self, sheet, sampling, spacing, camera, noise, gen, *, rotation, tool=None):
        self.sheet, self.sampling, self.spacing, self.tool = sheet, sampling, spacing, tool
        self.camera, self.noise, self.gen = camera, noise, gen
        self.half = np.asarray(sheet.size) / 2
        if camera is not None:
            rot, position = camera.pose()
            # output = camera frame: p_out = rot @ (p_sheet - position)
            self.rotation, self.translation = rot, -rot @ position
        else:
            self.rotation = rotation
            self.translation = np.asarray(sheet.offset)
        self.positions = None if camera is not None else self._sample_positions()
        self.rays = None if camera is None else camera.rays()
        self._renders: dict = {}
        self._truths: dict = {}

    def _sample_positions(self):
        sampler = sample_poisson if self.sampling == "poisson" else sample_uniform
        return sampler(self.sheet.size, self.spacing, self.gen)

    def to_output(self, local):
        return local @ self.rotation.T + self.translation

    def frame(self, k, fld, depth, offset, fraction, n_sigmas, *, resample) -> SimFrame:
        mech = fld._mechanics
        total_grid = fld.total(fld.contributions)
        if self.camera is None:
            if resample and k > 0:
                self.positions = self._sample_positions()
            xy = self.positions
            contrib, owner = fld.at(xy - offset)
            w = fld.total(contrib.T)
            z = self.sheet.base(xy) - w + self.noise * self.gen.standard_normal(len(xy))
            points = self.to_output(np.column_stack([xy, z]))
            sigma = np.full(len(xy), self.noise)
            cloud = PointCloud.from_points(
                points, source=f"simulate_sequence frame {k}", up=self.rotation[:, 2]
            )
            valid = np.ones(len(xy), dtype=bool)
        else:
            cam = self.camera
            key = (fld.key, float(offset[0]), float(offset[1]))
            if key not in self._renders:  # frames with the same field and offset look the same
                self._renders = {
                    key: cast_rays(
                        cam,
                        total_grid,
                        mech.grid,
                        offset,
                        self.sheet.size,
                        self.sheet.curvature,
                        rays=self.rays,
                    )
                }
            xy, zcam, valid = self._renders[key]
            seen_tool = np.zeros(len(xy), dtype=bool)
            if self.tool is not None:  # the tool hides the sheet where it is nearer the camera
                s_tool = tool_depth(cam, self.rays, self.tool, depth, offset, self.sheet.base)
                with np.errstate(invalid="ignore"):
                    seen_tool = np.isfinite(s_tool) & ~(valid & (zcam <= s_tool))
                zcam, valid = np.where(seen_tool, s_tool, zcam), valid & ~seen_tool
            draws = self.gen.standard_normal(len(xy))
            n, kk = len(xy), len(mech.indenters)
            contrib = np.full((n, kk), np.nan)
            owner = np.full(n, -1)
            if valid.any():
                contrib[valid], owner[valid] = fld.at(xy[valid] - offset)
            w = np.full(n, np.nan)
            w[valid] = fld.total(contrib[valid].T)
            z = noisy_depth(cam, zcam, draws)
            points = self.rays * z[:, None]
            points[~(valid | seen_tool)] = np.nan
            sigma = cam.sigma(zcam)
            cloud = PointCloud.from_grid(
                points.reshape(cam.height, cam.width, 3),
                source=f"simulate_sequence frame {k}",
                viewpoint=(0, 0, 0),
            )
        labels = footprint_labels(contrib, fld.penetration, sigma, fraction, n_sigmas)
        labels[~valid] = -1
        if self.camera is not None:
            labels[seen_tool] = TOOL_LABEL
        truth = {
            "index": k,
            "file": f"frame_{k:04d}.{'pcd' if self.camera else 'ply'}",
            "depth_command": float(depth),
            "offset": [float(offset[0]), float(offset[1])],
            "n_points": int(cloud.n_points),
            "n_valid": int(cloud.n_valid),
            "deformations": self._deformations(fld, total_grid, offset, fraction, n_sigmas),
        }
        truth["deformations"] = [dict(d) for d in truth["deformations"]]
        return SimFrame(
            cloud=cloud,
            displacement=-w,
            labels=labels,
            contact=owner >= 0,
            truth=truth,
            contributions=-contrib,
            noise_sigma=sigma,
        )

    def _deformations(self, fld, total_grid, offset, fraction, n_sigmas) -> list[dict]:
        key = (fld.key, float(offset[0]), float(offset[1]))
        if key not in self._truths:  # the same field and offset give the same integrals
            self._truths = {key: self._integrate(fld, total_grid, offset, fraction, n_sigmas)}
        return self._truths[key]

    def _integrate(self, fld, total_grid, offset, fraction, n_sigmas) -> list[dict]:
        mech = fld._mechanics
        grid = mech.grid
        cells = grid.xy() + offset  # sheet-frame positions of the cells this frame
        inside = (np.abs(cells[..., 0]) <= self.half[0]) & (np.abs(cells[..., 1]) <= self.half[1])
        surface = np.concatenate([cells, (self.sheet.base(cells) - total_grid)[..., None]], axis=-1)
        if self.camera is None:
            sigma = self.noise
        else:
            sigma = self.camera.sigma(self.to_output(surface)[..., 2])
        labels = footprint_labels(
            np.moveaxis(fld.contributions, 0, -1),
            fld.penetration,
            np.broadcast_to(sigma, total_grid.shape),
            fraction,
            n_sigmas,
        )
        labels[~inside] = -1
        cell_area = grid.spacing**2
        out = []
        for i, ind in enumerate(mech.indenters):
            if fld.penetration[i] <= 0:
                continue
            fp = labels == i
            touch = (fld.owner == i) & inside
            centre = np.asarray(ind.center) + offset
            centre3 = np.append(centre, self.sheet.base(centre))
            contact_center = None
            if touch.any():
                contact_center = [float(v) for v in self.to_output(surface[touch].mean(axis=0))]
            out.append(
                {
                    "id": i,
                    "center": [float(v) for v in self.to_output(centre3)],
                    "contact_center": contact_center,
                    "depth": -float(fld.penetration[i]),
                    "max_displacement": -float(total_grid[fp].max()) if fp.any() else 0.0,
                    "area": float(fp.sum() * cell_area),
                    "volume": -float(total_grid[fp].sum() * cell_area),
                    "contact_area": float(touch.sum() * cell_area),
                    "force": None if fld.loads is None else float(fld.loads[i]),
                }
            )
        return out
